"""A researcher's own SB3 model (PPO, A2C, DQN with SB3's own policies) loads as it is, without unpickling.

Tiny real models are trained here on the env, saved by SB3 and loaded by the agents' loader;
they must act exactly as plain SB3's ``load`` of the same file (the test's own files, so plain
SB3 may unpickle them). Files of other spaces and of unusual entries are refused, naming why.
"""

from __future__ import annotations

import base64
import json
import pickle
import re
import warnings
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces
from test_agents_loading import payload, rewrite  # the crafted-file helpers of the loader's tests

import pushenv
import pushenv.observation
import pushenv_agents
from pushenv.io import CorruptFileError
from pushenv_agents.loading import (
    ACTIVATION_NAMES,
    ACTIVATIONS,
    OPTIMIZERS,
    FeatureFormatError,
    detect_algo,
    load_model,
    load_sb3_model,
)

ENV_ID = "pushenv/PushPaper-v0"
ALGOS = ("ppo", "a2c", "dqn")


def sb3_class(algo: str) -> Any:
    from stable_baselines3 import A2C, DQN, PPO

    return {"ppo": PPO, "a2c": A2C, "dqn": DQN}[algo]


def tiny(algo: str, env: Any, **kwargs: Any) -> Any:
    """An SB3 model of ``algo`` with SB3's own "MlpPolicy", small enough to train in a test."""
    extra: dict[str, Any] = {
        "ppo": {"n_steps": 64, "batch_size": 64},
        "a2c": {"n_steps": 8},
        "dqn": {"buffer_size": 200, "learning_starts": 16, "batch_size": 16},
    }[algo]
    return sb3_class(algo)("MlpPolicy", env, device="cpu", seed=0, **{**extra, **kwargs})


def train(algo: str, path: Path, **kwargs: Any) -> Path:
    tiny(algo, gym.make(ENV_ID), **kwargs).learn(64).save(path)
    return path


@pytest.fixture(scope="module")
def models(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """One trained model file per algorithm, on the plain env."""
    folder = tmp_path_factory.mktemp("user-models")
    return {algo: train(algo, folder / f"{algo}.zip") for algo in ALGOS}


def observations(n: int = 64) -> np.ndarray:
    """Env observations of varied states: starts of the random scenario, then a few random steps."""
    env = gym.make(pushenv.ENV_ID, scenario="random")
    rows = []
    for seed in range(n // 4):
        obs, _ = env.reset(seed=seed)
        rows.append(obs)
        for _ in range(3):
            obs, _, terminated, truncated, _ = env.step(env.action_space.sample())
            rows.append(obs)
            if terminated or truncated:
                obs, _ = env.reset()
    return np.stack(rows)


def plain_sb3(path: Path, algo: str) -> Any:
    """The file loaded by SB3 itself (it unpickles: the test's own files only)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return sb3_class(algo).load(path, device="cpu")


def with_space(source: Path, target: Path, key: str, space: gym.Space[Any]) -> Path:
    """``source`` with its ``key`` space replaced by ``space``, written as SB3 writes one (data_to_json)."""
    from stable_baselines3.common.save_util import data_to_json

    def edit(data: dict[str, Any]) -> None:
        data[key] = json.loads(data_to_json({key: space}))[key]

    return rewrite(source, target, edit)


@pytest.fixture
def no_unpickling(monkeypatch: pytest.MonkeyPatch) -> None:
    """Any unpickling (SB3's cloudpickle, pickle) fails the test from here on."""
    import stable_baselines3.common.save_util as save_util

    from pushenv_agents.features import egocentric_features

    egocentric_features(observations(4))  # numba reads its on-disk cache with pickle: first

    def refuse(*args: Any, **kwargs: Any) -> None:
        raise AssertionError("the loader unpickled an entry of the model file")

    monkeypatch.setattr(save_util.cloudpickle, "loads", refuse)
    monkeypatch.setattr(pickle, "loads", refuse)


def same_model(loaded: Any, trusted: Any) -> None:
    """Both have the same class, policy class and weights, and act the same on env observations."""
    import torch

    assert type(loaded) is type(trusted) and type(loaded.policy) is type(trusted.policy)
    ours, theirs = loaded.policy.state_dict(), trusted.policy.state_dict()
    assert ours.keys() == theirs.keys()
    for key in ours:
        torch.testing.assert_close(ours[key], theirs[key], rtol=0, atol=0)
    obs = observations()
    np.testing.assert_array_equal(
        loaded.predict(obs, deterministic=True)[0], trusted.predict(obs, deterministic=True)[0]
    )


@pytest.mark.parametrize("algo", ALGOS)
def test_a_users_model_loads_as_it_is_and_acts_as_plain_sb3(
    algo: str, models: dict[str, Path], monkeypatch: pytest.MonkeyPatch
) -> None:
    from stable_baselines3.common.policies import ActorCriticPolicy
    from stable_baselines3.dqn.policies import DQNPolicy

    path = models[algo]
    trusted = plain_sb3(path, algo)
    with monkeypatch.context() as patch:
        import stable_baselines3.common.save_util as save_util

        def refuse(*args: Any, **kwargs: Any) -> None:
            raise AssertionError("the loader unpickled an entry of the model file")

        patch.setattr(save_util.cloudpickle, "loads", refuse)
        patch.setattr(pickle, "loads", refuse)
        assert detect_algo(path) == algo
        model = load_model(path)
        policy = pushenv_agents.load_agent(path)
    assert type(model.policy) is (DQNPolicy if algo == "dqn" else ActorCriticPolicy)
    same_model(model, trusted)
    obs = observations()
    np.testing.assert_array_equal(policy.predict(obs)[0], trusted.predict(obs, deterministic=True)[0])
    assert policy.predict(obs[0])[0].shape == ()
    # loaded for prediction: no training buffer of the file's size
    if algo == "dqn":
        assert model.replay_buffer.buffer_size == 1
    else:
        assert model.rollout_buffer.buffer_size == 1 and trusted.n_steps > 1


def test_a_users_model_in_the_comparison(models: dict[str, Path], tmp_path: Path) -> None:
    """``scripts.compare --policies FILE.zip`` runs a plain SB3 model like any policy."""
    from scripts.compare import main as compare_main

    argv = ["--protocols", "paper-small", "--policies", str(models["a2c"]), "--out", str(tmp_path / "out")]
    assert compare_main([*argv, "--workers", "1", "--no-progress"]) == 0
    assert (tmp_path / "out" / "paper-small.json").is_file()


@pytest.mark.parametrize("algo", ALGOS)
@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_the_env_observation_in_float32_or_float64_is_accepted(
    algo: str, dtype: Any, models: dict[str, Path], tmp_path: Path, no_unpickling: None
) -> None:
    env = pushenv.observation.observation_space()
    space = spaces.Box(env.low.astype(dtype), env.high.astype(dtype), dtype=dtype)
    path = with_space(models[algo], tmp_path / "typed.zip", "observation_space", space)
    model = load_model(path)
    assert model.observation_space.dtype == dtype and model.observation_space.shape == (10,)
    np.testing.assert_allclose(model.observation_space.low, env.low, rtol=1e-7)
    original = load_model(models[algo])
    obs = observations()
    np.testing.assert_array_equal(
        model.predict(obs, deterministic=True)[0], original.predict(obs, deterministic=True)[0]
    )


@pytest.mark.parametrize(
    ("space", "why"),
    [
        (spaces.Box(-100.0, 350.0, (10,), np.float16), "dtype float16, not float32 or float64"),
        (spaces.Box(-100, 350, (10,), np.int64), "dtype int64, not float32 or float64"),
        (spaces.Box(-np.inf, np.inf, (10,), np.float32), "other bounds (low)"),
        (spaces.MultiBinary(10), "not a Box"),
    ],
)
def test_an_observation_space_of_another_dtype_or_kind_is_refused(
    space: gym.Space[Any], why: str, models: dict[str, Path], tmp_path: Path, no_unpickling: None
) -> None:
    path = with_space(models["ppo"], tmp_path / "typed.zip", "observation_space", space)
    with pytest.raises(ValueError, match=re.escape(f"({why}), but the env gives Box(shape (10,)")) as error:
        load_model(path)
    assert "typed.zip: the model does not fit the env" in str(error.value)


@pytest.mark.parametrize("algo", ALGOS)
def test_a_model_of_another_env_is_refused_naming_both_spaces(algo: str, tmp_path: Path) -> None:
    path = tmp_path / "cartpole.zip"
    tiny(algo, gym.make("CartPole-v1")).save(path)
    env = pushenv.observation.observation_space()
    with pytest.raises(ValueError) as error:
        pushenv_agents.load_agent(path)
    message = str(error.value)
    assert message.startswith(f"{path}: the model does not fit the env: it observes Box(shape (4,), float32, low [-4.8")
    assert "(another shape), but the env gives Box(shape (10,), " + f"{env.dtype}, low [-100 -100 -3.1415927" in message
    assert "(a file may hold it as float32 or float64); a model file must be trained on the env's own" in message
    assert "\n" not in message


@pytest.mark.parametrize("algo", ALGOS)
def test_a_model_of_other_actions_is_refused_naming_both_spaces(
    algo: str, models: dict[str, Path], tmp_path: Path
) -> None:
    path = with_space(models[algo], tmp_path / "actions.zip", "action_space", spaces.Discrete(4))
    with pytest.raises(ValueError, match=re.escape("acts in Discrete(4) (another number of actions), but the env")):
        load_model(path)
    path = with_space(models[algo], tmp_path / "box.zip", "action_space", spaces.Box(-1.0, 1.0, (2,)))
    with pytest.raises(ValueError, match=re.escape("acts in Box(shape (2,), float32, low [-1 -1], high [1 1]) (not")):
        load_model(path)


@pytest.mark.parametrize("algo", ALGOS)
@pytest.mark.parametrize("policy", ["MlpPolicy", "project"])
def test_a_model_on_the_features_names_the_converter_whatever_its_policy(
    algo: str, policy: str, tmp_path: Path
) -> None:
    """Told apart by its observation space (the features' Box), not its policy class."""
    from pushenv_agents.features import feature_space

    class Features(gym.Env[np.ndarray, np.int64]):
        observation_space = feature_space()
        action_space = spaces.Discrete(20)

    path = tmp_path / "old.zip"
    model = tiny(algo, Features()) if policy == "MlpPolicy" else None
    if model is None:
        from pushenv_agents.extractor import POLICIES

        kwargs = {"ppo": {"n_steps": 16, "batch_size": 16}, "a2c": {"n_steps": 8}, "dqn": {"buffer_size": 100}}[algo]
        model = sb3_class(algo)(POLICIES["dqn" if algo == "dqn" else "ppo"], Features(), device="cpu", **kwargs)
    model.save(path)
    for load in (load_model, pushenv_agents.load_agent):
        with pytest.raises(FeatureFormatError, match=re.escape(f"python -m pushenv_agents.convert {path} NEW.zip")):
            load(path)


def test_the_converter_on_a_model_of_the_env_says_so_in_one_line(
    models: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from pushenv_agents.convert import main as convert_main

    assert convert_main([str(models["ppo"]), str(tmp_path / "new.zip")]) == 2
    out, err = capsys.readouterr()
    assert out == "" and err.count("\n") == 1 and "Traceback" not in err
    assert err.startswith(f"error: {models['ppo']}: the model already observes the env's observation (Box(shape (10,)")
    assert err.endswith("nothing to convert: load it as it is\n")
    assert not (tmp_path / "new.zip").exists()
    assert convert_main([str(tmp_path / "missing.zip"), str(tmp_path / "new.zip")]) == 2
    assert "missing.zip' does not exist" in capsys.readouterr().err
    cartpole = tmp_path / "cartpole.zip"
    tiny("ppo", gym.make("CartPole-v1")).save(cartpole)
    assert convert_main([str(cartpole), str(tmp_path / "new.zip")]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"error: {cartpole}: not a model on the 23 features of pushenv_agents.features: it observes")
    assert "Box(shape (4,), float32" in err and "not Box(shape (23,), float32, low [-2 -2" in err
    assert err.count("\n") == 1 and not (tmp_path / "new.zip").exists()


# -- policy_kwargs ---------------------------------------------------------------------------------


def test_the_activation_and_optimizer_lists_are_torch_classes() -> None:
    import torch

    assert {str(getattr(torch.nn, name)): name for name in ACTIVATION_NAMES} == ACTIVATIONS
    assert {str(getattr(torch.optim, name)): name for name in OPTIMIZERS.values()} == OPTIMIZERS


@pytest.mark.parametrize(
    ("algo", "policy_kwargs"),
    [
        (
            "ppo",
            {
                "net_arch": {"pi": [32, 16], "vf": [8]},
                "activation_fn": "Tanh",
                "ortho_init": False,
                "log_std_init": -0.5,
                "share_features_extractor": False,
                "optimizer_class": "AdamW",
                "optimizer_kwargs": {"eps": 1e-6, "weight_decay": 0.01, "betas": (0.8, 0.99), "amsgrad": True},
            },
        ),
        ("a2c", {"net_arch": [24], "activation_fn": "GELU", "optimizer_kwargs": {"alpha": 0.9, "eps": 1e-4}}),
        ("a2c", {"activation_fn": "ELU", "optimizer_class": "Adam", "normalize_images": False}),
        ("dqn", {"net_arch": [16, 16], "activation_fn": "SiLU", "optimizer_class": "SGD", "optimizer_kwargs": {}}),
        ("dqn", {"net_arch": [], "optimizer_kwargs": {"momentum": 0.5}, "optimizer_class": "RMSprop"}),
    ],
)
def test_plain_valued_policy_kwargs_are_rebuilt(
    algo: str, policy_kwargs: dict[str, Any], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import torch

    kwargs = dict(policy_kwargs)
    if "activation_fn" in kwargs:
        kwargs["activation_fn"] = getattr(torch.nn, kwargs["activation_fn"])
    if "optimizer_class" in kwargs:
        kwargs["optimizer_class"] = getattr(torch.optim, kwargs["optimizer_class"])
    path = train(algo, tmp_path / "kwargs.zip", policy_kwargs=kwargs)
    trusted = plain_sb3(path, algo)
    import stable_baselines3.common.save_util as save_util

    monkeypatch.setattr(save_util.cloudpickle, "loads", lambda *a, **k: pytest.fail("unpickled"))
    model = load_model(path)
    same_model(model, trusted)
    assert type(model.policy.optimizer) is type(trusted.policy.optimizer)
    assert model.policy.optimizer.defaults == trusted.policy.optimizer.defaults


@pytest.mark.parametrize(
    ("algo", "change", "why"),
    [
        ("ppo", {"features_extractor_class": "<class 'x.Y'>"}, "has unexpected key(s) 'features_extractor_class'"),
        ("dqn", {"ortho_init": False}, "has unexpected key(s) 'ortho_init'"),  # not an argument of DQN's policies
        ("ppo", {"optimizer_kwargs": {"lr": 1.0}}, "has optimizer_kwargs key(s) 'lr', which torch.optim.Adam"),
        ("a2c", {"optimizer_kwargs": {"betas": [0.9, 0.99]}}, "key(s) 'betas', which torch.optim.RMSprop does not"),
        ("ppo", {"optimizer_kwargs": {"eps": "1e-5"}}, "has optimizer_kwargs eps = '1e-5', which is not a plain"),
        ("ppo", {"optimizer_kwargs": {"betas": [0.9]}}, "optimizer_kwargs betas = [0.9], which is not a plain bool"),
        ("ppo", {"net_arch": {"pi": [8], "qf": [8]}}, "whose keys are not pi and vf"),
        ("dqn", {"net_arch": {"pi": [8]}}, "is not at most 8 layers of 1..4096 units"),
        ("a2c", {"net_arch": [8] * 9}, "is not at most 8 layers of 1..4096 units"),
        ("ppo", {"share_features_extractor": 1}, "has share_features_extractor 1, not a bool"),
        ("a2c", {"optimizer_class": "<class 'torch.optim.lbfgs.LBFGS'>"}, "has optimizer_class \"<class 'torch.optim"),
    ],
)
def test_policy_kwargs_off_the_list_are_refused_naming_the_key(
    algo: str, change: dict[str, Any], why: str, models: dict[str, Path], tmp_path: Path, no_unpickling: None
) -> None:
    marker = tmp_path / "marker"
    def edit(data: dict[str, Any]) -> None:
        entry = data["policy_kwargs"]
        described = {k: v for k, v in entry.items() if k != ":serialized:"} if ":serialized:" in entry else entry
        data["policy_kwargs"] = {
            ":type:": "<class 'dict'>",
            **{k: v for k, v in described.items() if k != ":type:"},
            **change,
            ":serialized:": payload(marker)[":serialized:"],
        }

    path = rewrite(models[algo], tmp_path / "kwargs.zip", edit)
    with pytest.raises(CorruptFileError, match=r"kwargs\.zip: policy_kwargs .*" + re.escape(why)) as error:
        load_model(path)
    assert "not loaded" in str(error.value)
    assert not marker.exists()


# -- entries and algorithms ------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("algo", "key"),
    [
        ("ppo", "observation_space"),
        ("ppo", "clip_range"),
        ("ppo", "lr_schedule"),
        ("a2c", "action_space"),
        ("a2c", "policy_kwargs"),  # A2C's RMSprop is a class: the whole entry is a pickle
        ("a2c", "ep_info_buffer"),
        ("dqn", "exploration_schedule"),
        ("dqn", "train_freq"),
        ("dqn", "_last_obs"),
    ],
)
def test_a_pickle_in_an_entry_with_a_stand_in_is_never_run(
    algo: str, key: str, models: dict[str, Path], tmp_path: Path
) -> None:
    marker = tmp_path / "marker"
    def edit(data: dict[str, Any]) -> None:
        assert ":serialized:" in data[key]
        data[key][":serialized:"] = payload(marker)[":serialized:"]

    path = rewrite(models[algo], tmp_path / "evil.zip", edit)
    model = load_model(path)
    assert not marker.exists()
    same_model(model, plain_sb3(models[algo], algo))


@pytest.mark.parametrize("algo", ALGOS)
def test_a_policy_class_or_buffer_class_off_the_list_is_refused(
    algo: str, models: dict[str, Path], tmp_path: Path
) -> None:
    import collections
    import os

    for key, value, message in (
        ("policy_class", os.system, "its policy class ('posix', 'system') is not one of the policies"),
        ("policy_class", collections.OrderedDict, "its policy class ('collections', 'OrderedDict')"),
        (
            "replay_buffer_class" if algo == "dqn" else "rollout_buffer_class",
            collections.OrderedDict,
            "is a pickled",
        ),
    ):

        def edit(data: dict[str, Any]) -> None:
            data[key][":serialized:"] = base64.b64encode(pickle.dumps(value)).decode()  # noqa: B023

        path = rewrite(models[algo], tmp_path / "off.zip", edit)
        with pytest.raises(CorruptFileError, match=re.escape(message)):
            load_model(path)


def test_ppo_and_a2c_are_told_apart_by_ppos_entries(models: dict[str, Path], tmp_path: Path) -> None:
    from stable_baselines3.common.save_util import data_to_json

    def half_ppo(data: dict[str, Any]) -> None:
        data["n_epochs"] = 10

    with pytest.raises(CorruptFileError, match=re.escape("PPO's entries ['n_epochs'] but not ['clip_range'")):
        load_model(rewrite(models["a2c"], tmp_path / "half.zip", half_ppo))

    def a2c_with_clip(data: dict[str, Any]) -> None:
        data["clip_range"] = json.loads(data_to_json({"clip_range": lambda _: 0.2}))["clip_range"]

    def ppo_without(data: dict[str, Any]) -> None:
        for key in ("n_epochs", "clip_range", "batch_size"):
            del data[key]

    assert detect_algo(rewrite(models["ppo"], tmp_path / "as-a2c.zip", ppo_without)) == "a2c"
    with pytest.raises(CorruptFileError, match="PPO's entries"):
        detect_algo(rewrite(models["a2c"], tmp_path / "clip.zip", a2c_with_clip))
    for algo in ("ppo", "a2c"):
        with pytest.raises(ValueError, match=re.escape(f"a {algo.upper()} model, not DQN")):
            load_sb3_model(models[algo], "dqn")


class ContinuousActions(gym.Env[np.ndarray, np.ndarray]):
    """The env's observation with a Box of actions: what SAC and TD3 need (never stepped here)."""

    observation_space = pushenv.observation.observation_space()
    action_space = spaces.Box(-1.0, 1.0, (2,), np.float32)


@pytest.mark.parametrize(("algo", "named"), [("SAC", "an SB3 SAC model"), ("TD3", "an SB3 TD3 (or DDPG) model")])
def test_a_model_of_an_algorithm_the_agents_do_not_load_is_named_as_such(
    algo: str, named: str, tmp_path: Path, no_unpickling: None
) -> None:
    """A real SB3 SAC or TD3 file (members for its actor and critic): the message says what the file
    is, from its data's policy class (read, not unpickled), and what the agents load."""
    import stable_baselines3

    cls = getattr(stable_baselines3, algo)
    path = tmp_path / f"{algo.lower()}.zip"
    cls("MlpPolicy", ContinuousActions(), buffer_size=10, policy_kwargs={"net_arch": [8]}, device="cpu").save(path)
    module = f"stable_baselines3.{algo.lower()}.policies.{algo}Policy"
    start = f"{path}: {named} (its policy class {module})"
    assert_refused_by_every_loader(path, start, absent="does not write")


def assert_refused_by_every_loader(path: Path, start: str, absent: str) -> None:
    """Every loader (``load_agent``, ``load_model``, ``load_sb3_model``) refuses ``path`` with a
    message that starts with ``start``, says what the agents load, and does not say ``absent``."""
    for load in (pushenv_agents.load_agent, load_model, load_sb3_model):
        with pytest.raises(CorruptFileError) as info:
            load(path)
        message = str(info.value)
        assert message.startswith(start), message
        assert "the agents load only SB3's PPO, A2C and DQN models" in message and absent not in message


@pytest.mark.parametrize(
    ("module", "name", "named"),
    [
        ("sb3_contrib.qrdqn.policies", "QRDQNPolicy", "an sb3-contrib QR-DQN model"),
        ("sb3_contrib.common.maskable.policies", "MaskableActorCriticPolicy", "an sb3-contrib MaskablePPO model"),
    ],
)
def test_a_model_of_an_sb3_contrib_algorithm_is_named_as_such(
    module: str, name: str, named: str, models: dict[str, Path], tmp_path: Path, no_unpickling: None
) -> None:
    """SB3's own members, a policy class of sb3-contrib (not installed: the reference is only read)."""
    reference = base64.b64encode(b"\x80\x02c" + f"{module}\n{name}\n".encode() + b".").decode()

    def edit(data: dict[str, Any]) -> None:
        data["policy_class"] = {":type:": "<class 'abc.ABCMeta'>", ":serialized:": reference, "__module__": module}

    path = rewrite(models["dqn"], tmp_path / "contrib.zip", edit)
    with pytest.raises(CorruptFileError) as info:
        load_model(path)
    assert str(info.value).startswith(f"{path}: {named} (its policy class {module}.{name}); the agents load only")


def test_a_trpo_model_is_named_as_such(models: dict[str, Path], tmp_path: Path, no_unpickling: None) -> None:
    """sb3-contrib's TRPO saves SB3's own actor-critic policy class: its conjugate-gradient entries
    name it, not an A2C's message about entries an A2C does not save."""

    def as_trpo(data: dict[str, Any]) -> None:  # what TRPO saves beside an A2C's entries
        data.update(cg_max_steps=15, cg_damping=0.1, line_search_shrinking_factor=0.8, line_search_max_iter=10)

    path = rewrite(models["a2c"], tmp_path / "trpo.zip", as_trpo)
    start = f"{path}: an sb3-contrib TRPO model (its entries cg_max_steps, cg_damping"
    assert_refused_by_every_loader(path, start, absent="A2C model saves")


def test_an_entry_of_another_algorithm_is_refused(models: dict[str, Path], tmp_path: Path) -> None:
    """Each algorithm has its own stand-ins: an A2C has no exploration schedule to rebuild."""
    from stable_baselines3.common.save_util import data_to_json

    def edit(data: dict[str, Any]) -> None:
        data["exploration_schedule"] = json.loads(data_to_json({"x": lambda _: 0.1}))["x"]

    with pytest.raises(CorruptFileError, match=r"entry 'exploration_schedule' is not one an SB3 A2C model saves"):
        load_model(rewrite(models["a2c"], tmp_path / "extra.zip", edit))


def test_schedules_are_rebuilt_from_their_description_or_stand_in_for_prediction(tmp_path: Path) -> None:
    from stable_baselines3.common.utils import LinearSchedule

    linear = train("ppo", tmp_path / "linear.zip", learning_rate=LinearSchedule(1e-3, 1e-4, 0.5), clip_range=0.3)
    model, trusted = load_model(linear), plain_sb3(linear, "ppo")
    for progress in (1.0, 0.75, 0.2):
        assert model.lr_schedule(progress) == trusted.lr_schedule(progress)
        assert model.clip_range(progress) == trusted.clip_range(progress) == 0.3
    assert load_sb3_model(linear).lr_schedule(0.75) == trusted.lr_schedule(0.75)  # also when not for prediction

    function = train("ppo", tmp_path / "function.zip", learning_rate=lambda p: 3e-4 * p, clip_range=lambda p: 0.1 * p)
    model, trusted = load_model(function), plain_sb3(function, "ppo")
    same_model(model, trusted)
    assert model.lr_schedule(1.0) == 0.0 and model.clip_range(1.0) == 0.0  # constants: prediction never uses them
    assert model.policy.optimizer.param_groups[0]["lr"] == trusted.policy.optimizer.param_groups[0]["lr"]
    with pytest.raises(CorruptFileError, match=r"function\.zip: its data entry 'learning_rate' is a pickled"):
        load_sb3_model(function)  # loaded to be trained further: no made-up schedule


@pytest.mark.parametrize("shape", [10, "10", None, [10, 1], {"a": 1}])
def test_a_space_description_of_an_odd_shape_is_refused_not_crashed_on(
    shape: Any, models: dict[str, Path], tmp_path: Path
) -> None:
    def edit(data: dict[str, Any]) -> None:
        data["observation_space"]["_shape"] = shape

    with pytest.raises(ValueError, match=r"odd\.zip: the model does not fit the env: it observes Box\(shape .*another"):
        load_model(rewrite(models["ppo"], tmp_path / "odd.zip", edit))
