"""Training callbacks: evaluation with the learning curve and best model, and atomic checkpoints."""

from __future__ import annotations

import re
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from pushenv.io import atomic_path, atomic_write_json
from pushenv_agents.config import TrainConfig


def make_callbacks(config: TrainConfig, out: Path, eval_env: Any, curve: list[dict[str, Any]]) -> list[Any]:
    """SB3's EvalCallback (success rate) with an after-eval hook writing the curve and best model."""
    from stable_baselines3.common.callbacks import BaseCallback, EvalCallback

    class RecordEvaluation(BaseCallback):
        """After each evaluation: append to learning_curve.json; save a new best model atomically."""

        def _on_step(self) -> bool:
            parent = self.parent
            assert isinstance(parent, EvalCallback)
            successes = list(parent._is_success_buffer)  # this evaluation's info["is_success"] at episode ends
            point = {
                "timesteps": int(self.num_timesteps),
                "success_rate": float(np.mean(successes)) if successes else 0.0,
                "mean_reward": float(parent.last_mean_reward),  # unshaped: -steps, -401 more per failure
                "n_episodes": len(successes),
                "wall_time_s": round(time.monotonic() - started, 1),
            }
            best = max(curve, key=score) if curve else None
            curve.append(point)
            if best is None or score(point) > score(best):
                with atomic_path(out / "best_model.zip") as tmp:
                    self.model.save(tmp)
                point["best"] = True
            atomic_write_json(out / "learning_curve.json", {"points": curve})
            return True

    class AtomicCheckpoint(BaseCallback):
        """Every checkpoint_freq env steps: the model (and DQN replay buffer), written atomically."""

        def __init__(self) -> None:
            super().__init__()
            self.next_at = 0

        def _on_training_start(self) -> None:
            self.next_at = (self.num_timesteps // config.checkpoint_freq + 1) * config.checkpoint_freq

        def _on_step(self) -> bool:
            if self.num_timesteps >= self.next_at:
                save_checkpoint(self.model, out / "checkpoints", self.num_timesteps)
                self.next_at += config.checkpoint_freq
            return True

    started = time.monotonic()
    warnings.filterwarnings("ignore", "Training and eval env are not of the same type")  # by design: see agents.envs
    evaluation = EvalCallback(
        eval_env,
        callback_after_eval=RecordEvaluation(),
        n_eval_episodes=config.n_eval_episodes,
        eval_freq=max(config.eval_freq // config.num_envs, 1),  # EvalCallback counts vec-env steps
        deterministic=True,
        verbose=0,
    )
    return [evaluation, AtomicCheckpoint()]


def score(point: dict[str, Any]) -> tuple[float, float]:
    return (point["success_rate"], point["mean_reward"])


def save_checkpoint(model: Any, directory: Path, steps: int) -> None:
    """ckpt_<steps>.zip, and for DQN ckpt_<steps>_buffer.pkl (buffer first: the zip marks completion)."""
    if hasattr(model, "replay_buffer") and model.replay_buffer is not None:
        with atomic_path(directory / f"ckpt_{steps}_buffer.pkl") as tmp:
            model.save_replay_buffer(tmp)
    with atomic_path(directory / f"ckpt_{steps}.zip") as tmp:
        model.save(tmp)


def checkpoints(directory: Path) -> list[tuple[int, Path]]:
    """(steps, path) of the checkpoints in ``directory``, newest first."""
    found = []
    for p in directory.glob("ckpt_*.zip"):
        m = re.fullmatch(r"ckpt_(\d+)\.zip", p.name)
        if m:
            found.append((int(m.group(1)), p))
    return sorted(found, reverse=True)
