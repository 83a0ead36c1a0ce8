"""Training callbacks: evaluation with the learning curve and best model, and atomic checkpoints."""

from __future__ import annotations

import re
import time
import warnings
from pathlib import Path
from typing import Any, cast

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

    class AveragedQNetwork(BaseCallback):
        """An exponential moving average of the Q network's weights, updated every vec-env step at a
        rate of num_envs / window; on the steps the evaluation runs, the average stands in for the
        network (swapped in before ``EvalCallback``, the network's own weights back after it), so the
        evaluations, and the best model they save, are of the average. Training never sees it."""

        def __init__(self, window: int, every: int) -> None:
            super().__init__()
            self.rate = min(1.0, config.num_envs / window)
            self.every = every
            self.average: list[Any] = []
            self.online: list[Any] = []

        def parameters(self) -> list[Any]:
            """The Q network's parameters (a DQN's ``q_net``, the one its predictions use)."""
            return list(cast(Any, self.model).q_net.parameters())

        def _on_training_start(self) -> None:
            self.average = [p.detach().clone() for p in self.parameters()]

        def _on_step(self) -> bool:
            for mean, p in zip(self.average, self.parameters(), strict=True):
                mean.lerp_(p.detach(), self.rate)
            if self.n_calls % self.every == 0:  # EvalCallback evaluates on this call
                self.online = [p.detach().clone() for p in self.parameters()]
                for p, mean in zip(self.parameters(), self.average, strict=True):
                    p.data.copy_(mean)
            return True

        def restore(self) -> None:
            for p, own in zip(self.parameters(), self.online, strict=True):
                p.data.copy_(own)
            self.online = []

    class RestoreOnline(BaseCallback):
        def __init__(self, averaged: AveragedQNetwork) -> None:
            super().__init__()
            self.averaged = averaged

        def _on_step(self) -> bool:
            if self.averaged.online:
                self.averaged.restore()
            return True

    class NearWallSchedule(BaseCallback):
        """The near-wall share from ``config.near_wall_after`` env steps on (0 before), set on the
        step that gets there, so the episodes that start after it draw with the share (a resumed
        run past that step has it from ``train``, before ``learn`` resets the envs)."""

        def __init__(self) -> None:
            super().__init__()
            self.wrapper: Any = None

        def _on_training_start(self) -> None:
            self.wrapper = set_near_wall_share(self.training_env, config, self.num_timesteps)

        def _on_step(self) -> bool:
            if not self.wrapper.fraction and self.num_timesteps >= config.near_wall_after:
                self.wrapper.fraction = config.near_wall_fraction
            return True

    started = time.monotonic()
    warnings.filterwarnings("ignore", "Training and eval env are not of the same type")  # by design: see agents.envs
    every = max(config.eval_freq // config.num_envs, 1)  # EvalCallback counts vec-env steps
    evaluation = EvalCallback(
        eval_env,
        callback_after_eval=RecordEvaluation(),
        n_eval_episodes=config.eval_episodes,
        eval_freq=every,
        deterministic=True,
        verbose=0,
    )
    schedule = [NearWallSchedule()] if config.near_wall_after else []
    window = getattr(config.hyper, "average_window", 0)
    if window:
        averaged = AveragedQNetwork(window, every)
        return [*schedule, averaged, evaluation, RestoreOnline(averaged), AtomicCheckpoint()]
    return [*schedule, evaluation, AtomicCheckpoint()]


def set_near_wall_share(env: Any, config: TrainConfig, steps: int) -> Any:
    """Set the share of ``env``'s ``NearWallStarts`` for a model at ``steps`` env steps:
    ``config.near_wall_fraction`` from ``config.near_wall_after`` on, 0 before; the wrapper."""
    from stable_baselines3.common.vec_env import unwrap_vec_wrapper

    from pushenv_agents.vec_wrappers import NearWallStarts

    wrapper = unwrap_vec_wrapper(env, NearWallStarts)
    if wrapper is None:
        raise RuntimeError("near_wall_after is set but the training envs have no NearWallStarts")
    wrapper.fraction = config.near_wall_fraction if steps >= config.near_wall_after else 0.0
    return wrapper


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
