"""The world model (``pushenv.world``) and the env core's guarantees: parameter ranges, bounded
compiled loops, checked starts, the terminal state, and one registration per scenario."""

import dataclasses
import math
import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.error import ResetNeeded
from gymnasium.utils.env_checker import check_env

import pushenv
from pushenv.env import PushEnv
from pushenv.motions import STEP_LENGTH, STRAIGHT
from pushenv.params import NoiseConfig, PhysicsParams
from pushenv.physics import step_bodies
from pushenv.scenarios import PAPER_PROTOCOL_PHI0, Start, check_start, paper_start
from pushenv.vector import PushVectorEnv
from pushenv.world import RewardParams, WorldParams, initial, reward, terminated, transition

P = PhysicsParams()
OUR_IDS = sorted(i for i in gym.registry if i.startswith("pushenv/"))

# -- 5a: every parameter has a range, enforced with a message naming it ----------------------

# (field, a value inside, a value just outside below, a value just outside above)
PHYSICS_RANGES = [
    ("wheel_radius", 20.0, 0.999, 1000.001),
    ("axle_length", 50.0, 0.999, 1000.001),
    ("robot_radius", 25.0, 0.999, 1000.001),
    ("object_radius", 15.0, 0.999, 1000.001),
    ("workspace_size", 250.0, 9.999, 10_000.001),
    ("goal_size", 20.0, 0.0, 250.001),
    ("dt", 1.0, 0.000999, 1000.001),
    ("max_substep_travel", 0.5, 0.000999, 1e6 * 1.000001),
    ("contact_tolerance", 1e-6, -1e-12, 1.000001),
    ("push_half_angle", 0.5, 0.0, math.pi * 1.000001),
]


@pytest.mark.parametrize("name, inside, below, above", PHYSICS_RANGES)
def test_every_physics_parameter_has_an_enforced_range(name, inside, below, above):
    PhysicsParams(**{name: inside})
    for bad in (below, above, math.nan, math.inf, "1", True):
        with pytest.raises(ValueError, match=rf"PhysicsParams\.{name} must be in [\[(].*[\])]"):
            PhysicsParams(**{name: bad})


def test_the_ranges_table_covers_every_field():
    assert {f.name for f in dataclasses.fields(PhysicsParams)} == {row[0] for row in PHYSICS_RANGES}


@pytest.mark.parametrize(
    "kwargs, name",
    [
        ({"wheel_slip_std": 1e12}, "wheel_slip_std"),
        ({"wheel_slip_std": 1.0001}, "wheel_slip_std"),
        ({"push_deflection_std": math.pi / 4}, "push_deflection_std"),
        ({"push_deflection_std": -1e-9}, "push_deflection_std"),
    ],
)
def test_noise_levels_out_of_range_are_refused(kwargs, name):
    with pytest.raises(ValueError, match=rf"NoiseConfig\.{name} must be in"):
        NoiseConfig(**kwargs)
    with pytest.raises(ValueError, match=name):
        PushEnv(**kwargs)
    with pytest.raises(ValueError, match=name):
        PushVectorEnv(2, **kwargs)


@pytest.mark.parametrize(
    "kwargs, name",
    [
        ({"shaping_weight": 1e7}, "shaping_weight"),
        ({"shaping_gamma": 1.0 + 1e-12}, "shaping_gamma"),
        ({"failure_cost": 1e10}, "failure_cost"),
        ({"failure_cost": math.inf}, "failure_cost"),
    ],
)
def test_env_keyword_arguments_out_of_range_are_refused(kwargs, name):
    with pytest.raises(ValueError, match=rf"{name} must be in \["):
        PushEnv(**kwargs)
    with pytest.raises(ValueError, match=rf"{name} must be in \["):
        PushVectorEnv(2, **kwargs)


@pytest.mark.parametrize("travel", [1e-9, 1e-300])
def test_a_vanishing_substep_travel_is_refused(travel):
    """1e-9 would ask for 2e10 substeps per step, 1e-300 for more than an int64 holds."""
    with pytest.raises(ValueError, match=r"max_substep_travel must be in \[0\.001, 1e\+06\] mm"):
        PhysicsParams(max_substep_travel=travel)


def test_the_substep_loop_is_bounded_whatever_the_wheel_speeds():
    """A step in contact at absurd wheel speeds would ask for 4e10 substeps of compiled code,
    which Ctrl-C cannot stop; it takes at most ``max_substeps``. Run in a child process, so that
    an unbounded loop fails by timeout instead of hanging the suite."""
    code = (
        "from pushenv.physics import PhysicsParams, step_bodies\n"
        "print(step_bodies(100.0, 100.0, 0.0, 140.0, 100.0, 1e9, 1e9, PhysicsParams()))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, check=True)
    assert "nan" not in out.stdout
    assert P.max_substeps == math.ceil(4 * P.workspace_size / P.max_substep_travel)


def test_within_the_ranges_no_motion_reaches_the_substep_cap():
    """The cap leaves the physics of docs/model.md unchanged: the fastest slip the noise range
    allows (1 + 10 std) still travels far less than max_substeps substeps."""
    fastest = 10.0 * (1 + 10 * 1.0)  # [mm]: a 10 mm motion, wheel factor 1 + 10 sigma at slip std 1
    assert fastest / P.max_substep_travel < P.max_substeps
    a = step_bodies(100.0, 100.0, 0.0, 141.0, 100.0, 5.0, 5.0, P)  # 100 mm straight into the object
    b = step_bodies(100.0, 100.0, 0.0, 141.0, 100.0, 5.0, 5.0, dataclasses.replace(P, workspace_size=10_000.0))
    assert a == b  # a larger cap changes nothing below the cap


# -- 5b: every start passes the fixed options' check ------------------------------------------


def test_paper_with_a_robot_in_a_corner_is_refused_naming_the_option():
    """The paper scenario puts the object ahead of a fixed robot: near a corner, facing it, that
    object would lie outside the workspace, in push contact."""
    env = gym.make(pushenv.ENV_ID, scenario="paper")
    env.reset(seed=0)
    before = env.unwrapped.np_random.bit_generator.state
    with pytest.raises(ValueError, match=r"sampled object centre .* outside the workspace.*'robot'"):
        env.reset(seed=1, options={"robot": (10.0, 10.0, math.radians(225.0))})
    assert env.unwrapped.np_random.bit_generator.state == before  # a refused reset changes nothing
    venv = PushVectorEnv(2, scenario="paper")
    with pytest.raises(ValueError, match=r"outside the workspace.*'robot'"):
        venv.reset(seed=1, options={"robot": (10.0, 10.0, math.radians(225.0))})


@pytest.mark.parametrize("scenario", ["random", "noisy", "paper"])
def test_a_refused_reset_without_a_seed_leaves_the_episodes_that_follow_as_they_were(scenario: str) -> None:
    """A start the scenario cannot complete (random: the object in a corner, where no start is
    solvable; paper: a robot facing a corner) raises and undoes the sampler's draws: the next
    episodes are those of an env that was never asked, in the single env and in each sub-env of
    the vector env (whose other sub-env, not reset, is untouched too)."""
    bad = {"object": (31.0, 31.0)} if scenario != "paper" else {"robot": (10.0, 10.0, math.radians(225.0))}
    asked, twin = gym.make(pushenv.ENV_ID, scenario=scenario), gym.make(pushenv.ENV_ID, scenario=scenario)
    asked.reset(seed=3)
    twin.reset(seed=3)
    with pytest.raises(ValueError):
        asked.reset(options=bad)
    for _ in range(3):
        np.testing.assert_array_equal(asked.reset()[0], twin.reset()[0])
        for action in (6, 0, 15):
            np.testing.assert_array_equal(asked.step(action)[0], twin.step(action)[0])
    vectors = PushVectorEnv(2, scenario=scenario), PushVectorEnv(2, scenario=scenario)
    for v in vectors:
        v.reset(seed=3)
        v.step(np.array([6, 6]))
    with pytest.raises(ValueError):
        vectors[0].reset(options={**bad, "reset_mask": np.array([True, False])})
    for _ in range(3):
        np.testing.assert_array_equal(vectors[0].reset()[0], vectors[1].reset()[0])
        np.testing.assert_array_equal(vectors[0].step(np.array([6, 15]))[0], vectors[1].step(np.array([6, 15]))[0])


def test_the_vector_env_refuses_to_render_before_reset_and_options_that_are_not_a_dict() -> None:
    from gymnasium.error import ResetNeeded

    venv = PushVectorEnv(2, scenario="random", render_mode="rgb_array")
    with pytest.raises(ResetNeeded, match="before reset"):
        venv.render()
    for options in ([], "goal", [("goal", (150.0, 150.0))]):
        with pytest.raises(ValueError, match="reset options must be a dict"):
            venv.reset(seed=0, options=options)  # type: ignore[arg-type]
    venv.reset(seed=0)
    assert len(venv.render()) == 2  # type: ignore[arg-type]


def test_check_start_tests_every_centre_as_a_fixed_option_is_tested():
    with pytest.raises(ValueError, match=r"reset option 'object' = \(250\.5, 100\.0\) lies outside"):
        check_start(Start((100.0, 100.0, 0.0), (250.5, 100.0), (200.0, 200.0)), P)
    with pytest.raises(ValueError, match=r"reset option 'goal'"):
        check_start(Start((100.0, 100.0, 0.0), (150.0, 100.0), (200.0, -0.1)), P)
    check_start(Start((0.0, 250.0, 0.0), (150.0, 100.0), (250.0, 0.0)), P)  # the boundary is inside


def test_the_default_protocols_starts_all_pass_the_check():
    env = PushEnv("paper")
    for phi0 in PAPER_PROTOCOL_PHI0:
        env.reset(options=paper_start(phi0))
    for scenario in ("paper", "random", "noisy"):
        env = PushEnv(scenario)
        for seed in range(200):
            env.reset(seed=seed)


# -- 5c: the terminal state is absorbing --------------------------------------------------------


def _terminate(env):
    env.reset(seed=0, options={"robot": (20.0, 125.0, math.pi)})  # facing the wall 20 mm away
    for _ in range(10):
        obs, reward, terminated, truncated, info = env.step(STRAIGHT)
        if terminated:
            return obs, reward, info
    raise AssertionError("did not leave the workspace")


def test_stepping_after_termination_warns_once_and_stays_in_the_terminal_state():
    env = PushEnv("noisy")
    obs, reward, info = _terminate(env)
    assert reward == -1.0 - env.failure_cost
    draws = env.np_random.bit_generator.state
    with pytest.warns(UserWarning, match="already returned terminated = True"):
        again = env.step(STRAIGHT)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # once per episode
        for _ in range(20):
            again = env.step(STRAIGHT)
    o, r, term, trunc, i = again
    assert np.array_equal(o, obs) and r == 0.0 and term and not trunc and i == info
    assert env.np_random.bit_generator.state == draws  # nothing drawn
    env.reset(seed=0)
    with pytest.warns(UserWarning, match="already returned terminated"):  # a new episode warns again
        _terminate(env)
        env.step(STRAIGHT)


def test_step_before_the_first_reset_raises():
    with pytest.raises(ResetNeeded):
        PushEnv().step(STRAIGHT)


# -- 5d: one registration per scenario --------------------------------------------------------


def test_each_scenario_has_its_own_registered_id():
    assert OUR_IDS == sorted(["pushenv/Push-v0", "pushenv/PushPaper-v0", "pushenv/PushRandom-v0",
                              "pushenv/PushNoisy-v0"])  # fmt: skip
    for name, env_id in pushenv.SCENARIO_IDS.items():
        spec = gym.spec(env_id)
        assert spec.kwargs == {"scenario": name} and spec.max_episode_steps == 400
        assert gym.make(env_id).unwrapped.scenario.name == name


@pytest.mark.parametrize("env_id", OUR_IDS)
def test_registered_ids_pass_the_checker_without_warnings(env_id):
    env = gym.make(env_id, render_mode="rgb_array")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)


@pytest.mark.parametrize("env_id", OUR_IDS)
def test_registered_ids_are_deterministic_and_vectorize(env_id):
    actions = np.random.default_rng(7).integers(0, 20, 120)

    def rollout(env):
        out = [env.reset(seed=5)[0]]
        for a in actions:
            obs, r, term, trunc, _ = env.step(int(a))
            out.append(np.append(obs, [r, term, trunc]))
            if term or trunc:
                break
        return np.concatenate(out)

    first = rollout(gym.make(env_id))
    assert np.array_equal(rollout(gym.make(env_id)), first)
    venv = gym.make_vec(env_id, num_envs=3)
    assert isinstance(venv, PushVectorEnv)
    obs, _ = venv.reset(seed=5)
    assert np.array_equal(obs[0], first[:10])
    obs, reward, *_ = venv.step(np.full(3, int(actions[0])))
    assert np.array_equal(np.append(obs[0], reward[0]), first[10:21])


# -- the functional model -------------------------------------------------------------------------


def test_transition_reward_and_termination_are_the_model_functions():
    world = WorldParams.from_env_arguments("noisy", shaping_weight=2.0, shaping_gamma=0.9)
    rng = np.random.default_rng(0)
    _, state = initial(world, rng, {})
    for a in rng.integers(0, 20, 300):
        t = transition(world, state, int(a), (1.01, 0.98, 0.05))
        assert t.reward == reward(world, state, t.state)
        assert t.terminated == bool(terminated(world, t.state))
        state = t.state
        if t.terminated:
            _, state = initial(world, rng, {})


def test_world_params_validate_and_resolve_the_env_defaults():
    world = WorldParams.from_env_arguments("noisy")
    assert world.noise == pushenv.scenarios.NOISY_DEFAULT and world.reward == RewardParams()
    assert world.reward.failure_cost == pushenv.DEFAULT_MAX_EPISODE_STEPS
    with pytest.raises(TypeError, match="params must be a PhysicsParams"):
        WorldParams.from_env_arguments(params={"dt": 1.0})  # type: ignore[arg-type]


def test_the_vector_env_builds_no_single_env(monkeypatch):
    def refuse(*args, **kwargs):
        raise AssertionError("PushVectorEnv built a PushEnv")

    monkeypatch.setattr(PushEnv, "__init__", refuse)
    venv = PushVectorEnv(4, scenario="noisy", shaping_weight=1.0)
    assert venv.world == WorldParams.from_env_arguments("noisy", shaping_weight=1.0)
    venv.reset(seed=0)
    venv.step(np.full(4, STRAIGHT))


def test_kernel_constants_are_named():
    from pushenv import _kernels

    k = dict(zip(_kernels.KERNEL_CONSTANTS, P.kernel_constants))
    assert k["contact_distance"] == P.contact_distance and k["goal_half_size"] == P.goal_size / 2
    assert k["max_substeps"] == P.max_substeps and P.kernel_constants[_kernels.WORKSPACE_SIZE] == P.workspace_size
    r = dict(zip(_kernels.REWARD_CONSTANTS, RewardParams(7.0, 2.0, 0.5).kernel_constants))
    assert r == {
        "failure_cost": 7.0, "shaping_weight": 2.0, "shaping_gamma": 0.5, "shaping_length": STEP_LENGTH,
        "shaping_prepush": 0.0,
    }  # fmt: skip
    assert RewardParams(shaping_target="prepush").kernel_constants[_kernels.SHAPING_PREPUSH] == 1.0
