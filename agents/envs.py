"""The agents' training and evaluation envs: pushenv -> Monitor -> reward scale (the policy computes the features)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np

import pushenv
from pushenv.evaluation.protocols import EVAL_SEED_FLOOR

EVAL_SEED_OFFSET = 5_000  # eval env seed = seed + this: not a training env seed (seed + rank), and
# below EVAL_SEED_FLOOR (the evaluation protocols' seeds) for seeds < 5_000, so model selection never sees them
assert EVAL_SEED_OFFSET < EVAL_SEED_FLOOR


class ScaleReward(gym.RewardWrapper[np.ndarray, np.int64]):
    """Multiply rewards by a positive constant (keeps the optimal policy; tames value targets)."""

    def __init__(self, env: gym.Env[np.ndarray, np.int64], scale: float) -> None:
        super().__init__(env)
        self.scale = float(scale)

    def reward(self, reward: Any) -> float:
        return float(reward) * self.scale


def make_env_fn(
    scenario: str,
    shaping_weight: float = 0.0,
    gamma: float = 1.0,
    reward_scale: float = 1.0,
    max_episode_steps: int = pushenv.DEFAULT_MAX_EPISODE_STEPS,
    failure_cost: float = float(pushenv.DEFAULT_MAX_EPISODE_STEPS),
    shaping_target: str = "object",
) -> Callable:
    """A factory for DummyVecEnv: pushenv -> Monitor -> reward scale, observing the env's observation.

    The failure cost is the registered step limit's (400) unless given, whatever ``max_episode_steps``
    is, so that a shorter training TimeLimit changes how often episodes restart, not the task
    (``TrainConfig.failure_cost``: the training envs' own).
    """
    from stable_baselines3.common.monitor import Monitor

    def make() -> gym.Env:
        env = gym.make(
            pushenv.ENV_ID,
            scenario=scenario,
            shaping_weight=shaping_weight,
            shaping_gamma=gamma,
            shaping_target=shaping_target,
            failure_cost=failure_cost,
            max_episode_steps=max_episode_steps,
        )
        env = Monitor(env)  # episode return/length/success for SB3's rollout/* logs
        if reward_scale != 1.0:
            env = ScaleReward(env, reward_scale)
        return env

    return make


def make_native_env(
    scenario: str,
    n_envs: int,
    seed: int,
    shaping_weight: float = 0.0,
    gamma: float = 1.0,
    reward_scale: float = 1.0,
    max_episode_steps: int = pushenv.DEFAULT_MAX_EPISODE_STEPS,
    noise_scales: tuple[float, float] | None = None,
    fixed_episodes: bool = False,
    failure_cost: float = float(pushenv.DEFAULT_MAX_EPISODE_STEPS),
    shaping_target: str = "object",
    near_wall_fraction: float = 0.0,
    near_wall_after: int = 0,
) -> Any:
    """The native vector env for SB3 (``pushenv.sb3_vec``): VecMonitor -> noise levels -> near-wall
    starts -> reward scale.

    The same envs as ``make_env_fn``'s (the failure cost that of the registered step limit unless
    given, sub-env i seeded ``seed + i``), without N Python env objects. ``noise_scales`` = (low, high):
    each episode runs at a noise level drawn uniformly in [low, high] times the scenario's.
    ``fixed_episodes``: every ``reset()`` reseeds with ``seed`` (an evaluation env: the same
    ``n_envs`` episodes, one per sub-env, at every evaluation). ``near_wall_fraction``: that share
    of the episodes starts with the object near a wall (``NearWallStarts``; 0: the scenario's starts),
    from ``near_wall_after`` env steps on: the wrapper starts at share 0, and the training's
    ``NearWallSchedule`` callback sets the share when the model's step count gets there.
    """
    from pushenv.sb3_vec import make_sb3_vec_env
    from pushenv_agents.vec_wrappers import FixedEpisodes, NearWallStarts, RandomNoiseLevel, ScaleVecReward

    env = make_sb3_vec_env(
        n_envs,
        seed=seed,
        scenario=scenario,
        shaping_weight=shaping_weight,
        shaping_gamma=gamma,
        shaping_target=shaping_target,
        failure_cost=failure_cost,
        max_episode_steps=max_episode_steps,
    )
    if noise_scales is not None:
        env = RandomNoiseLevel(env, noise_scales, seed)
    if near_wall_fraction:
        env = NearWallStarts(env, 0.0 if near_wall_after else near_wall_fraction, seed)
    if reward_scale != 1.0:
        env = ScaleVecReward(env, reward_scale)
    if fixed_episodes:
        env = FixedEpisodes(env, seed)
    return env
