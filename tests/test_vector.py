"""PushVectorEnv against N single envs (gym.make in a SyncVectorEnv): bit for bit, autoresets included."""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode, SyncVectorEnv

import pushenv
from pushenv import ENV_ID, N_MOTIONS
from pushenv.vector import PushVectorEnv

FLOAT_INFO = {"robot": 3, "object": 2, "goal": 2}


def make_pair(n: int, mode: AutoresetMode, max_episode_steps: int | None = None, **kwargs: Any):
    """Our vector env and a SyncVectorEnv of n gym.make envs, built with the same arguments."""
    limit = {} if max_episode_steps is None else {"max_episode_steps": max_episode_steps}
    vec = gym.make_vec(
        ENV_ID, num_envs=n, vectorization_mode="vector_entry_point", autoreset_mode=mode, **limit, **kwargs
    )
    sync = SyncVectorEnv([lambda: gym.make(ENV_ID, **limit, **kwargs) for _ in range(n)], autoreset_mode=mode)
    return vec, sync


def assert_bits(ours: Any, theirs: Any, what: str) -> None:
    a, b = np.asarray(ours), np.asarray(theirs)
    assert a.shape == b.shape, f"{what}: shape {a.shape} != {b.shape}"
    if a.dtype.kind == "f" or b.dtype.kind == "f":
        assert a.dtype == b.dtype and a.dtype in (np.float32, np.float64), f"{what}: dtype {a.dtype} vs {b.dtype}"
        assert a.tobytes() == b.tobytes(), f"{what}: not bit-identical\n{a}\n{b}"
    else:
        assert np.array_equal(a, b), f"{what}: {a} != {b}"


def assert_infos(ours: dict[str, Any], theirs: dict[str, Any], what: str) -> None:
    assert set(ours) == set(theirs), f"{what}: keys {sorted(ours)} != {sorted(theirs)}"
    for key, value in theirs.items():
        if key == "final_obs":
            for i, row in enumerate(value):
                assert (row is None) == (ours[key][i] is None), f"{what}: final_obs[{i}]"
                if row is not None:
                    assert_bits(ours[key][i], row, f"{what}: final_obs[{i}]")
        elif key == "final_info":
            assert_infos(ours[key], value, f"{what}: final_info")
        elif key in FLOAT_INFO:
            mask = theirs["_" + key]
            rows = np.array([v if m else (0.0,) * FLOAT_INFO[key] for v, m in zip(value, mask)], dtype=np.float64)
            assert_bits(ours[key], rows, f"{what}: info[{key!r}]")
        else:
            assert_bits(ours[key], value, f"{what}: info[{key!r}]")


def run_both(vec, sync, actions: np.ndarray, seed: int, options: dict | None = None) -> dict[str, int]:
    """Step both with the same actions; assert every output agrees; count episode ends."""
    counts = {"terminated": 0, "truncated": 0, "success": 0}
    o1, i1 = vec.reset(seed=seed, options=options)
    o2, i2 = sync.reset(seed=seed, options=options)
    assert_bits(o1, o2, "reset obs")
    assert_infos(i1, i2, "reset info")
    for t, a in enumerate(actions):
        out1, out2 = vec.step(a), sync.step(a)
        for name, x, y in zip(("obs", "reward", "terminated", "truncated"), out1[:4], out2[:4]):
            assert_bits(x, y, f"step {t} {name}")
        assert_infos(out1[4], out2[4], f"step {t}")
        counts["terminated"] += int(out2[2].sum())
        counts["truncated"] += int(out2[3].sum())
        info = out2[4].get("final_info", out2[4])
        counts["success"] += int((info["is_success"] & info["_is_success"] & out2[2]).sum())
    return counts


def biased_actions(rng: np.random.Generator, steps: int, n: int) -> np.ndarray:
    """Random motions, half of them straight ahead so that some pushes reach the goal."""
    a = rng.integers(0, N_MOTIONS, (steps, n))
    return np.where(rng.random((steps, n)) < 0.5, 6, a)


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
@pytest.mark.parametrize("scenario", sorted(pushenv.SCENARIOS))
def test_vector_env_matches_single_envs_bit_for_bit(scenario, mode):
    vec, sync = make_pair(6, mode, max_episode_steps=40, scenario=scenario, shaping_weight=0.5, shaping_gamma=0.99)
    counts = run_both(vec, sync, biased_actions(np.random.default_rng(3), 160, 6), seed=11)
    assert counts["terminated"] > 0 and counts["truncated"] > 0, counts  # autoresets were exercised


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_vector_env_of_either_observation_dtype_matches_single_envs_bit_for_bit(dtype):
    vec, sync = make_pair(4, AutoresetMode.SAME_STEP, max_episode_steps=30, scenario="noisy", observation_dtype=dtype)
    assert vec.single_observation_space.dtype == vec.observation_space.dtype == dtype
    counts = run_both(vec, sync, biased_actions(np.random.default_rng(5), 100, 4), seed=3)
    assert counts["terminated"] + counts["truncated"] > 0, counts


def test_vector_observations_are_the_exact_state_rounded_to_float32():
    """The float32 observation is the float64 state of the info (and of observation_dtype=float64) rounded."""
    exact = gym.make_vec(ENV_ID, num_envs=5, scenario="noisy", observation_dtype=np.float64)
    rounded = gym.make_vec(ENV_ID, num_envs=5, scenario="noisy")
    (o64, _), (o32, i32) = exact.reset(seed=4), rounded.reset(seed=4)
    for t, a in enumerate(biased_actions(np.random.default_rng(6), 60, 5)):
        assert o32.dtype == np.float32 and o64.dtype == np.float64
        assert rounded.observation_space.contains(o32) and exact.observation_space.contains(o64)
        assert np.array_equal(o32, o64.astype(np.float32)), f"step {t}"
        pose = np.concatenate([i32["robot"], i32["object"], i32["goal"]], axis=1)
        assert pose.dtype == np.float64 and np.array_equal(pose, o64[:, :7]), f"step {t}"
        (o64, *_), (o32, *_, i32) = exact.step(a), rounded.step(a)


@pytest.mark.parametrize("scenario", sorted(pushenv.SCENARIOS))
def test_registry_step_limit_truncates_at_400(scenario):
    vec, sync = make_pair(3, AutoresetMode.NEXT_STEP, scenario=scenario)
    turns = np.random.default_rng(0).integers(0, 2, (405, 3))  # turning in place never ends an episode
    counts = run_both(vec, sync, turns, seed=5)
    assert counts == {"terminated": 0, "truncated": 3, "success": 0}


def test_successes_and_failures_agree_from_reset_options():
    start = pushenv.paper_start(0.0)
    near_goal = {"robot": (150.0, 150.0, math.radians(45.0)), "object": None, "goal": start["goal"]}
    vec, sync = make_pair(4, AutoresetMode.NEXT_STEP, scenario="paper")
    counts = run_both(vec, sync, np.full((80, 4), 6), seed=0, options=near_goal)
    assert counts["success"] >= 2, counts
    wall = {"robot": (30.0, 125.0, math.pi), "goal": (200.0, 200.0)}  # facing the wall, object behind
    vec, sync = make_pair(4, AutoresetMode.SAME_STEP, scenario="random")
    counts = run_both(vec, sync, np.full((30, 4), 6), seed=1, options=wall)
    assert counts["terminated"] >= 4 and counts["success"] == 0


def test_reset_mask_resets_only_the_masked_sub_envs():
    vec, sync = make_pair(4, AutoresetMode.NEXT_STEP, scenario="random")
    run_both(vec, sync, np.full((3, 4), 6), seed=2)
    mask = np.array([True, False, True, False])
    o1, i1 = vec.reset(seed=[7, None, 9, None], options={"reset_mask": mask})
    o2, i2 = sync.reset(seed=[7, None, 9, None], options={"reset_mask": mask.copy()})
    assert_bits(o1, np.stack(sync._env_obs), "masked reset obs")
    assert_infos(i1, i2, "masked reset info")
    for t, a in enumerate(np.random.default_rng(4).integers(0, N_MOTIONS, (20, 4))):
        for name, x, y in zip(("obs", "reward", "term", "trunc"), vec.step(a)[:4], sync.step(a)[:4]):
            assert_bits(x, y, f"after masked reset, step {t} {name}")


def test_make_vec_picks_the_native_vector_env_and_batches_the_spaces():
    env = gym.make_vec(ENV_ID, num_envs=5)
    assert isinstance(env.unwrapped, PushVectorEnv)
    assert env.metadata["autoreset_mode"] is AutoresetMode.NEXT_STEP
    single = gym.make(ENV_ID)
    assert env.single_observation_space == single.observation_space
    assert env.single_action_space == single.action_space
    assert env.observation_space == gym.vector.utils.batch_space(single.observation_space, 5)
    assert env.action_space == gym.vector.utils.batch_space(single.action_space, 5)
    obs, info = env.reset(seed=0)
    assert obs.shape == (5, 10) and obs.dtype == np.float32 and env.observation_space.contains(obs)
    assert env.observation_space.dtype == env.single_observation_space.dtype == np.float32
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    assert obs.dtype == np.float32 and env.observation_space.contains(obs)
    assert reward.dtype == np.float64 and terminated.dtype == truncated.dtype == np.bool_
    assert all(info["_" + k].all() for k in ("robot", "object", "goal", "mode", "contact", "is_success", "n_repush"))
    same = gym.make_vec(ENV_ID, num_envs=2, autoreset_mode=AutoresetMode.SAME_STEP)
    assert same.metadata["autoreset_mode"] is AutoresetMode.SAME_STEP


def test_reset_seed_reproduces_the_episode_whatever_ran_before():
    env = PushVectorEnv(4, scenario="noisy")
    actions = np.random.default_rng(0).integers(0, N_MOTIONS, (30, 4))

    def rollout() -> list[np.ndarray]:
        out = [env.reset(seed=123)[0]]
        out += [env.step(a)[0] for a in actions]
        return out

    first = rollout()
    env.reset(seed=999)
    for a in actions[:7]:
        env.step(a)
    second = rollout()
    assert all(a.tobytes() == b.tobytes() for a, b in zip(first, second))
    other = PushVectorEnv(4, scenario="noisy").reset(seed=124)[0]
    assert not np.array_equal(other, first[0])
    assert env.np_random_seed == (123, 124, 125, 126)


def test_bad_input_is_rejected_before_any_state_changes():
    env = PushVectorEnv(3, scenario="random")
    with pytest.raises(gym.error.ResetNeeded, match="reset"):  # as SyncVectorEnv and PushEnv raise
        env.step(np.zeros(3, dtype=np.int64))
    obs, _ = env.reset(seed=0)
    for bad, error in (
        (np.array([0, 1, 20]), ValueError),
        (np.array([0, -1, 2]), ValueError),
        (np.array([0.0, 1.0, 2.0]), TypeError),
        (np.array([0, 1]), ValueError),
        (np.array([True, False, True]), TypeError),
    ):
        with pytest.raises(error, match="actions"):
            env.step(bad)
    assert env._observations().tobytes() == obs.tobytes()
    with pytest.raises(ValueError, match="'robot'"):
        env.reset(options={"robot": (1e4, 0.0, 0.0)})
    with pytest.raises(ValueError, match="overlap"):
        env.reset(seed=99, options={"robot": (100.0, 100.0, 0.0), "object": (110.0, 100.0)})
    assert env._observations().tobytes() == obs.tobytes()
    assert env.np_random_seed == (0, 1, 2)  # the rejected reset left the generators alone
    with pytest.raises(ValueError, match="num_envs"):
        PushVectorEnv(0)
    with pytest.raises(ValueError, match="scenario"):
        PushVectorEnv(2, scenario="nope")
    with pytest.raises(ValueError, match="autoreset_mode"):
        PushVectorEnv(2, autoreset_mode="sometimes")
    with pytest.raises(ValueError, match="render_mode"):
        PushVectorEnv(2, render_mode="human")


def test_rgb_array_frames_match_the_single_env():
    vec = PushVectorEnv(2, scenario="random", render_mode="rgb_array")
    sync = SyncVectorEnv([lambda: gym.make(ENV_ID, scenario="random", render_mode="rgb_array") for _ in range(2)])
    vec.reset(seed=3)
    sync.reset(seed=3)
    for ours, theirs in zip(vec.render(), sync.render()):
        assert ours.dtype == np.uint8 and ours.ndim == 3 and np.array_equal(ours, theirs)


def test_physics_array_path_gives_every_element_what_it_gets_alone():
    """The vector env's batches are any size: step_bodies on a batch equals it on slices and floats."""
    from pushenv.motions import make_motions
    from pushenv.physics import PhysicsParams, step_bodies

    params, motions = PhysicsParams(), make_motions()
    rng = np.random.default_rng(5)
    n = 600
    rx, ry, th = rng.uniform(30, 220, n), rng.uniform(30, 220, n), rng.uniform(-math.pi, math.pi, n)
    ang, dist = rng.uniform(-math.pi, math.pi, n), rng.uniform(38, 60, n)  # many within reach
    ox, oy = rx + dist * np.cos(ang), ry + dist * np.sin(ang)
    a = rng.integers(0, N_MOTIONS, n)
    wl, wr = motions[a, 0] * rng.normal(1, 0.05, n), motions[a, 1] * rng.normal(1, 0.05, n)
    slide = np.tan(rng.normal(0, 0.1, n))
    batch = step_bodies(rx, ry, th, ox, oy, wl, wr, params, slide)
    for size in (1, 2, 3, 6, 17):  # few elements in reach take the float loop, many the array loop
        for i in range(0, n, size):
            part = step_bodies(
                rx[i : i + size],
                ry[i : i + size],
                th[i : i + size],
                ox[i : i + size],
                oy[i : i + size],
                wl[i : i + size],
                wr[i : i + size],
                params,
                slide[i : i + size],
            )
            for got, want in zip(part, batch):
                assert got.tobytes() == want[i : i + size].tobytes(), (size, i)
    for i in range(0, n, 37):
        alone = step_bodies(*(float(v[i]) for v in (rx, ry, th, ox, oy, wl, wr)), params, float(slide[i]))
        assert alone == tuple(float(b[i]) for b in batch)


def test_noise_read_ahead_is_invisible_through_the_generators():
    """Drawing from a sub-env's generator mid-episode gives what the single env's would give."""
    vec, sync = make_pair(3, AutoresetMode.NEXT_STEP, max_episode_steps=60, scenario="noisy")
    actions = biased_actions(np.random.default_rng(8), 90, 3)
    run_both(vec, sync, actions[:45], seed=4)
    ours = [rng.uniform() for rng in vec.np_random]  # mid read-ahead: must be rewound first
    theirs = [env.unwrapped.np_random.uniform() for env in sync.envs]
    assert ours == theirs
    for t, a in enumerate(actions[45:]):
        for name, x, y in zip(("obs", "reward"), vec.step(a)[:2], sync.step(a)[:2]):
            assert_bits(x, y, f"after the draws, step {t} {name}")


def test_physics_array_path_takes_zero_d_and_broadcast_inputs():
    from pushenv.physics import PhysicsParams, step_bodies

    params = PhysicsParams()
    alone = step_bodies(100.0, 100.0, 0.0, 141.0, 100.0, 0.5, 0.5, params)  # pushes: 20 substeps
    zero_d = step_bodies(*(np.array(v) for v in (100.0, 100.0, 0.0, 141.0, 100.0, 0.5, 0.5)), params)
    assert [np.shape(v) for v in zero_d] == [()] * 5 and tuple(float(v) for v in zero_d) == alone
    grid = step_bodies(np.full((2, 3), 100.0), 100.0, 0.0, np.array([141.0, 160.0, 139.0]), 100.0, 0.5, 0.5, params)
    assert all(np.shape(v) == (2, 3) for v in grid)
    assert tuple(float(v[1, 0]) for v in grid) == alone


def test_actions_of_any_integer_dtype_and_layout_step_alike():
    """int32, uint8 and strided action arrays give what contiguous int64 actions give."""
    actions = biased_actions(np.random.default_rng(6), 60, 5)
    runs = []
    for convert in (
        lambda a: a.astype(np.int64),
        lambda a: a.astype(np.int32),
        lambda a: a.astype(np.uint8),
        lambda a: np.repeat(a, 2)[::2],  # a strided view
    ):
        env = PushVectorEnv(5, scenario="random", max_episode_steps=25)
        out = [env.reset(seed=3)[0]]
        out += [env.step(convert(a))[0] for a in actions]
        runs.append(np.stack(out))
    assert all(run.tobytes() == runs[0].tobytes() for run in runs[1:])


def test_returned_arrays_are_fresh_every_step():
    """Observations and infos returned earlier do not change when the env steps on."""
    env = PushVectorEnv(4, scenario="random", max_episode_steps=10)
    obs, info = env.reset(seed=0)
    kept = (obs.copy(), {k: np.array(v, copy=True) for k, v in info.items()})
    actions = np.full(4, 6)
    for _ in range(25):  # through episode ends and resets
        env.step(actions)
    assert obs.tobytes() == kept[0].tobytes()
    assert all(np.array_equal(info[k], v) for k, v in kept[1].items())


def test_step_limit_set_after_construction_applies_at_the_next_step():
    """``max_episode_steps`` is read at every step (SB3's ``set_attr`` changes it on the vector env)."""
    env = PushVectorEnv(2, scenario="paper", max_episode_steps=None)
    env.reset(seed=0)
    turns = np.zeros(2, dtype=np.int64)  # turning in place never ends an episode
    for _ in range(5):
        assert not env.step(turns)[3].any()
    env.max_episode_steps = 7
    assert not env.step(turns)[3].any()  # step 6
    assert env.step(turns)[3].all()  # step 7


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
def test_a_failure_far_past_the_slack_still_gives_an_observation_in_the_space(mode):
    """A 1000 mm axle turning in place under wheel slip 1.0 (both in their ranges) travels past the
    100 mm slack in one step: the last observation is clipped to the space, the single env and the
    vector env alike, and the info keeps the exact state beyond it."""
    params = pushenv.PhysicsParams(axle_length=1000.0)
    kwargs = {"params": params, "wheel_slip_std": 1.0, "max_episode_steps": 60}
    vec, sync = make_pair(4, mode, **kwargs)
    space = vec.single_observation_space
    options = {"robot": (125.0, 125.0, 0.0)}
    o1, _ = vec.reset(seed=23, options=options)
    sync.reset(seed=23, options=options)
    beyond = 0
    for t in range(60):
        a = np.zeros(4, dtype=np.int64)  # turn in place
        out1, out2 = vec.step(a), sync.step(a)
        assert_bits(out1[0], out2[0], f"step {t} obs")
        assert_infos(out1[4], out2[4], f"step {t}")  # SAME_STEP's final_obs too
        info = out1[4].get("final_info", out1[4])
        last = out1[4]["final_obs"] if "final_obs" in out1[4] else out1[0]
        for i in np.flatnonzero(out1[2]):
            row = last[i]
            assert space.contains(row), (t, i, row)
            x, y = info["robot"][i][:2]
            if min(x, y) < -100.0 or max(x, y) > 350.0:
                beyond += 1
                assert row[:2].tolist() == np.clip(np.float32([x, y]), space.low[:2], space.high[:2]).tolist()
        assert all(space.contains(row) for row in out1[0]), t
    assert beyond > 0  # a failure did end past the slack
