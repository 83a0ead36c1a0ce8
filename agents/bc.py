"""Behaviour cloning: SB3's PPO policy fitted to a demonstrator's actions, saved as a PPO model file.

The student is the PPO agents' own policy (``pushenv_agents.extractor.EgocentricActorCriticPolicy``:
the egocentric features of ``pushenv_agents.features`` computed inside the policy from the env's
observation, then the recipe's separate 128-128 ReLU MLPs, ``PPOConfig``), inside an SB3 ``PPO``
built with the PPO recipe's arguments. Only its action head is trained, by plain torch: minibatch
cross-entropy of the demonstrated motions under the policy's categorical distribution (the
log-probability SB3's ``evaluate_actions`` gives), with Adam. The saved file is an ordinary PPO zip
(``model.save``): ``PPO.load`` and ``pushenv_agents.loading`` load it, ``load_agent("bc", ...)``
runs it, and PPO can fine-tune it (``PPO.load(path, env).learn(...)``; the value head is untrained).

Not the ``imitation`` library: its releases pin gymnasium 0.29 and stable-baselines3 2.2, older
than the project's (docs/agents.md, "Behaviour cloning").

Importing this module loads neither torch nor SB3; training does.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from pushenv.scenarios import SCENARIOS

__all__ = ["BCConfig", "build_student", "fit", "action_accuracy"]


@dataclass(frozen=True)
class BCConfig:
    """Behaviour cloning's run: the minibatch fit of the demonstrated actions."""

    scenario: str = "random"
    seed: int = 0  # the student's initial weights and minibatch order (torch, numpy)
    epochs: int = 40  # passes over the demonstrations (1000 random episodes: ~14 s a seed here)
    batch_size: int = 256  # 64 fitted the held-out demonstrations 1 point better for 6x the time
    learning_rate: float = 3e-3  # Adam's. On the held-out 10 % of 1000 random demonstrations: 58.4 % of the
    # actions matched at 3e-3, 56.0 % at 1e-3 (docs/agents.md). The saved file keeps the PPO recipe's 3e-4
    validation_fraction: float = 0.1  # of the episodes, held out to report accuracy (never to select)

    def __post_init__(self) -> None:
        if self.scenario not in SCENARIOS:
            raise ValueError(f"BCConfig.scenario must be one of {sorted(SCENARIOS)}, got {self.scenario!r}")
        for name in ("epochs", "batch_size"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value <= 0:
                raise ValueError(f"BCConfig.{name} must be a positive integer, got {value!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or not 0 <= self.seed < 2**32:
            raise ValueError(f"BCConfig.seed must be an integer in 0 .. 2**32 - 1, got {self.seed!r}")
        lr = self.learning_rate
        if not (isinstance(lr, (int, float)) and math.isfinite(lr) and 0 < lr <= 1):
            raise ValueError(f"BCConfig.learning_rate must be in (0, 1], got {lr!r}")
        if not (isinstance(self.validation_fraction, (int, float)) and 0 <= self.validation_fraction < 1):
            raise ValueError(f"BCConfig.validation_fraction must be in [0, 1), got {self.validation_fraction!r}")

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


STUDENT_ENVS = 64  # the PPO recipe's native envs: 64 x 32-step rollouts, so PPO can fine-tune the file as it is


def build_student(scenario: str, seed: int) -> Any:
    """An untrained SB3 PPO of the PPO recipe (``PPOConfig``) on ``scenario``'s native vector env
    (``STUDENT_ENVS`` sub-envs, sub-env i seeded ``seed + i``), seeded ``seed``."""
    from stable_baselines3 import PPO

    from pushenv.sb3_vec import make_sb3_vec_env
    from pushenv_agents.config import PPOConfig
    from pushenv_agents.extractor import EgocentricActorCriticPolicy

    env = make_sb3_vec_env(STUDENT_ENVS, seed=seed, scenario=scenario)
    return PPO(EgocentricActorCriticPolicy, env, seed=seed, device="cpu", verbose=0, **PPOConfig().to_sb3_kwargs())


def action_accuracy(model: Any, observations: np.ndarray, actions: np.ndarray, batch: int = 8192) -> float:
    """The fraction of ``observations`` on which the model's greedy action is the demonstrated one."""
    import torch as th

    if len(actions) == 0:
        return float("nan")
    hits = 0
    policy = model.policy
    with th.no_grad():
        for start in range(0, len(actions), batch):
            obs = th.as_tensor(observations[start : start + batch], device=policy.device)
            logits = policy.get_distribution(obs).distribution.logits
            hits += int((logits.argmax(dim=1).cpu().numpy() == actions[start : start + batch]).sum())
    return hits / len(actions)


def split_episodes(n_episodes: int, fraction: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """(training, validation) episode indices: ``fraction`` of them (at least one if any, never all) held out."""
    order = np.random.default_rng(seed).permutation(n_episodes)
    held = min(n_episodes - 1, math.ceil(fraction * n_episodes)) if fraction > 0 else 0
    return np.sort(order[held:]), np.sort(order[:held])


def fit(
    episodes: list[tuple[np.ndarray, np.ndarray]], config: BCConfig, progress: bool = False
) -> tuple[Any, dict[str, Any]]:
    """The student fitted to ``episodes`` (each (observations (T, 10) of the states acted in,
    actions (T,))), and its record: accuracy on the training and held-out episodes per epoch, wall
    time [s], samples. Deterministic for a seed on one machine (torch's one thread)."""
    import torch as th
    from tqdm import tqdm

    if not episodes:
        raise ValueError("behaviour cloning needs at least one demonstrated episode")
    started = time.monotonic()
    th.manual_seed(config.seed)
    model = build_student(config.scenario, config.seed)
    policy = model.policy
    train_idx, val_idx = split_episodes(len(episodes), config.validation_fraction, config.seed)

    def stack(index: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if len(index) == 0:
            return np.empty((0, 10), np.float32), np.empty(0, np.int64)
        obs = np.concatenate([episodes[i][0] for i in index]).astype(np.float32)
        act = np.concatenate([episodes[i][1] for i in index]).astype(np.int64)
        return obs, act

    train_obs, train_act = stack(train_idx)
    val_obs, val_act = stack(val_idx)
    if len(train_act) == 0:
        raise ValueError("behaviour cloning needs at least one demonstrated step")
    optimizer = th.optim.Adam(policy.parameters(), lr=config.learning_rate)
    rng = np.random.default_rng(config.seed)
    obs_t = th.as_tensor(train_obs)
    act_t = th.as_tensor(train_act)
    history = []
    policy.set_training_mode(True)
    for epoch in tqdm(range(config.epochs), desc="bc: epochs", unit="epoch", disable=not progress):
        order = th.as_tensor(rng.permutation(len(train_act)))
        total = 0.0
        for start in range(0, len(order), config.batch_size):
            index = order[start : start + config.batch_size]
            distribution = policy.get_distribution(obs_t[index])
            loss = -distribution.log_prob(act_t[index]).mean()
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            total += loss.item() * len(index)
        history.append({"epoch": epoch + 1, "loss": total / len(order)})
    policy.set_training_mode(False)
    record = {
        "epochs": history,
        "train_accuracy": action_accuracy(model, train_obs, train_act),
        "validation_accuracy": action_accuracy(model, val_obs, val_act),
        "train_samples": int(len(train_act)),
        "validation_samples": int(len(val_act)),
        "train_episodes": int(len(train_idx)),
        "validation_episodes": int(len(val_idx)),
        "wall_time_s": time.monotonic() - started,
    }
    return model, record
