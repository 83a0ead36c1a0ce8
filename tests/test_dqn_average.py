"""DQNConfig.average_window: the evaluations, and the best model they save, are of an exponential
moving average of the Q network's weights; training goes on with the network's own weights."""

from __future__ import annotations

import warnings
from pathlib import Path

import pytest

from pushenv_agents.config import DQNConfig, TrainConfig

pytest.importorskip("stable_baselines3")


def _run(tmp_path: Path, window: int) -> tuple[object, list]:
    """A 64-step DQN run on 2 envs that learns from its first step, evaluated once at its end."""
    import torch
    from stable_baselines3.common.callbacks import BaseCallback

    from pushenv_agents.callbacks import make_callbacks
    from pushenv_agents.envs import make_native_env
    from pushenv_agents.train import build_model

    config = TrainConfig(
        algo="dqn",
        scenario="random",
        total_timesteps=64,
        n_envs=2,
        eval_freq=64,
        n_eval_episodes=2,
        checkpoint_freq=1_000_000,
        output_dir=str(tmp_path / f"run{window}"),
        algo_config=DQNConfig(
            learning_starts=0, batch_size=8, buffer_size=1_000, gradient_steps=1, average_window=window
        ),
    )
    out = Path(config.output_dir)
    out.mkdir()
    torch.manual_seed(0)
    train_env = make_native_env("random", 2, 0, 10.0, 0.999, 0.1, 400)
    eval_env = make_native_env("random", 2, 5_000, fixed_episodes=True)
    model = build_model(config, train_env, out / "tb")
    recorded: list[list[torch.Tensor]] = []

    class Record(BaseCallback):
        def _on_training_start(self) -> None:
            recorded.append([p.detach().clone() for p in self.model.q_net.parameters()])

        def _on_step(self) -> bool:
            recorded.append([p.detach().clone() for p in self.model.q_net.parameters()])
            return True

    model.learn(64, callback=[Record(), *make_callbacks(config, out, eval_env, [])])
    train_env.close()
    eval_env.close()
    return model, recorded


def test_the_best_model_holds_the_moving_average_and_training_its_own_weights(tmp_path: Path) -> None:
    """The saved best model's Q network is the average computed here from the network's weights
    recorded at every step (rate 2 / 16); the network trains on exactly as without the average
    (the same weights at the end as a run with ``average_window=0``), which differ from it."""
    import torch
    from stable_baselines3 import DQN

    averaged, recorded = _run(tmp_path, 16)
    plain, _ = _run(tmp_path, 0)
    average = [p.clone() for p in recorded[0]]
    for step in recorded[1:]:
        for mean, p in zip(average, step, strict=True):
            mean.lerp_(p, 2 / 16)
    with warnings.catch_warnings():  # SB3's notice on n-step DQN files
        warnings.filterwarnings("ignore", message=r"`n_steps=\d+` is ignored", category=UserWarning)
        best = DQN.load(tmp_path / "run16" / "best_model.zip", device="cpu")
    assert len(recorded) == 33  # the start and 32 vec-env steps; the evaluation ran on the last
    for saved, mean in zip(best.q_net.parameters(), average, strict=True):
        torch.testing.assert_close(saved.detach(), mean, rtol=0, atol=1e-6)
    own = [p.detach() for p in averaged.q_net.parameters()]  # type: ignore[attr-defined]
    for p, q in zip(own, plain.q_net.parameters(), strict=True):  # type: ignore[attr-defined]
        torch.testing.assert_close(p, q.detach(), rtol=0, atol=0)
    assert any(not torch.allclose(p, m, atol=1e-4) for p, m in zip(own, average, strict=True))


def test_average_window_is_checked_and_not_handed_to_sb3() -> None:
    assert DQNConfig().average_window == 50_000  # the recipe
    assert "average_window" not in DQNConfig(average_window=50_000).to_sb3_kwargs()
    for bad in (-1, 2.5, True):
        with pytest.raises(ValueError, match="average_window"):
            DQNConfig(average_window=bad)  # type: ignore[arg-type]
