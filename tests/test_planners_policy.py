"""The planners as policies: delivery on the paper scenario, approach success, SB3's evaluate_policy,
the predict contract and the disk cache."""

import math

import gymnasium as gym
import numpy as np
import pytest

import pushenv
import pushenv_planners
from pushenv.io import save_arrays
from pushenv_planners.cache import cache_key, cached_arrays
from pushenv_planners.grid import table1_push_grid
from pushenv_planners.mdp import ApproachProblem, PushProblem, approach_grid
from pushenv_planners.planner import ApproachPlanner, PushPlanner

COARSE_PUSH = table1_push_grid(xy_divisions=14, theta_divisions=18, phi_divisions=7)  # 20 mm, 20 deg, 10 deg


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return tmp_path_factory.mktemp("pushenv-cache")


def _run(env, policy, options=None, seed=None, limit=400):
    obs, info = env.reset(seed=seed, options=options)
    for _ in range(limit):
        action, _ = policy.predict(obs)
        obs, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            break
    return info


@pytest.mark.parametrize(
    "kwargs",
    [
        {"scheme": "snap", "act": "cell"},  # the paper's discretization on Table 1's grid
        {"scheme": "interp", "act": "lookahead", "push_grid": COARSE_PUSH},  # ours, on a coarse grid
    ],
    ids=["paper-snap-cell", "interp-lookahead-coarse"],
)
def test_push_planner_delivers_the_object_from_the_paper_start(kwargs, cache):
    policy = pushenv.policies.make("push", "paper", cache_dir=cache, progress=False, **kwargs)
    env = gym.make("pushenv/Push-v0", scenario="paper")
    info = _run(env, policy, options=pushenv.paper_start(0.0))
    assert info["is_success"] and info["n_repush"] == 0


def test_approach_planner_reaches_the_pre_push_pose_from_random_poses(cache):
    # Interpolated scheme on a coarse (20 mm, 20 deg) grid to stay fast; the default grid's rates
    # (and the snapped scheme's) are measured by scripts/bench_dp.py --rates (docs/planners.md).
    problem = ApproachProblem(grid=approach_grid(xy_divisions=37, theta_divisions=18))
    approach = ApproachPlanner(problem, "interp", cache_dir=cache, progress=False)
    env = gym.make("pushenv/Push-v0", scenario="random")
    rates, shoves = {}, {}
    for act in ("cell", "lookahead"):
        policy = pushenv_planners.ApproachPolicy(approach, act)
        reached = shoved = 0
        for seed in range(20):
            obs, info = env.reset(seed=seed)
            start_object = info["object"]
            for _ in range(150):
                d = pushenv.observation.decode(obs)
                if approach.at_target(*pushenv_planners.policy.state_args(d))[0]:
                    reached += 1
                    break
                action, _ = policy.predict(obs)
                obs, _, terminated, _, info = env.step(action)
                if info["object"] != start_object:  # shoving the object aside: a failure
                    shoved += 1
                    break
                if terminated:
                    break
        rates[act], shoves[act] = reached / 20, shoved
    print(f"approach from 20 seeded random starts: reached {rates}, shoved {shoves}")
    assert rates["lookahead"] >= 0.9 and shoves["lookahead"] == 0
    assert rates["cell"] >= 0.4  # the paper's way to act: snapping drives into the object at times


def test_predict_contract_and_evaluate_policy(cache):
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.monitor import Monitor

    policy = pushenv.policies.make(
        "approach-push", "paper", scheme="snap", act="lookahead", cache_dir=cache, progress=False
    )
    env = gym.make("pushenv/Push-v0", scenario="paper")
    obs, _ = env.reset(seed=0)
    single, state = policy.predict(obs)
    assert np.shape(single) == () and state is None and 0 <= int(single) < 20
    batch, _ = policy.predict(np.stack([obs, obs, obs]), episode_start=np.ones(3, dtype=bool))
    assert batch.shape == (3,) and batch.dtype == np.int64 and np.all(batch == single)
    mean, std = evaluate_policy(policy, Monitor(env), n_eval_episodes=2, deterministic=True)
    assert -400 <= mean < 0


def test_make_policy_refuses_unknown_names_and_options(cache):
    with pytest.raises(ValueError, match="unknown policy 'teleport'"):
        pushenv.policies.make("teleport")
    with pytest.raises(ValueError, match="act"):
        pushenv.policies.make("push", act="guess")
    with pytest.raises(ValueError, match="scenario"):
        pushenv_planners.load_planners("moon")
    assert {"approach", "push", "approach-push"} <= set(pushenv.policies.ids())


def test_absolute_push_planner_refuses_another_goal(cache):
    push = pushenv_planners.load_planners("paper", scheme="snap", cache_dir=cache, progress=False)[1]
    with pytest.raises(ValueError, match="goal"):
        push.value(70.0, 70.0, 0.8, 98.0, 98.0, 150.0, 150.0)


TINY_PUSH = PushProblem(grid=table1_push_grid(xy_divisions=6, theta_divisions=6, phi_divisions=3))
TINY_APPROACH = ApproachProblem(grid=approach_grid(extent=60.0, xy_divisions=13, theta_divisions=6))


def test_cache_hits_and_rebuilds_corrupt_or_stale_files(tmp_path, monkeypatch):
    monkeypatch.setenv("PUSHENV_CACHE", str(tmp_path))
    first = PushPlanner(TINY_PUSH, "snap", progress=False)
    assert not first.stats.cache_hit
    (path,) = tmp_path.glob("push-*.npz")
    second = PushPlanner(TINY_PUSH, "snap", progress=False)
    assert second.stats.cache_hit
    np.testing.assert_array_equal(first.values, second.values)
    # Corrupt: truncate the file; it is detected by its checksum and rebuilt.
    path.write_bytes(path.read_bytes()[:100])
    third = PushPlanner(TINY_PUSH, "snap", progress=False)
    assert not third.stats.cache_hit
    np.testing.assert_array_equal(first.values, third.values)
    # Stale: a valid file holding another key is not used.
    save_arrays(path, {"values": np.zeros(3), "cache_key": np.array("another")})
    fourth = PushPlanner(TINY_PUSH, "snap", progress=False)
    assert not fourth.stats.cache_hit and fourth.values.shape == (TINY_PUSH.grid.size,)
    # Every parameter that shapes the table is in the key.
    assert first.key != PushPlanner(TINY_PUSH, "interp", progress=False).key
    other = PushProblem(grid=TINY_PUSH.grid, costs=pushenv_planners.Costs(contact_loss=50.0))
    assert cache_key(other.describe()) != cache_key(TINY_PUSH.describe())
    approach = ApproachPlanner(TINY_APPROACH, "snap", progress=False)
    assert approach.values.shape == (TINY_APPROACH.grid.size,) and list(tmp_path.glob("approach-*.npz"))


def test_cached_arrays_builds_once(tmp_path):
    calls = []

    def build():
        calls.append(1)
        return {"a": np.arange(3)}

    a, hit = cached_arrays("t", {"x": 1}, build, tmp_path)
    b, hit2 = cached_arrays("t", {"x": 1}, build, tmp_path)
    assert (hit, hit2) == (False, True) and len(calls) == 1
    np.testing.assert_array_equal(a["a"], b["a"])


def test_values_are_vectorized_and_zero_at_the_target(cache):
    approach, push = pushenv_planners.load_planners("paper", scheme="snap", cache_dir=cache, progress=False)
    rng = np.random.default_rng(0)
    n = 50
    rx, ry, th = rng.uniform(40, 120, n), rng.uniform(40, 120, n), rng.uniform(-math.pi, math.pi, n)
    ox, oy = rx + 40 * np.cos(th), ry + 40 * np.sin(th)
    gx, gy = np.full(n, 200.0), np.full(n, 200.0)
    v = push.value(rx, ry, th, ox, oy, gx, gy)
    assert v.shape == (n,) and np.all(v >= 1)
    np.testing.assert_allclose(v[:5], [push.value(*(a[i] for a in (rx, ry, th, ox, oy, gx, gy)))[0] for i in range(5)])
    # At the pre-push pose the approach is done.
    pre = pushenv.scenarios.pre_push_pose((120.0, 100.0), (200.0, 200.0), pushenv.PhysicsParams())
    assert approach.value(*pre, 120.0, 100.0, 200.0, 200.0)[0] == 0.0
    assert approach.at_target(*pre, 120.0, 100.0, 200.0, 200.0)[0]
