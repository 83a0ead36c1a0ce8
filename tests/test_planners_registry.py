"""Every registered planner name: the predict contract (bad observations, batch shapes, state),
and a MiniGrid-style check that it builds and solves the small protocol it claims."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from conftest import kwargs_for

import pushenv  # noqa: F401  (registers the env)
import pushenv_planners
from pushenv import policies
from pushenv.evaluation.protocols import get_protocol
from pushenv.evaluation.runner import run_episodes
from pushenv.observation import OBS_SIZE, decode
from pushenv_planners.grid import table1_push_grid
from pushenv_planners.mdp import approach_grid
from pushenv_planners.repush import RepushPolicy

FAMILY_EXAMPLES = ["fixed-7.5", "fixed-7.5-object-frame", "fixed-12.5-best"]  # the fixed-<deg>[...] families
PLANNER_IDS = [i for i in policies.ids() if str(policies.spec(i).entry_point).startswith("pushenv_planners.")]
NAMES = PLANNER_IDS + FAMILY_EXAMPLES


def _observations(n: int, seed: int = 0) -> np.ndarray:
    env = gym.make("pushenv/Push-v0", scenario="paper")
    rows = []
    for k in range(n):
        obs, _ = env.reset(seed=seed + k)
        rows.append(obs)
    return np.array(rows, dtype=np.float64).reshape(n, OBS_SIZE)


def test_the_registry_lists_every_planner_and_the_family():
    assert {"approach", "push", "approach-push", "repush", "repush-best", "push-only", "fixed-10"} <= set(NAMES)
    assert all(policies.spec(name).entry_point == policies.spec("repush").entry_point for name in FAMILY_EXAMPLES)
    assert policies.spec("fixed-12.5-best").kwargs == {"rule": "fixed", "best": True, "deg": 12.5}
    paper_frame = {"rule": "fixed", "deg": 10.0, "best": False, "approach_frame": "workspace"}
    assert policies.spec("fixed-10").kwargs == paper_frame  # listed: as the family's
    assert policies.spec("fixed-10-object-frame").kwargs == {**paper_frame, "approach_frame": "object"}
    assert policies.spec("fixed-10.5").kwargs == {**paper_frame, "deg": 10.5}
    for bad in ("fixed-07.5", "fixed-10.0", "fixed-95", "fixed-"):
        with pytest.raises(ValueError, match=rf"policy '{bad}': not a valid name of the form fixed-<deg>"):
            policies.spec(bad)
    with pytest.raises(ValueError, match=r"unknown policy 'repush-worst'. Did you mean 'repush-best'"):
        policies.make("repush-worst")
    # what scripts import from planners and planners.repush
    from pushenv_planners.repush import MAX_FIXED_DEG, fixed_threshold, fixed_threshold_name, is_repush_policy_name

    assert pushenv_planners.MAX_FIXED_DEG == MAX_FIXED_DEG and pushenv_planners.fixed_threshold is fixed_threshold
    assert fixed_threshold_name(math.radians(7.5)) == "fixed-7.5-best" and is_repush_policy_name("fixed-7.5")


BAD_OBSERVATIONS = {
    "nan": lambda o: np.where(np.arange(OBS_SIZE) == 0, np.nan, o),
    "inf in a batch": lambda o: np.stack([o, np.where(np.arange(OBS_SIZE) == 3, np.inf, o)]),
    "too short": lambda o: o[:9],
    "too long rows": lambda o: np.concatenate([o, [0.0]])[None, :],
    "3-d": lambda o: o[None, None, :],
    "two modes": lambda o: np.where(np.arange(OBS_SIZE) == 7, 1.0, o),
    "half a mode": lambda o: np.where(np.arange(OBS_SIZE) >= 7, 0.5, o),
    "strings": lambda o: np.array(["a"] * OBS_SIZE),
}


@pytest.mark.parametrize("name", NAMES)
def test_predict_refuses_bad_observations_as_decode_does(name, coarse):
    policy = policies.make(name, "paper", **kwargs_for(name, coarse))
    good = _observations(1)[0]
    for what, damage in BAD_OBSERVATIONS.items():
        bad = damage(good)
        with pytest.raises(ValueError) as expected:
            decode(bad)
        with pytest.raises(ValueError) as raised:
            policy.predict(bad)
        assert str(raised.value) == str(expected.value), f"{name}, {what}"


@pytest.mark.parametrize("name", NAMES)
def test_predict_shapes_for_any_batch_size_and_state(name, coarse):
    policy = policies.make(name, "paper", **kwargs_for(name, coarse))
    obs = _observations(5)
    stateful = isinstance(policy, RepushPolicy)
    singles = []
    for row in obs:
        action, state = policy.predict(row)  # one observation: a 0-d action, as SB3
        assert action.shape == () and action.dtype == np.int64
        assert (state.shape == (1, 6)) if stateful else (state is None)
        singles.append(int(action))
    for n in (0, 1, 5):
        actions, state = policy.predict(obs[:n])
        assert actions.shape == (n,) and actions.dtype == np.int64, (name, n)
        assert (state.shape == (n, 6)) if stateful else (state is None)
        assert actions.tolist() == singles[:n], "each row acts as it does alone"
        # the state goes on: the next call takes it back
        again, state2 = policy.predict(obs[:n], state=state, episode_start=np.zeros(n, dtype=bool))
        assert again.shape == (n,)
        if stateful:
            assert state2.shape == (n, 6)
        else:
            assert state2 is state  # passed through, as SB3's stateless policies do
    if stateful:
        with pytest.raises(ValueError, match="state must be"):
            policy.predict(obs, state=np.zeros((4, 6)))
        with pytest.raises(ValueError, match="state must be"):
            policy.predict(obs, state=np.full((5, 6), np.nan))
        with pytest.raises(ValueError, match="episode_start must have 5"):
            policy.predict(obs, state=np.zeros((5, 6)), episode_start=np.zeros(3, dtype=bool))


def test_single_observation_shapes_match_stable_baselines3():
    sb3 = pytest.importorskip("stable_baselines3")
    env = gym.make("pushenv/Push-v0", scenario="paper")
    model = sb3.PPO("MlpPolicy", env, n_steps=64, batch_size=64, seed=0, device="cpu")
    obs = _observations(3)
    action, state = model.predict(obs[0], deterministic=True)
    batch, _ = model.predict(obs, deterministic=True)
    assert np.shape(action) == () and state is None and batch.shape == (3,)
    ours = pushenv_planners.PlannerPolicy.predict  # the base class every stateless planner policy uses
    assert ours is pushenv_planners.ApproachPolicy.predict and ours is pushenv_planners.ApproachPushPolicy.predict


# -- MiniGrid-style: each name solves what it claims, on a small grid -----------------------------------

# A push grid fine enough to deliver the paper's starts (Table 1's, with 12.5 mm, 20 deg and 5 deg
# cells); the paper start begins in push contact, so the approach grid can stay coarse.
SOLVE_GRIDS = {
    "push_grid": table1_push_grid(xy_divisions=21, theta_divisions=18, phi_divisions=13),
    "approach_grid": approach_grid(xy_divisions=25, theta_divisions=12),
    "progress": False,
}
PAPER_SMALL_PHI0 = (-10.0, -5.0, 0.0, 5.0, 10.0)  # [deg], the starts of ``paper-small`` in order


def claimed_starts(name: str) -> list[int]:
    """The ``paper-small`` episodes a planner name claims to deliver.

    Our discretization (interpolated values, lookahead; the default of ``push`` and
    ``approach-push``, and every ``-best`` variant): every start, except that a fixed threshold
    of at most 10 deg claims only the starts strictly within it (|phi_0| < phi_a; the others
    begin with a re-push, which these grids do not promise). The paper's (snapped values, cell
    actions): the straight start phi_0 = 0 (docs/planners.md: its sub-cell drift loses the others).
    """
    best = name.endswith("-best") or name in ("push", "approach-push")
    if not best:
        return [PAPER_SMALL_PHI0.index(0.0)]
    if name.startswith("fixed-"):
        phi_a = math.degrees(pushenv_planners.fixed_threshold(name))
        if phi_a <= 10.0:
            return [k for k, phi0 in enumerate(PAPER_SMALL_PHI0) if abs(phi0) < phi_a]
    return list(range(len(PAPER_SMALL_PHI0)))


@pytest.fixture(scope="module")
def solve_kwargs(tmp_path_factory):
    return {**SOLVE_GRIDS, "cache_dir": tmp_path_factory.mktemp("solve-cache")}


@pytest.mark.parametrize("name", [n for n in NAMES if n != "approach"])
def test_every_planner_solves_the_paper_starts_it_claims(name, solve_kwargs):
    protocol = get_protocol("paper-small")
    assert [e.label for e in protocol.episodes] == [f"phi0={phi0:+.0f}deg" for phi0 in PAPER_SMALL_PHI0]
    policy = policies.make(name, protocol.scenario, **kwargs_for(name, solve_kwargs))
    results = run_episodes(policy, name, protocol.scenario, list(enumerate(protocol.episodes)), noise=protocol.noise)
    solved = [k for k, r in enumerate(results) if r.success]
    claimed = claimed_starts(name)
    assert set(claimed) <= set(solved), f"{name} solved {solved}, claims {claimed}"
    assert all(results[k].steps <= 30 for k in claimed)  # 14 steps of straight pushing, a few more to correct


def test_the_approach_planner_reaches_the_pre_push_pose_on_random_small(solve_kwargs):
    """``approach`` claims the target box behind the object, without shoving it (not the goal):
    on a 20 mm / 20 deg approach grid, the first 10 episodes of ``random-small``."""
    protocol = get_protocol("random-small")
    grid = approach_grid(xy_divisions=37, theta_divisions=18)
    policy = policies.make("approach", protocol.scenario, **{**solve_kwargs, "approach_grid": grid})
    env = gym.make("pushenv/Push-v0", scenario=protocol.scenario)
    reached = []
    for episode in protocol.episodes[:10]:
        obs, _ = env.reset(seed=episode.seed, options=episode.options)
        start_object = obs[3:5].copy()
        for _ in range(150):
            d = decode(obs)
            args = (d.robot_x, d.robot_y, d.robot_theta, d.object_x, d.object_y, d.goal_x, d.goal_y)
            if policy.approach.at_target(*args)[0]:
                reached.append(episode.seed)
                break
            action, _ = policy.predict(obs)
            obs, _, terminated, truncated, _ = env.step(int(action))
            if terminated or truncated:
                break
        assert np.allclose(obs[3:5], start_object), f"episode {episode.seed}: the approach moved the object"
    assert len(reached) == 10, f"reached the pre-push pose in episodes {reached} only"


@pytest.mark.parametrize("name", ["approach-push", "fixed-10", "repush-best"])
def test_the_physics_parameters_reach_every_planner(name, coarse):
    """``params`` given at the entry point is the one every part of the policy uses."""
    from pushenv.physics import PhysicsParams

    params = PhysicsParams(object_radius=18.0)
    policy = policies.make(name, "paper", params=params, **kwargs_for(name, coarse))
    if isinstance(policy, RepushPolicy):
        assert policy.params == params  # equal: the planners are memoized by their problem
        assert policy.push.push.problem.params == params and policy.approach.approach.problem.params == params
        default = policies.make(name, "paper", **kwargs_for(name, coarse))
        assert default.params == PhysicsParams() and default.push is not policy.push
    else:
        assert policy.push.problem.params == params and policy.approach.problem.params == params
