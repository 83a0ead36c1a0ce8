"""The Gymnasium contract (checkers, seeding, spaces, infos, rendering) on every registered configuration."""

import math
import pickle
import re
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env

import pushenv
from pushenv.env import PushEnv
from pushenv.motions import BACKWARD, STRAIGHT, make_motions
from pushenv.observation import FIELD_NAMES, fields
from pushenv.scenarios import PAPER_PROTOCOL_PHI0, paper_start

SCENARIOS = sorted(pushenv.SCENARIOS)
INFO_KEYS = {"robot", "object", "goal", "mode", "contact", "is_success", "n_repush"}


def make(scenario="paper", **kwargs):
    return gym.make(pushenv.ENV_ID, scenario=scenario, **kwargs)


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_gymnasium_and_sb3_checkers_pass_without_warnings(scenario):
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = make(scenario, render_mode="rgb_array")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        gym_check_env(env.unwrapped)
        sb3_check_env(env.unwrapped, warn=True)


@pytest.mark.parametrize("env_id", sorted(i for i in gym.registry if i.startswith("pushenv/")))
def test_every_registered_id_observes_float32_inside_its_space(env_id):
    """Every pushenv id of the registry (and its native vector env): a float32 Box, float32
    observations from reset and step, each inside the space and the state of the info rounded."""
    assert env_id in pushenv.ENV_IDS
    env = gym.make(env_id)
    assert env.observation_space.dtype == np.float32
    obs, info = env.reset(seed=2)
    rng = np.random.default_rng(0)
    for _ in range(120):
        assert obs.dtype == np.float32 and env.observation_space.contains(obs)
        exact = np.array([*info["robot"], *info["object"], *info["goal"]], dtype=np.float64)
        assert np.array_equal(obs[:7], exact.astype(np.float32))
        obs, _, terminated, truncated, info = env.step(int(rng.integers(0, 20)))
        if terminated or truncated:
            assert obs.dtype == np.float32 and env.observation_space.contains(obs)
            obs, info = env.reset()
    vec = gym.make_vec(env_id, num_envs=3)
    assert vec.single_observation_space == env.observation_space and vec.observation_space.dtype == np.float32
    obs, _ = vec.reset(seed=2)
    for _ in range(60):
        assert obs.dtype == np.float32 and vec.observation_space.contains(obs)
        obs, *_ = vec.step(rng.integers(0, 20, 3))


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_float64_observations_are_the_exact_state_on_request(scenario):
    env = make(scenario, observation_dtype=np.float64)
    assert env.observation_space.dtype == np.float64
    obs, info = env.reset(seed=1)
    for action in [6] * 30 + [15] * 5:
        assert obs.dtype == np.float64 and env.observation_space.contains(obs)
        assert tuple(obs[:7]) == (*info["robot"], *info["object"], *info["goal"])
        obs, _, terminated, _, info = env.step(action)
        if terminated:
            break


@pytest.mark.parametrize("dtype", [np.int32, np.float16, "int", None, "f8x", np.complex64])
def test_an_observation_dtype_other_than_float32_or_float64_is_refused(dtype):
    from pushenv.vector import PushVectorEnv

    for build in (lambda: make(observation_dtype=dtype), lambda: PushVectorEnv(2, observation_dtype=dtype)):
        with pytest.raises(ValueError, match="observation_dtype must be numpy.float32 .* or numpy.float64"):
            build()


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_seeded_rollout_is_deterministic_whatever_ran_before(scenario):
    actions = np.random.default_rng(3).integers(0, 20, 300)

    def rollout(env):
        obs, _ = env.reset(seed=123)
        out = [obs]
        for a in actions:
            obs, reward, term, trunc, info = env.step(int(a))
            out.append(np.append(obs, [reward, term, trunc, info["n_repush"]]))
            if term or trunc:
                break
        return np.concatenate(out)

    env = make(scenario)
    first = rollout(env)
    env.reset(seed=999)
    for a in actions[:50]:
        *_, term, trunc, _ = env.step(int(a))
        if term or trunc:
            break
    assert np.array_equal(rollout(env), first)
    assert np.array_equal(rollout(make(scenario)), first)


def test_different_seeds_give_different_starts():
    env = make("random")
    starts = {tuple(env.reset(seed=s)[0][:7]) for s in range(20)}
    assert len(starts) == 20


def test_info_holds_the_spec_keys_and_sb3_is_success():
    env = make("random")
    _, info = env.reset(seed=0)
    assert INFO_KEYS <= set(info)
    _, _, _, _, info = env.step(0)
    assert INFO_KEYS <= set(info)
    assert info["mode"] in pushenv.MODE_NAMES and isinstance(info["is_success"], bool)


def test_unwrapped_exposes_motions_dt_and_params():
    env = make().unwrapped
    assert env.motions.shape == (20, 2) and env.dt == 1.0
    p = env.params
    assert (p.wheel_radius, p.axle_length, p.robot_radius, p.object_radius) == (20.0, 50.0, 25.0, 15.0)


def test_observation_table_matches_observation_space():
    env = make().unwrapped
    space = env.observation_space
    table = fields()
    assert space.shape == (len(table),) and space.dtype == np.float32
    assert np.array_equal(space.low, np.array([f.low for f in table], np.float32))
    assert np.array_equal(space.high, np.array([f.high for f in table], np.float32))
    assert space.high[2] >= math.pi and space.low[2] <= -math.pi  # the rounded bounds still hold the table's
    doc_rows = re.findall(r"\|\s*(\d+)\s*\|\s*(\w+)\s*\|\s*(\S+)\s*\|", PushEnv.__doc__.split("## Observation")[1])
    assert [(int(i), name) for i, name, _ in doc_rows] == list(enumerate(FIELD_NAMES))
    obs, info = env.reset(seed=0, options=paper_start(0.0))
    assert np.allclose(obs[:3], info["robot"]) and np.allclose(obs[3:5], info["object"])


def test_docstring_motion_table_matches_the_motions():
    section = PushEnv.__doc__.split("## Action Space")[1].split("## Observation")[0]
    rows = re.findall(r"\|\s*(\d+)\s*\|[^|]*\|\s*([-+.\d]+)\s*\|\s*([-+.\d]+)\s*\|", section)
    table = np.array([[float(left), float(right)] for _, left, right in rows])
    assert np.allclose(table, make_motions(), atol=5e-5)


def test_paper_start_is_in_push_mode_and_goal_on_heading():
    env = make("paper")
    for phi0 in PAPER_PROTOCOL_PHI0:
        obs, info = env.reset(seed=0, options=paper_start(phi0))
        assert info["mode"] == "push" and info["contact"]
        rx, ry, th = info["robot"]
        assert (rx, ry, th) == pytest.approx((70.0, 70.0, math.pi / 4))
        ox, oy = info["object"]
        assert math.atan2(oy - ry, ox - rx) - th == pytest.approx(phi0)


def test_random_start_needs_an_approach():
    env = make("random")
    for seed in range(50):
        _, info = env.reset(seed=seed)
        assert info["mode"] == "approach" and not info["contact"]


def test_modes_go_push_then_repush_and_count_repushes():
    env = make("paper")
    env.reset(seed=0, options=paper_start(0.0))
    _, _, _, _, info = env.step(STRAIGHT)
    assert info["mode"] == "push" and info["n_repush"] == 0
    _, _, _, _, info = env.step(BACKWARD[4])
    assert info["mode"] == "repush" and not info["contact"] and info["n_repush"] == 1
    _, _, _, _, info = env.step(STRAIGHT)  # touching again from straight behind
    assert info["mode"] == "push" and info["n_repush"] == 1


def test_a_step_that_ends_the_episode_counts_no_repush():
    """The last push slides the object out of the +-30 deg range and into the goal: the mode is
    repush, but there is nothing left to recover, so no re-push is counted; the same step with
    the goal farther away counts one. The vector env counts as the single env does."""
    bearing = math.radians(25.0)  # the object in push contact, 25 deg off the heading
    start = {"robot": (100.0, 100.0, 0.0), "object": (100 + 40 * math.cos(bearing), 100 + 40 * math.sin(bearing))}
    for goal, ends, repushes in (((150.0, 124.0), True, 0), ((220.0, 220.0), False, 1)):
        options = {**start, "goal": goal}
        env = make("random")
        _, info = env.reset(seed=0, options=options)
        assert info["mode"] == "push"
        _, _, terminated, _, info = env.step(STRAIGHT)
        assert (info["mode"], terminated, info["is_success"], info["n_repush"]) == ("repush", ends, ends, repushes)
        vector = gym.make_vec(pushenv.ENV_ID, num_envs=2, vectorization_mode="vector_entry_point", scenario="random")
        vector.reset(seed=0, options=options)
        _, _, terminated_v, _, infos = vector.step(np.array([STRAIGHT, STRAIGHT]))
        assert terminated_v.tolist() == [ends, ends] and infos["n_repush"].tolist() == [repushes, repushes]
        assert infos["mode"].tolist() == ["repush", "repush"]
        vector.close()


def test_straight_push_reaches_the_goal_with_reward_minus_one_per_step():
    env = make("paper")
    env.reset(seed=0, options=paper_start(0.0))
    total, steps = 0.0, 0
    while True:
        _, reward, term, trunc, info = env.step(STRAIGHT)
        total, steps = total + reward, steps + 1
        if term or trunc:
            break
    assert info["is_success"] and term and total == -steps
    assert 13 <= steps <= 16  # 134 mm to the goal square edge at 10 mm per step


def test_leaving_the_workspace_fails_with_a_cost_beyond_the_step_limit():
    env = make("random")
    env.reset(seed=0, options={"robot": (5.0, 125.0, math.pi), "object": (125.0, 125.0), "goal": (200.0, 200.0)})
    _, reward, term, trunc, info = env.step(STRAIGHT)
    assert term and not info["is_success"]
    assert reward == -1.0 - env.spec.max_episode_steps


def test_truncation_by_the_registered_time_limit():
    env = make("random", max_episode_steps=7)
    env.reset(seed=0)
    for _ in range(7):
        _, _, term, trunc, _ = env.step(0)
    assert trunc and not term


def test_shaping_is_potential_based_and_off_by_default():
    opts = {"robot": (50.0, 50.0, 0.0), "object": (150.0, 100.0), "goal": (200.0, 200.0)}
    plain, shaped = make("random"), make("random", shaping_weight=1.0, shaping_gamma=1.0)
    plain.reset(seed=0, options=opts)
    shaped.reset(seed=0, options=opts)
    base = shaped.unwrapped
    phi0 = -(math.dist((50, 50), (150, 100)) - 40 + math.dist((150, 100), (200, 200)))
    _, r_plain, *_ = plain.step(STRAIGHT)
    _, r_shaped, *_ = shaped.step(STRAIGHT)
    rx, ry = base._state.robot_x, base._state.robot_y
    phi1 = -(math.dist((rx, ry), (150, 100)) - 40 + math.dist((150, 100), (200, 200)))
    assert r_plain == -1.0
    assert r_shaped == pytest.approx(-1.0 + (phi1 - phi0) / 10.0)


def test_noise_only_in_noisy_and_reproducible():
    def run(scenario, seed, **kw):
        env = make(scenario, **kw)
        env.reset(seed=seed, options=paper_start(0.03))
        return np.array([env.step(STRAIGHT)[0] for _ in range(8)])

    assert np.array_equal(run("noisy", 1), run("noisy", 1))
    assert not np.array_equal(run("noisy", 1), run("noisy", 2))
    assert np.array_equal(run("random", 1), run("random", 2))
    assert not np.array_equal(run("random", 1, wheel_slip_std=0.1), run("random", 1))


@pytest.mark.parametrize(
    "options, pattern",
    [
        ({"robot": (300.0, 10.0, 0.0)}, "'robot'.*outside the workspace"),
        ({"object": (float("nan"), 10.0)}, "'object' must be finite"),
        ({"goal": (1.0, 2.0, 3.0)}, r"'goal' must have shape \(2,\)"),
        ({"robot": "abc"}, "'robot'"),
        ({"robot": (100.0, 100.0, 0.0), "object": (110.0, 100.0)}, "'robot' and 'object' overlap"),
        ({"object": (100.0, 100.0), "goal": (105.0, 100.0)}, "object starts inside the goal"),
        ({"bogus": 1}, "unknown reset option"),
    ],
)
def test_bad_reset_options_raise_value_error_naming_the_option(options, pattern):
    env = make("random")
    obs_before, _ = env.reset(seed=0)
    with pytest.raises(ValueError, match=pattern):
        env.reset(seed=0, options=options)
    assert np.array_equal(env.unwrapped._observation(), obs_before), "a failed reset changes nothing"


@pytest.mark.parametrize(
    "action, error",
    [
        (20, ValueError),
        (-1, ValueError),
        (1.5, TypeError),
        (float("nan"), TypeError),
        (True, TypeError),
        ("3", TypeError),
    ],
)
def test_bad_actions_raise_before_any_state_change(action, error):
    env = make("random")
    env.reset(seed=0)
    before = env.unwrapped._observation()
    with pytest.raises(error, match="action"):
        env.unwrapped.step(action)
    assert np.array_equal(env.unwrapped._observation(), before)


def test_numpy_actions_are_accepted():
    env = make("random")
    env.reset(seed=0)
    for a in (np.int64(3), np.array(3), np.array([3], dtype=np.int32)):
        env.step(a)


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_pickling_preserves_the_episode(scenario):
    env = make(scenario)
    env.reset(seed=5)
    env.step(STRAIGHT)
    clone = pickle.loads(pickle.dumps(env))
    for a in (2, 6, 10, 0, 15):
        assert np.array_equal(env.step(a)[0], clone.step(a)[0])


def test_rgb_array_render_is_headless_and_deterministic():
    env = make("paper", render_mode="rgb_array")
    env.reset(seed=0, options=paper_start(0.0))
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert np.array_equal(frame, env.render())
    colours = {tuple(c) for c in frame.reshape(-1, 3)}
    assert (40, 80, 220) in colours and (220, 40, 40) in colours  # pushing robot blue, object red
    env.step(BACKWARD[4])
    assert (30, 150, 160) in {tuple(c) for c in env.render().reshape(-1, 3)}  # re-approaching


def test_human_render_opens_a_window_headlessly():
    pytest.importorskip("pygame")
    env = make("paper", render_mode="human")
    env.reset(seed=0)
    env.step(STRAIGHT)
    env.close()


def test_closing_one_human_env_leaves_another_showing():
    """pygame has one display per process: a second human env (or the one Gymnasium's check_env
    opens and closes) closing must not break the first."""
    pygame = pytest.importorskip("pygame")
    from gymnasium.utils.env_checker import check_env

    a, b = make("paper", render_mode="human"), make("paper", render_mode="human")
    a.reset(seed=0), b.reset(seed=0)
    b.close()
    a.step(STRAIGHT)  # the display is still up
    check_env(a.unwrapped, skip_render_check=False)
    a.reset(seed=1)
    a.step(STRAIGHT)
    assert pygame.display.get_surface() is not None
    a.close()
    assert not pygame.display.get_init()  # the last window closed the display


def test_bad_constructor_arguments():
    with pytest.raises(ValueError, match="unknown scenario 'nope'"):
        PushEnv(scenario="nope")
    with pytest.raises(ValueError, match="render_mode"):
        PushEnv(render_mode="ascii")
    with pytest.raises(ValueError, match="wheel_slip_std"):
        PushEnv(wheel_slip_std=-0.1)
