"""The shipped models load with plain SB3 from any working folder; ``resave`` rewrites only ``data``."""

from __future__ import annotations

import base64
import io
import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

import pushenv
import pushenv_agents
from pushenv.io import CorruptFileError
from pushenv.observation import observation_space
from pushenv_agents.loading import global_reference, read_data
from pushenv_agents.paths import SHIPPED_MODELS_DIR

SHIPPED = sorted(SHIPPED_MODELS_DIR.glob("*.zip"))
POLICY_NAMES = {"ppo": "EgocentricActorCriticPolicy", "dqn": "EgocentricDQNPolicy", "bc": "EgocentricActorCriticPolicy"}


def test_the_shipped_models_name_the_installed_policy_class_and_the_float32_space() -> None:
    assert len(SHIPPED) == 45  # PPO, DQN and BC (a PPO file), 3 training scenarios x 5 seeds each
    for path in SHIPPED:
        data = read_data(path)
        algo = path.name.split("-")[0]
        assert global_reference(data["policy_class"]) == ("pushenv_agents.extractor", POLICY_NAMES[algo]), path
        assert data["observation_space"]["dtype"] == "float32", path
        card = json.loads(path.with_suffix(".json").read_text())
        assert card["policy"] == f"pushenv_agents.extractor.{POLICY_NAMES[algo]}" and "float32" in card["observation"]


PLAIN_LOAD = """
import json, sys
import gymnasium as gym
import numpy as np
from stable_baselines3 import DQN, PPO
import pushenv

out = {}
for name in sys.argv[1:]:
    path, algo = name.split("=")
    model = (PPO if algo == "ppo" else DQN).load(path, device="cpu")
    env = gym.make("pushenv/PushRandom-v0")
    obs = np.stack([env.reset(seed=seed)[0] for seed in range(8)])
    actions, _ = model.predict(obs, deterministic=True)
    out[algo] = {
        "actions": np.asarray(actions).tolist(),
        "policy": type(model.policy).__module__ + "." + type(model.policy).__name__,
        "space": str(model.observation_space.dtype),
        "agents_loaded": "agents" in sys.modules or "planners" in sys.modules,
    }
print(json.dumps(out))
"""


def test_plain_sb3_loads_shipped_models_from_a_folder_with_decoy_agents_and_planners(tmp_path: Path) -> None:
    """``PPO.load`` / ``DQN.load`` in a fresh process whose working folder (first on sys.path) holds
    ``agents/`` and ``planners/`` packages that refuse to import: the pickled policy class is found by
    its installed name, and the actions are those of ``load_agent`` on the same observations."""
    for package in ("agents", "planners"):
        (tmp_path / package).mkdir()
        (tmp_path / package / "__init__.py").write_text(f'raise ImportError("decoy {package} imported")\n')
    (tmp_path / "agents" / "extractor.py").write_text('raise ImportError("decoy agents.extractor imported")\n')
    models = {algo: SHIPPED_MODELS_DIR / f"{algo}-random-seed0.zip" for algo in ("ppo", "dqn")}
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    done = subprocess.run(
        [sys.executable, "-c", PLAIN_LOAD, *(f"{path}={algo}" for algo, path in models.items())],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    assert "deserialize" not in done.stderr.lower(), done.stderr
    result = json.loads(done.stdout.strip().splitlines()[-1])
    env_ = gym.make("pushenv/PushRandom-v0")
    obs = np.stack([env_.reset(seed=seed)[0] for seed in range(8)])
    for algo, path in models.items():
        got = result[algo]
        assert got["policy"] == f"pushenv_agents.extractor.{POLICY_NAMES[algo]}" and got["space"] == "float32"
        assert not got["agents_loaded"]
        expected = pushenv_agents.load_agent(path).predict(obs)[0]
        assert got["actions"] == expected.tolist() and all(0 <= a < pushenv.N_MOTIONS for a in got["actions"])


class FakeEnv(gym.Env[np.ndarray, np.int64]):
    def __init__(self, observation_space: spaces.Box) -> None:
        self.observation_space, self.action_space = observation_space, spaces.Discrete(pushenv.N_MOTIONS)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        return self.observation_space.sample(), {}

    def step(self, action: np.int64) -> tuple[np.ndarray, float, bool, bool, dict]:
        return self.observation_space.sample(), 0.0, True, False, {}


def old_model(algo: str, path: Path, space: spaces.Box | None = None) -> Path:
    """A model of the extractor's policy as saved before: float64 observation space, the policy
    class pickled under the module's old import name ``agents.extractor``."""
    from stable_baselines3 import DQN, PPO

    from pushenv_agents.extractor import POLICIES

    env = FakeEnv(observation_space(dtype=np.float64) if space is None else space)
    extra: dict[str, Any] = {"n_steps": 16, "batch_size": 16} if algo == "ppo" else {"buffer_size": 100}
    (PPO if algo == "ppo" else DQN)(POLICIES[algo], env, device="cpu", seed=1, **extra).save(path)
    old_reference = f"cagents.extractor\n{POLICY_NAMES[algo]}\n.".encode()  # a protocol-0 pickle of the global
    with zipfile.ZipFile(path) as zin:
        members = {item.filename: zin.read(item.filename) for item in zin.infolist()}
    data = json.loads(members["data"])
    data["policy_class"][":serialized:"] = base64.b64encode(old_reference).decode()
    members["data"] = json.dumps(data).encode()
    with zipfile.ZipFile(path, "w") as zout:
        for name, content in members.items():
            zout.writestr(name, content)
    return path


@pytest.mark.parametrize("algo", ["ppo", "dqn"])
def test_resave_names_the_installed_class_and_the_float32_space_and_keeps_every_weight(
    algo: str, tmp_path: Path
) -> None:
    import torch

    from pushenv_agents.convert import main

    old = old_model(algo, tmp_path / "old.zip")
    assert global_reference(read_data(old)["policy_class"]) == ("agents.extractor", POLICY_NAMES[algo])
    obs = np.stack([gym.make("pushenv/PushRandom-v0").reset(seed=s)[0] for s in range(5)])
    old_actions = pushenv_agents.load_agent(old).predict(obs)[0]  # the loader reads the old format as it is
    new = tmp_path / "new.zip"
    new.write_bytes(old.read_bytes())
    assert main(["--resave", str(new)]) == 0
    before, after = read_data(old), read_data(new)
    assert global_reference(after["policy_class"]) == ("pushenv_agents.extractor", POLICY_NAMES[algo])
    assert after["observation_space"]["dtype"] == "float32"
    assert sorted(k for k in before if before[k] != after[k]) == ["observation_space", "policy_class"]
    with zipfile.ZipFile(old) as zo, zipfile.ZipFile(new) as zn:
        assert zo.namelist() == zn.namelist()
        assert all(zo.read(m) == zn.read(m) for m in zo.namelist() if m != "data")
        a, b = (torch.load(io.BytesIO(z.read("policy.pth")), weights_only=True) for z in (zo, zn))
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    policy = pushenv_agents.load_agent(new)  # the loader's checks pass: the env's float32 Box
    assert (policy.predict(obs)[0] == old_actions).all()
    assert main(["--resave", str(new)]) == 0  # a resaved model resaves to the same data
    assert read_data(new) == after


def test_resave_refuses_other_models_naming_the_file(tmp_path: Path) -> None:
    from stable_baselines3 import DQN

    from pushenv_agents.convert import resave
    from pushenv_agents.features import feature_space

    features = tmp_path / "features.zip"
    DQN("MlpPolicy", FakeEnv(feature_space()), buffer_size=100, device="cpu").save(features)
    with pytest.raises(CorruptFileError, match=r"features\.zip: not a model of pushenv_agents.extractor"):
        resave(features)
    wide = old_model("dqn", tmp_path / "wide.zip", spaces.Box(-1e3, 1e3, (10,), np.float64))
    with pytest.raises(ValueError, match=r"wide\.zip: the model does not fit the env"):
        resave(wide)
    before = features.read_bytes()
    with pytest.raises(SystemExit):
        from pushenv_agents.convert import main

        main([str(features)])  # convert needs OLD NEW
    assert features.read_bytes() == before


def test_ctrl_c_in_the_converter_is_one_line_and_exit_130(tmp_path: Path, monkeypatch, capsys) -> None:  # type: ignore[no-untyped-def]
    import pushenv_agents.convert as convert

    def interrupted(path: Path) -> Path:
        raise KeyboardInterrupt

    monkeypatch.setattr(convert, "resave", interrupted)
    assert convert.main(["--resave", str(tmp_path / "a.zip")]) == 130
    err = capsys.readouterr().err
    assert err.startswith("interrupted:") and len(err.strip().splitlines()) == 1
