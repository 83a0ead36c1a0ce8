"""Bad input everywhere gets a clear error naming the problem, and changes nothing.

Extends tests/test_env.py (which covers actions 20, -1, 1.5, NaN, True, "3" and the basic reset
options) and tests/test_io.py (truncated and altered array files, bad JSON): "changes nothing" is
checked here as strongly as it can be, by replaying: after the rejected call the episode goes on
exactly as it would have without it (observations, rewards, the env's generator, the TimeLimit's
step count).
"""

import math
import pickle
import zipfile

import gymnasium as gym
import numpy as np
import pytest

import pushenv
from pushenv.env import PushEnv
from pushenv.io import CorruptFileError, atomic_write_json, load_arrays, load_json, save_arrays
from pushenv.motions import STRAIGHT
from pushenv.physics import PhysicsParams

REPLAY_ACTIONS = [STRAIGHT, 2, 10, 0, 15, STRAIGHT, 7]


def make(scenario: str = "noisy") -> gym.Env:
    """Through gym.make, so that the wrappers' state (TimeLimit count, order checks) is included.

    ``noisy`` by default: every step draws from the env's generator, so a stray draw or reseed
    shows in the replay."""
    return gym.make(pushenv.ENV_ID, scenario=scenario, max_episode_steps=12)


def replay(env: gym.Env) -> list:
    """The rest of the episode under fixed actions, as comparable values."""
    out = []
    for a in REPLAY_ACTIONS:
        obs, reward, term, trunc, info = env.step(a)
        out.append((obs.tolist(), reward, term, trunc, info["n_repush"]))
        if term or trunc:
            break
    return out


def started(scenario: str = "noisy") -> gym.Env:
    env = make(scenario)
    env.reset(seed=11)
    for a in (STRAIGHT, 4, 8):
        env.step(a)
    return env


@pytest.fixture(scope="module")
def expected_replay() -> list:
    return replay(started())


# -- actions ------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "action, error",
    [
        (np.array([1, 2]), TypeError),  # wrong shape
        (np.zeros((2, 2), dtype=np.int64), TypeError),
        (np.array([], dtype=np.int64), TypeError),
        (np.array([[5]]), TypeError),  # one element, but a batch of a batch
        (np.array([[[5]]]), TypeError),
        (np.array([3.0]), TypeError),  # float array
        (np.float64(3.0), TypeError),
        (math.inf, TypeError),
        (-math.inf, TypeError),
        (None, TypeError),
        (np.bool_(True), TypeError),
        (False, TypeError),
        ([3], TypeError),
        ((3,), TypeError),
        (complex(3, 0), TypeError),
        (np.array(["3"]), TypeError),
        (2**70, ValueError),
        (np.int64(20), ValueError),
        (np.uint8(255), ValueError),
        (np.array(-1), ValueError),
        (np.array([-3], dtype=np.int8), ValueError),
    ],
)
def test_bad_action_is_rejected_and_the_episode_goes_on_unchanged(action, error, expected_replay):
    env = started()
    with pytest.raises(error, match=r"action must be an integer in \[0, 20\)"):
        env.step(action)
    assert replay(env) == expected_replay


def test_bad_actions_as_the_first_step_after_reset_go_through_the_wrappers_cleanly(expected_replay):
    env = make()
    env.reset(seed=11)
    with pytest.raises(TypeError, match="action"):
        env.step(np.array([1.5]))
    for a in (STRAIGHT, 4, 8):
        env.step(a)
    assert replay(env) == expected_replay


# -- reset options ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "options, pattern",
    [
        ({"robot": (math.inf, 10.0, 0.0)}, "'robot' must be finite"),
        ({"robot": (100.0, 100.0, -math.inf)}, "'robot' must be finite"),
        ({"robot": (100.0, 100.0, math.nan)}, "'robot' must be finite"),
        ({"goal": (math.nan, math.nan)}, "'goal' must be finite"),
        ({"robot": [[100.0, 100.0, 0.0]]}, r"'robot' must have shape \(3,\)"),
        ({"robot": 5.0}, r"'robot' must have shape \(3,\)"),
        ({"robot": (100.0, 100.0)}, r"'robot' must have shape \(3,\)"),
        ({"object": (100.0, 100.0, 0.0)}, r"'object' must have shape \(2,\)"),
        ({"object": ()}, r"'object' must have shape \(2,\)"),
        ({"object": np.zeros((2, 1))}, r"'object' must have shape \(2,\)"),
        ({"goal": {"x": 1.0, "y": 2.0}}, "'goal'"),
        ({"object": (250.0, 250.0 + 1e-9)}, "'object'.*outside the workspace"),
        ({"goal": (-1e-9, 100.0)}, "'goal'.*outside the workspace"),
        ({"robot": (100.0, 100.0, 0.0), "object": (139.999, 100.0)}, "'robot' and 'object' overlap"),
        ({"Robot": (100.0, 100.0, 0.0)}, r"unknown reset option\(s\) \['Robot'\]"),
        ([("robot", (100.0, 100.0, 0.0))], "reset options must be a dict, got list"),
        ((("robot", (100.0, 100.0, 0.0)),), "reset options must be a dict, got tuple"),
        ("robot", "reset options must be a dict, got str"),
    ],
)
def test_bad_reset_options_are_rejected_naming_the_option(options, pattern, expected_replay):
    env = started("random")
    before = env.unwrapped._observation()
    with pytest.raises(ValueError, match=pattern):
        env.reset(options=options)
    assert np.array_equal(env.unwrapped._observation(), before)


def test_unknown_option_keys_of_mixed_types_are_named():
    env = make("random")
    with pytest.raises(ValueError, match=r"unknown reset option\(s\).*'bogus'"):
        env.reset(seed=0, options={1: 0.0, "bogus": 0.0})


def test_a_rejected_reset_with_a_seed_leaves_the_generator_alone(expected_replay):
    """BUG (pushenv/env.py PushEnv.reset): ``super().reset(seed=seed)`` runs before the options are
    validated, so ``reset(seed=1, options=<bad>)`` raises but has already replaced the env's
    generator: the episode in progress then draws different noise. Fix: validate the options
    first (move ``fixed = validate_options(...)`` above ``super().reset``) and, for the errors found
    after sampling (``check_start``: overlap, object in the goal), restore ``self._np_random`` and
    ``self._np_random_seed`` saved before ``super().reset``. (PushVectorEnv.reset has the same
    order for check_start errors: it reseeds the masked sub-envs before sampling and checking.)
    """
    env = started()
    seed_before = env.unwrapped.np_random_seed
    with pytest.raises(ValueError, match="'robot'"):
        env.unwrapped.reset(seed=1, options={"robot": (1e9, 0.0, 0.0)})
    assert env.unwrapped.np_random_seed == seed_before
    assert replay(env) == expected_replay


def test_valid_edge_options_are_accepted_exactly():
    env = make("random")
    options = {"robot": (0.0, 0.0, -math.pi), "object": (40.0, 0.0), "goal": (250.0, 250.0)}  # touching, on the walls
    obs, info = env.reset(seed=0, options=options)
    assert info["robot"] == (0.0, 0.0, -math.pi) and info["object"] == (40.0, 0.0) and info["goal"] == (250.0, 250.0)
    arrays = {"robot": np.array([10.0, 20.0, 0.5], dtype=np.float32), "object": np.array([100, 100])}
    obs, info = env.reset(seed=0, options=arrays)
    assert info["robot"] == (10.0, 20.0, float(np.float32(0.5))) and info["object"] == (100.0, 100.0)


def test_a_reset_heading_just_below_minus_pi_is_wrapped_into_range():
    """BUG (pushenv/env.py PushEnv._set_state): it wraps theta with its own copy of the formula,
    ``(th + pi) % (2 pi) - pi``, which maps one ulp below -pi to +pi (the rounding that
    physics.wrap_angle now folds). Fix: ``self._th = float(wrap_angle(th))`` with wrap_angle
    imported from pushenv.physics (one implementation, as the vector env already does)."""
    env = make("random")
    below = float(np.nextafter(-math.pi, -4.0))
    obs, info = env.reset(seed=0, options={"robot": (100.0, 100.0, below)})
    assert -math.pi <= obs[2] < math.pi and -math.pi <= info["robot"][2] < math.pi


# -- constructor arguments ------------------------------------------------------------------------


@pytest.mark.parametrize(
    "kwargs, error, pattern",
    [
        ({"wheel_slip_std": math.nan}, ValueError, "wheel_slip_std"),
        ({"push_deflection_std": math.inf}, ValueError, "push_deflection_std"),
        ({"push_deflection_std": 1.0}, ValueError, r"push_deflection_std must be in \[0, pi/4\)"),
        ({"wheel_slip_std": "0.1"}, ValueError, "wheel_slip_std"),
        ({"shaping_weight": math.nan}, ValueError, "shaping_weight"),
        ({"shaping_gamma": "0.9"}, ValueError, "shaping_gamma"),
        ({"shaping_gamma": 1.5}, ValueError, r"shaping_gamma must be in \[0, 1\]"),
        ({"failure_cost": math.nan}, ValueError, "failure_cost"),
        ({"failure_cost": -1.0}, ValueError, "failure_cost"),
        ({"params": {"dt": 1.0}}, TypeError, "params must be a PhysicsParams, got dict"),
        ({"params": PhysicsParams}, TypeError, "params must be a PhysicsParams, got type"),
        ({"scenario": None}, ValueError, "unknown scenario None"),
        ({"scenario": ["paper"]}, ValueError, "unknown scenario"),
        ({"scenario": "Paper"}, ValueError, r"choose one of \['noisy', 'paper', 'random'\]"),
        ({"render_mode": 5}, ValueError, "render_mode"),
    ],
)
def test_bad_constructor_arguments_name_the_argument(kwargs, error, pattern):
    with pytest.raises(error, match=pattern):
        PushEnv(**kwargs)
    if "render_mode" not in kwargs:  # gym.make inspects render_mode itself before the env sees it
        with pytest.raises(error, match=pattern):
            gym.make(pushenv.ENV_ID, **kwargs)


def test_failure_cost_of_the_wrong_type_is_named():
    """BUG (pushenv/env.py PushEnv.__init__): ``failure_cost="abc"`` raises math.isfinite's
    ``TypeError: must be real number, not str``, which does not name the argument. Fix: check
    ``isinstance(failure_cost, (int, float, np.floating, np.integer))`` first, as the other
    arguments are checked, and raise ``failure_cost must be a finite number >= 0 or None``."""
    with pytest.raises((TypeError, ValueError), match="failure_cost"):
        PushEnv(failure_cost="abc")


@pytest.mark.parametrize(
    "kwargs, pattern",
    [
        ({"dt": "1"}, "PhysicsParams.dt"),
        ({"wheel_radius": math.nan}, "PhysicsParams.wheel_radius"),
        ({"max_substep_travel": math.inf}, "PhysicsParams.max_substep_travel"),
        ({"goal_size": 0.0}, "PhysicsParams.goal_size"),
        ({"contact_tolerance": math.nan}, "PhysicsParams.contact_tolerance"),
        ({"contact_tolerance": -1.0}, "PhysicsParams.contact_tolerance"),
        ({"push_half_angle": math.nan}, "PhysicsParams.push_half_angle"),
        ({"push_half_angle": 4.0}, "PhysicsParams.push_half_angle"),
    ],
)
def test_bad_physics_params_name_the_field(kwargs, pattern):
    with pytest.raises(ValueError, match=pattern):
        PhysicsParams(**kwargs)


@pytest.mark.parametrize("name", ["contact_tolerance", "push_half_angle"])
def test_physics_params_of_the_wrong_type_name_the_field(name):
    """BUG (pushenv/physics.py PhysicsParams.__post_init__): a string for ``contact_tolerance`` or
    ``push_half_angle`` raises ``TypeError: '<' not supported between ...``, which does not name the
    field. Fix: check that they are finite numbers (as the loop above them does for the others)
    before comparing them."""
    with pytest.raises((TypeError, ValueError), match=f"PhysicsParams.{name}"):
        PhysicsParams(**{name: "0.1"})


def test_params_are_frozen():
    params = PhysicsParams()
    with pytest.raises(AttributeError):
        params.dt = 2.0  # type: ignore[misc]


# -- pushenv.io: files the project writes ------------------------------------------------------


def test_every_truncation_of_an_array_file_is_detected(tmp_path):
    path = tmp_path / "cache.npz"
    save_arrays(path, {"value": np.linspace(0.0, 1.0, 500), "policy": np.arange(500, dtype=np.int16)})
    data = path.read_bytes()
    for cut in sorted({0, 1, 22, len(data) // 3, len(data) // 2, len(data) - 23, len(data) - 1}):
        path.write_bytes(data[:cut])
        with pytest.raises(CorruptFileError, match="cache.npz"):
            load_arrays(path)


def test_a_flipped_byte_anywhere_never_gives_wrong_arrays(tmp_path):
    """Bytes of the file flipped in turn: either CorruptFileError, or (a byte of zip metadata
    that no reader uses, e.g. in the central directory) exactly the saved arrays. Never wrong data."""
    path = tmp_path / "cache.npz"
    saved = np.linspace(0.0, 1.0, 50)
    save_arrays(path, {"value": saved})
    data = path.read_bytes()
    detected = 0
    for offset in range(0, len(data), 3):  # every third byte: all regions of the zip, in ~1 s
        flipped = bytearray(data)
        flipped[offset] ^= 0xFF
        path.write_bytes(bytes(flipped))
        try:
            loaded = load_arrays(path)
        except CorruptFileError:
            detected += 1
            continue
        assert set(loaded) == {"value"} and np.array_equal(loaded["value"], saved), offset
    assert detected > 0.8 * len(range(0, len(data), 3))


def test_array_files_without_a_checksum_or_with_pickles_are_refused(tmp_path):
    plain = tmp_path / "plain.npz"
    np.savez(plain, value=np.zeros(3))  # written by hand, not by save_arrays
    with pytest.raises(CorruptFileError, match="checksum"):
        load_arrays(plain)
    pickled = tmp_path / "pickled.npz"
    np.savez(pickled, value=np.array([{"a": 1}], dtype=object))
    with pytest.raises(CorruptFileError):
        load_arrays(pickled)
    not_zip = tmp_path / "pickle.npz"
    not_zip.write_bytes(pickle.dumps({"value": 1}))
    with pytest.raises(CorruptFileError):
        load_arrays(not_zip)


def test_a_missing_file_is_not_reported_as_corrupt(tmp_path):
    """A missing cache is rebuilt silently, a corrupt one reported: the two errors differ."""
    with pytest.raises(FileNotFoundError):
        load_arrays(tmp_path / "absent.npz")
    with pytest.raises(FileNotFoundError):
        load_json(tmp_path / "absent.json")


def test_every_truncation_of_a_json_file_is_detected(tmp_path):
    path = tmp_path / "results.json"
    atomic_write_json(path, {"policy": "push", "successes": [1, 0, 1], "mean_steps": 50.4})
    text = path.read_text()
    for cut in range(len(text.rstrip())):
        path.write_text(text[:cut])
        with pytest.raises(CorruptFileError, match="results.json"):
            load_json(path)
    path.write_bytes(b"\xff\xfe{")
    with pytest.raises(CorruptFileError):
        load_json(path)


def test_a_failed_json_write_leaves_the_old_file_and_no_temporary(tmp_path):
    path = tmp_path / "results.json"
    atomic_write_json(path, {"ok": 1})
    with pytest.raises(TypeError):
        atomic_write_json(path, {"bad": object()})
    with pytest.raises(ValueError):
        atomic_write_json(path, {"bad": math.inf})
    assert load_json(path) == {"ok": 1}
    assert [p.name for p in tmp_path.iterdir()] == ["results.json"]


def test_a_zip_with_a_bad_member_crc_is_detected(tmp_path):
    path = tmp_path / "cache.npz"
    save_arrays(path, {"value": np.arange(2000.0)})
    with zipfile.ZipFile(path) as zf:
        info = zf.getinfo("value.npy")
    data = bytearray(path.read_bytes())
    data[info.header_offset + 30 + len(info.filename) + 200] ^= 0x01  # one bit inside the array data
    path.write_bytes(bytes(data))
    with pytest.raises(CorruptFileError):
        load_arrays(path)
