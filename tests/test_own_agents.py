"""A researcher's own agents in the comparison: an SB3 model file trained on the env as SB3's docs
train it, a ``module:attr`` factory (a torch module behind ``BasePolicy``), through the CLI."""

from __future__ import annotations

import textwrap
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import pushenv  # noqa: F401  (registers the envs)
from pushenv.evaluation.protocols import get_protocol
from pushenv.evaluation.runner import run_episodes
from pushenv.io import load_json
from scripts import compare, record, unseen

sb3 = pytest.importorskip("stable_baselines3")

FACTORY = """
import numpy as np
import torch

from pushenv.policies import BasePolicy


class TorchPolicy(BasePolicy):
    def __init__(self, net):
        self.net = net

    def _predict(self, decoded, observation, state, episode_start, deterministic):
        with torch.no_grad():
            logits = self.net(torch.as_tensor(np.asarray(observation, dtype=np.float32)))
        return logits.argmax(dim=1).numpy(), state


def make(scenario, hidden=8, weights=None):
    if weights is not None:
        torch.load(weights)  # a file of one's own, which may be missing
    if hidden == 0:
        raise RuntimeError("hidden must be\\npositive")
    torch.manual_seed(0)
    net = torch.nn.Sequential(torch.nn.Linear(10, hidden), torch.nn.Tanh(), torch.nn.Linear(hidden, 20))
    return TorchPolicy(net)
"""


@pytest.fixture(scope="module")
def own_models(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A folder with a PPO and a DQN trained a few steps with SB3's defaults on the env's own
    observation (as SB3's docs and the README train them), and a module with a factory."""
    folder = tmp_path_factory.mktemp("own")
    env = gym.make("pushenv/PushPaper-v0")
    sb3.PPO("MlpPolicy", env, n_steps=64, batch_size=64, n_epochs=1, seed=0).learn(64).save(folder / "my_ppo")
    dqn = sb3.DQN("MlpPolicy", env, buffer_size=200, learning_starts=16, train_freq=4, seed=0)
    dqn.learn(64).save(folder / "my_dqn")
    (folder / "my_agents.py").write_text(textwrap.dedent(FACTORY))
    return folder


def test_an_sb3_model_file_and_a_factory_are_rows_of_the_comparison(
    own_models: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(own_models)  # the factory's module lives in the working folder, as a user's would
    monkeypatch.syspath_prepend(str(own_models))
    out = tmp_path / "out"
    names = ["straight", "my_ppo.zip", "my_dqn.zip", "my_agents:make", "my_agents:make:hidden=4"]
    argv = ["--protocols", "paper-small", "--policies", *names, "--out", str(out), "--workers", "1", "--no-progress"]
    assert compare.main(argv) == 0
    doc = load_json(out / "paper-small.json")
    labels = [s["policy"] for s in doc["summary"]]
    assert labels == ["straight", "my_ppo.zip", "my_dqn.zip", "my_agents:make", "my_agents:make(hidden=4)"]
    assert all(s["episodes"] == 5 for s in doc["summary"])
    # the model file is evaluated as it is: the same episodes as plain SB3's own load
    protocol = get_protocol("paper-small")
    plain = run_episodes(
        sb3.PPO.load(own_models / "my_ppo.zip", device="cpu"), "plain", "paper", list(enumerate(protocol.episodes))
    )
    assert [r["steps"] for r in doc["runs"]["my_ppo.zip"]] == [r.steps for r in plain]
    assert [r["success"] for r in doc["runs"]["my_ppo.zip"]] == [r.success for r in plain]


def test_a_model_of_another_env_is_refused_naming_both_spaces(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    sb3.PPO("MlpPolicy", gym.make("CartPole-v1"), n_steps=64, batch_size=64, n_epochs=1).learn(64).save(
        tmp_path / "cartpole"
    )
    argv = ["--protocols", "paper-small", "--policies", str(tmp_path / "cartpole.zip"), "--out", str(tmp_path / "o")]
    assert compare.main(argv) == 2
    err = capsys.readouterr().err
    assert "cartpole.zip" in err and "(4,)" in err and "(10,)" in err
    assert not (tmp_path / "o").exists() or not any((tmp_path / "o").iterdir())


def test_a_factory_that_does_not_exist_is_named(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["--protocols", "paper-small", "--policies", "no_such_module_xyz:make", "--out", str(tmp_path / "o")]
    assert compare.main(argv) == 2
    assert "cannot import 'no_such_module_xyz'" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("command", "argv"),
    [
        (compare, ["--protocols", "paper-small", "--out", "{tmp}/o", "--no-progress", "--policies", "{policy}"]),
        (record, ["--protocol", "paper", "--episode", "0", "--out", "{tmp}/e.gif", "--policy", "{policy}"]),
        (unseen, ["{policy}", "--scenario", "paper", "--episodes", "2", "--no-progress"]),
    ],
)
@pytest.mark.parametrize(
    ("factory", "said"),
    [
        ("my_agents:make:weights=nofile.pt", "its factory raised FileNotFoundError: [Errno 2] No such file"),
        ("my_agents:make:hidden=0", "its factory raised RuntimeError: hidden must be positive"),
    ],
)
def test_a_factory_of_ones_own_that_raises_is_one_line_naming_it(  # type: ignore[no-untyped-def]
    own_models: Path, tmp_path: Path, monkeypatch, capsys, command, argv, factory, said
) -> None:
    """Its error, whatever it is (a missing weights file, its own check), is bad input: one line
    naming the policy and what it raised, exit code 2, nothing written."""
    monkeypatch.chdir(own_models)
    monkeypatch.syspath_prepend(str(own_models))
    try:
        code = command.main([a.replace("{tmp}", str(tmp_path)).replace("{policy}", factory) for a in argv])
    except SystemExit as exit_:  # pushenv-record builds its policy as its --policy flag's argparse type
        code = exit_.code
    assert code == 2
    err = capsys.readouterr().err
    assert f"error: {'argument --policy: ' if command is record else ''}policy 'my_agents:make': {said}" in err, err
    assert "Traceback" not in err and said in err.strip().splitlines()[-1], err  # argparse's usage lines first
    assert not [f for f in tmp_path.rglob("*") if f.is_file()]


def test_a_registered_policys_own_bug_keeps_its_traceback(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """Only a factory of one's own, or a file problem (OSError), becomes one line: an error of the
    project's own factories is a bug and is raised as it is."""

    def broken(scenario):
        raise ZeroDivisionError("a bug")

    monkeypatch.setitem(pushenv.policies.registry, "broken-test", pushenv.policies.PolicySpec("broken-test", broken))
    with pytest.raises(ZeroDivisionError):
        pushenv.policies.make("broken-test", "paper")


def test_the_factory_policy_acts_on_batches_and_single_observations(own_models: Path, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    monkeypatch.syspath_prepend(str(own_models))
    policy = pushenv.policies.make("my_agents:make", "paper")
    obs, _ = gym.make("pushenv/PushPaper-v0").reset(seed=0)
    single, _ = policy.predict(obs)
    batch, _ = policy.predict(np.stack([obs, obs]))
    assert single.shape == () and batch.shape == (2,) and (batch == single).all()
