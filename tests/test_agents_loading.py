"""Loading a model file runs nothing from it, and a model that does not fit the env is refused.

The malicious files are copies of a shipped model whose ``data`` JSON carries a pickle that would
create a marker file when unpickled; the marker must never appear.
"""

from __future__ import annotations

import base64
import json
import os
import pickle
import re
import warnings
import zipfile
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

import pushenv
import pushenv.observation
import pushenv_agents
from pushenv.io import CorruptFileError
from pushenv_agents.features import feature_space
from pushenv_agents.loading import global_reference


class CreatesMarker:
    """Unpickling this opens (creates) the marker file: stands for any code a pickle can run."""

    def __init__(self, marker: Path) -> None:
        self.marker = str(marker)

    def __reduce__(self) -> tuple[Any, tuple[str, str]]:
        return (open, (self.marker, "w"))


def payload(marker: Path, **described: Any) -> dict[str, Any]:
    """A ``data`` entry as SB3 writes one: a description and the base64 pickle under ':serialized:'."""
    return {**described, ":serialized:": base64.b64encode(pickle.dumps(CreatesMarker(marker))).decode()}


def rewrite(source: Path, target: Path, edit: Any) -> Path:
    """Copy the SB3 zip ``source`` to ``target`` with ``edit(data)`` applied to its JSON ``data``."""
    with zipfile.ZipFile(source) as zin, zipfile.ZipFile(target, "w") as zout:
        for item in zin.infolist():
            content = zin.read(item.filename)
            if item.filename == "data":
                data = json.loads(content)
                edit(data)
                content = json.dumps(data).encode()
            zout.writestr(item, content)
    return target


def observations(n: int = 20) -> np.ndarray:
    env = gym.make(pushenv.ENV_ID, scenario="random")
    return np.stack([env.reset(seed=s)[0] for s in range(n)])


@pytest.fixture
def no_unpickling(monkeypatch: pytest.MonkeyPatch) -> None:
    """Any unpickling by SB3's loader fails the test."""
    import stable_baselines3.common.save_util as save_util

    from pushenv_agents.features import egocentric_features

    egocentric_features(observations(1))  # numba reads its on-disk cache of the compiled features with pickle: first

    def refuse(*args: Any, **kwargs: Any) -> None:
        raise AssertionError("the loader unpickled an entry of the model file")

    monkeypatch.setattr(save_util.cloudpickle, "loads", refuse)
    monkeypatch.setattr(pickle, "loads", refuse)


@pytest.mark.parametrize("algo", ["ppo", "dqn"])
def test_shipped_models_load_without_unpickling_anything(algo: str, no_unpickling: None) -> None:
    for scenario in ("paper", "random"):
        policy = pushenv_agents.load_agent(algo, scenario)
        actions, _ = policy.predict(observations(5))
        assert actions.shape == (5,)


@pytest.mark.parametrize("algo", ["ppo", "dqn"])
@pytest.mark.parametrize("key", ["observation_space", "action_space", "lr_schedule", "ep_info_buffer"])
def test_a_pickle_in_an_entry_with_a_stand_in_is_never_run(algo: str, key: str, tmp_path: Path) -> None:
    """The entry's pickle is replaced by a crafted one; the loader supplies the entry itself."""
    marker = tmp_path / "marker"
    source = pushenv_agents.shipped_model_path(algo, "random")

    def edit(data: dict[str, Any]) -> None:
        data[key] = payload(marker, **{k: v for k, v in data[key].items() if k != ":serialized:"})

    evil = rewrite(source, tmp_path / "evil.zip", edit)
    policy = pushenv_agents.load_agent(evil)
    assert not marker.exists()
    obs = observations()
    np.testing.assert_array_equal(policy.predict(obs)[0], pushenv_agents.load_agent(source).predict(obs)[0])


@pytest.mark.parametrize(
    ("key", "message"),
    [
        ("policy_class", "policy class"),  # the one entry naming what to build: a bare class reference only
        ("policy_kwargs", "policy_kwargs is a pickled <class 'builtins.object'>, not a dict"),  # not a described dict
        ("evil", "'evil' is not one an SB3 PPO model saves"),  # an entry SB3 does not even know
        ("_last_obs", None),  # a known entry: replaced (empty), not run
    ],
)
def test_a_pickle_in_any_other_entry_is_refused_or_replaced(key: str, message: str | None, tmp_path: Path) -> None:
    marker = tmp_path / "marker"

    def edit(data: dict[str, Any]) -> None:
        data[key] = payload(marker, **{":type:": "<class 'builtins.object'>"})

    evil = rewrite(pushenv_agents.shipped_model_path("ppo", "paper"), tmp_path / "evil.zip", edit)
    if message is None:
        pushenv_agents.load_agent(evil)
    else:
        with pytest.raises(CorruptFileError, match=message) as error:
            pushenv_agents.load_agent(evil)
        assert "evil.zip" in str(error.value)
    assert not marker.exists()


def described(entry: dict[str, Any], **changes: Any) -> dict[str, Any]:
    """A serialized entry's JSON description (everything but the pickle), with ``changes``."""
    return {**{k: v for k, v in entry.items() if k != ":serialized:"}, **changes}


def test_policy_kwargs_are_rebuilt_from_their_description_not_unpickled(tmp_path: Path) -> None:
    """A ReLU PPO's policy_kwargs is a pickle (it holds a class); its JSON description rebuilds it."""
    import torch
    from stable_baselines3 import PPO

    marker = tmp_path / "marker"
    source = pushenv_agents.shipped_model_path("ppo", "random")

    def edit(data: dict[str, Any]) -> None:
        assert data["policy_kwargs"]["activation_fn"] == "<class 'torch.nn.modules.activation.ReLU'>"
        data["policy_kwargs"] = payload(marker, **described(data["policy_kwargs"]))

    evil = rewrite(source, tmp_path / "evil.zip", edit)
    policy = pushenv_agents.load_agent(evil)
    assert not marker.exists()
    assert isinstance(policy.model.policy.mlp_extractor.policy_net[1], torch.nn.ReLU)
    trusted = PPO.load(source, device="cpu")  # a shipped (trusted) file, unpickled by SB3 itself
    assert isinstance(trusted.policy.mlp_extractor.policy_net[1], torch.nn.ReLU)
    obs = observations()
    np.testing.assert_array_equal(policy.predict(obs)[0], trusted.predict(obs, deterministic=True)[0])
    with torch.no_grad():
        probs = [
            m.policy.get_distribution(m.policy.obs_to_tensor(obs)[0]).distribution.probs
            for m in (policy.model, trusted)
        ]
    torch.testing.assert_close(probs[0], probs[1], rtol=0, atol=0)


ONLY_SERIALIZED = (
    re.escape("a PPO file's policy_kwargs may hold only net_arch, activation_fn, ")
    + ".*"
    + re.escape(
        "(activation_fn and optimizer_class only in SB3's serialized description form, by name from fixed lists)"
    )
    + "; not loaded"
)


@pytest.mark.parametrize(
    ("change", "why"),
    [
        (  # a class off the list (it needs arguments SB3 never passes)
            {"activation_fn": "<class 'torch.nn.modules.activation.Threshold'>"},
            "has activation_fn \"<class 'torch.nn.modules.activation.Threshold'>\", which is not one of torch's ReLU,",
        ),
        ({"activation_fn": "<built-in function system>"}, "has activation_fn '<built-in function system>', which is"),
        ({"activation_fn": 3}, "has activation_fn 3, which is not one of torch's ReLU"),
        ({"optimizer_class": "<class 'subprocess.Popen'>"}, "has optimizer_class \"<class 'subprocess.Popen'>\""),
        ({":type:": "<class 'builtins.object'>"}, "is a pickled <class 'builtins.object'>, not a dict"),
        ({"lr": 1.0}, "has unexpected key(s) 'lr'"),  # not a keyword argument of SB3's policies
        ({"features_extractor_class": "<class 'os.system'>"}, "has unexpected key(s) 'features_extractor_class'"),
        ({"ortho_init": "False"}, "has ortho_init 'False', not a bool"),
        ({"log_std_init": "nan"}, "has log_std_init 'nan', not a finite number"),
    ],
)
def test_policy_kwargs_off_the_list_are_refused(change: dict[str, Any], why: str, tmp_path: Path) -> None:
    marker = tmp_path / "marker"
    entry: dict[str, Any] = {}

    def edit(data: dict[str, Any]) -> None:
        entry.update(payload(marker, **described(data["policy_kwargs"], **change)))
        data["policy_kwargs"] = entry

    evil = rewrite(pushenv_agents.shipped_model_path("ppo", "random"), tmp_path / "evil.zip", edit)
    with pytest.raises(
        CorruptFileError, match=r"evil\.zip: policy_kwargs " + re.escape(why) + ".*" + ONLY_SERIALIZED
    ) as error:
        pushenv_agents.load_agent(evil)
    assert entry[":serialized:"][:20] not in str(error.value)  # the pickle is not shown
    assert not marker.exists()


def test_a_plain_json_activation_fn_is_refused_naming_the_accepted_form(tmp_path: Path) -> None:
    def edit(data: dict[str, Any]) -> None:
        data["policy_kwargs"] = {"net_arch": {"pi": [128, 128], "vf": [128, 128]}, "activation_fn": "Tanh"}

    plain = rewrite(pushenv_agents.shipped_model_path("ppo", "random"), tmp_path / "plain.zip", edit)
    with pytest.raises(
        CorruptFileError,
        match=r"plain\.zip: policy_kwargs has a plain-JSON activation_fn 'Tanh' \(SB3 pickles a class\); "
        + ONLY_SERIALIZED,
    ):
        pushenv_agents.load_agent(plain)


def test_a_policy_class_naming_another_global_is_refused(tmp_path: Path) -> None:
    """A pickle that only names a global (here ``os.system``) is read, not run, and refused."""

    def edit(data: dict[str, Any]) -> None:
        data["policy_class"][":serialized:"] = base64.b64encode(pickle.dumps(os.system)).decode()

    evil = rewrite(pushenv_agents.shipped_model_path("dqn", "paper"), tmp_path / "evil.zip", edit)
    with pytest.raises(CorruptFileError, match=r"evil\.zip.*policy class \('(posix|os)', 'system'\)"):
        pushenv_agents.load_agent(evil)


def test_global_reference_reads_class_pickles_without_running_them(tmp_path: Path) -> None:
    import cloudpickle
    from stable_baselines3.dqn.policies import DQNPolicy

    entry = {":serialized:": base64.b64encode(cloudpickle.dumps(DQNPolicy)).decode()}
    assert global_reference(entry) == ("stable_baselines3.dqn.policies", "DQNPolicy")
    assert global_reference(payload(tmp_path / "marker")) is None
    assert global_reference({":serialized:": "not base64 !"}) is None
    assert not (tmp_path / "marker").exists()


# -- models that do not fit the env ----------------------------------------------------------------


class FakeEnv(gym.Env[np.ndarray, np.int64]):
    def __init__(self, observation_space: spaces.Box, action_space: spaces.Discrete) -> None:
        self.observation_space = observation_space
        self.action_space = action_space

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        return self.observation_space.sample(), {}

    def step(self, action: np.int64) -> tuple[np.ndarray, float, bool, bool, dict]:
        return self.observation_space.sample(), 0.0, True, False, {}


ENV_SPACE = pushenv.observation.observation_space()


def _save(algo: str, observation_space: spaces.Box, action_space: spaces.Discrete, path: Path, policy: Any) -> Path:
    from stable_baselines3 import A2C, DQN, PPO

    cls = {"ppo": PPO, "a2c": A2C, "dqn": DQN}[algo]
    extra: dict[str, Any] = {
        "ppo": {"n_steps": 16, "batch_size": 16},
        "a2c": {"n_steps": 4},
        "dqn": {"buffer_size": 100},
    }
    cls(policy, FakeEnv(observation_space, action_space), device="cpu", **extra[algo]).save(path)
    return path


ENV_TEXT = re.escape(f"but the env gives Box(shape (10,), {ENV_SPACE.dtype}, low [-100 -100 -3.1415927 -100 -100 0 0 0")


@pytest.mark.parametrize("algo", ["ppo", "dqn"])
@pytest.mark.parametrize(
    ("observation_space", "action_space", "message"),
    [
        (
            ENV_SPACE,
            spaces.Discrete(5),
            re.escape("acts in Discrete(5) (another number of actions), but the env gives Discrete(20)"),
        ),
        (
            spaces.Box(-2.0, 2.0, (23,), np.float64),  # the features' shape, not their Box
            spaces.Discrete(20),
            re.escape("observes Box(shape (23,), float64, low [-2 -2 -2 -2 -2 -2 -2 -2 -2 -2 -2 -2 ...]") + ".*"
            r"\(another shape\), " + ENV_TEXT,
        ),
        (
            spaces.Box(-1e3, 1e3, (10,), np.float64),
            spaces.Discrete(20),
            re.escape("observes Box(shape (10,), float64, low [-1000 -1000")
            + r".*\(other bounds \(low\)\), "
            + ENV_TEXT,
        ),
        (
            spaces.Box(-100.0, 350.0, (10,), np.float32),
            spaces.Discrete(20),
            re.escape("observes Box(shape (10,), float32, low [-100 -100 -100") + r".*\(other bounds \(low\)\)",
        ),
    ],
)
def test_a_model_of_other_spaces_is_refused_at_load_naming_the_file(
    algo: str, observation_space: spaces.Box, action_space: spaces.Discrete, message: str, tmp_path: Path
) -> None:
    from pushenv_agents.extractor import POLICIES

    path = _save(algo, observation_space, action_space, tmp_path / f"other-{algo}.zip", POLICIES[algo])
    with pytest.raises(ValueError, match=message) as error:
        pushenv_agents.load_agent(path)
    assert str(path) in str(error.value) and "does not fit the env" in str(error.value)


@pytest.mark.parametrize("algo", ["ppo", "a2c", "dqn"])
def test_a_model_of_the_features_format_is_refused_then_converted_to_the_same_actions(
    algo: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """SB3's own MLP policy on the 23 features: load_agent names the converter, which keeps every action."""
    from stable_baselines3 import A2C, DQN, PPO

    from pushenv_agents.convert import main as convert_main
    from pushenv_agents.features import egocentric_features

    old = _save(algo, feature_space(), spaces.Discrete(20), tmp_path / "old.zip", "MlpPolicy")
    with pytest.raises(ValueError, match=r"old\.zip.*python -m pushenv_agents.convert"):
        pushenv_agents.load_agent(old)
    assert convert_main([str(old), str(tmp_path / "new.zip")]) == 0
    policy = pushenv_agents.load_agent(tmp_path / "new.zip")
    assert type(policy.model).__name__ == algo.upper()
    obs = observations(50)
    original = {"ppo": PPO, "a2c": A2C, "dqn": DQN}[algo].load(old, device="cpu")  # the test's own file: plain SB3
    np.testing.assert_array_equal(
        policy.predict(obs)[0], original.predict(egocentric_features(obs), deterministic=True)[0]
    )
    capsys.readouterr()
    assert convert_main([str(tmp_path / "new.zip"), str(tmp_path / "again.zip")]) == 2
    err = capsys.readouterr().err
    assert "new.zip: the model already observes the env's observation" in err and "nothing to convert" in err
    assert not (tmp_path / "again.zip").exists()


@pytest.mark.parametrize("algo", ["ppo", "dqn"])
def test_shipped_models_run_in_plain_sb3_on_the_plain_env(algo: str) -> None:
    from stable_baselines3 import DQN, PPO
    from stable_baselines3.common.evaluation import evaluate_policy

    path = pushenv_agents.shipped_model_path(algo, "random")
    with warnings.catch_warnings():  # SB3's own notice on n-step DQN files: the stored kwargs set it up as trained
        warnings.filterwarnings("ignore", message=r"`n_steps=\d+` is ignored", category=UserWarning)
        model = (PPO if algo == "ppo" else DQN).load(path, device="cpu")  # a shipped (trusted) file
    env = gym.make(pushenv.ENV_ID, scenario="random")
    rewards, lengths = evaluate_policy(model, env, n_eval_episodes=3, return_episode_rewards=True, warn=False)
    assert isinstance(lengths, list) and len(lengths) == 3 and all(1 <= n <= 400 for n in lengths)
    obs = observations()
    np.testing.assert_array_equal(
        model.predict(obs, deterministic=True)[0], pushenv_agents.load_agent(path).predict(obs)[0]
    )
    card = pushenv.io.load_json(path.with_suffix(".json"))
    assert card["policy"] == f"pushenv_agents.extractor.{type(model.policy).__name__}"


def test_the_comparison_on_a_crafted_model_file_runs_nothing_from_it(tmp_path: Path) -> None:
    """``scripts.compare --policies FILE.zip`` loads through ``load_agent``: the pickle is never run."""
    from scripts.compare import main as compare_main

    marker = tmp_path / "marker"

    def edit(data: dict[str, Any]) -> None:
        data["observation_space"] = payload(marker, **data["observation_space"])

    evil = rewrite(pushenv_agents.shipped_model_path("ppo", "paper"), tmp_path / "evil.zip", edit)
    argv = ["--protocols", "paper-small", "--policies", str(evil), "--out", str(tmp_path / "out"), "--workers", "1"]
    assert compare_main([*argv, "--no-progress"]) == 0
    assert not marker.exists()
    assert (tmp_path / "out" / "paper-small.json").is_file()


@pytest.mark.parametrize(
    "policy_kwargs",
    [
        {"net_arch": [10**9, 10**9]},  # building it would allocate before any weight is read
        {"net_arch": {"pi": [64] * 50, "vf": [64]}},
        {"net_arch": [64, 64], "activation_fn": "Tanh"},  # a class cannot be plain JSON: SB3 pickles an activation_fn
        {"net_arch": [64, 64], "optimizer_kwargs": {"fused": True, "lr": 1.0}},  # only the fused switch
        {"net_arch": [64, 64], "optimizer_kwargs": {"fused": "yes"}},
        ["net_arch"],
    ],
)
def test_a_file_asking_for_an_outsized_or_unusual_network_is_refused(policy_kwargs: Any, tmp_path: Path) -> None:
    def edit(data: dict[str, Any]) -> None:
        data["policy_kwargs"] = policy_kwargs

    big = rewrite(pushenv_agents.shipped_model_path("ppo", "paper"), tmp_path / "big.zip", edit)
    with pytest.raises(CorruptFileError, match=r"big\.zip.*not loaded"):
        pushenv_agents.load_agent(big)


def test_a_dqn_loaded_for_prediction_gets_no_replay_buffer_of_the_files_size() -> None:
    policy = pushenv_agents.load_agent("dqn", "random")
    assert policy.model.replay_buffer.buffer_size == 1
    assert pushenv.io.load_json(policy.path.with_suffix(".json"))["config"]["algo_config"]["buffer_size"] == 300_000
