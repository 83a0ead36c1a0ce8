"""SB3 ``VecEnv`` wrappers of the training envs: reward scale, a noise level per episode, starts with
the object near a wall, a terminal step limit."""

from __future__ import annotations

from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper
from stable_baselines3.common.vec_env.base_vec_env import VecEnvStepReturn

from pushenv._kernels import potential_one
from pushenv.motions import STEP_LENGTH
from pushenv.params import PhysicsParams
from pushenv.sb3_vec import PushSB3VecEnv
from pushenv.scenarios import OBJECT_MARGIN
from pushenv.vector import PushVectorEnv
from pushenv.world import RewardParams


class ScaleVecReward(VecEnvWrapper):
    """Multiply a VecEnv's rewards by a positive constant (``pushenv_agents.envs.ScaleReward`` for vector envs)."""

    def __init__(self, venv: VecEnv, scale: float) -> None:
        super().__init__(venv)
        self.scale = float(scale)

    def reset(self) -> Any:
        return self.venv.reset()

    def step_wait(self) -> VecEnvStepReturn:
        obs, reward, done, infos = self.venv.step_wait()
        return obs, (reward * self.scale).astype(np.float32), done, infos


class RandomNoiseLevel(VecEnvWrapper):
    """Domain randomization of the noise: each episode of each sub-env runs at a level drawn
    uniformly in ``[low, high]`` times the scenario's noise (``PushVectorEnv.set_noise_scale``).

    The levels come from this wrapper's own generator, seeded with ``seed``, so the envs' own
    draws (starts, per-step normals) are those of the unrandomized env. An episode keeps its
    level from its first step to its last: SB3 resets an ended sub-env inside ``step_wait``, and
    the new level is set before the next step.
    """

    def __init__(self, venv: VecEnv, scales: tuple[float, float], seed: int) -> None:
        super().__init__(venv)
        low, high = (float(s) for s in scales)
        if not (np.isfinite(low) and np.isfinite(high) and 0.0 <= low <= high):
            raise ValueError(f"noise_scales must be (low, high) with 0 <= low <= high, got {scales!r}")
        self.low, self.high = low, high
        self.rng = np.random.default_rng([seed, 0x6E6F6973])  # a stream of its own ("nois")
        self.target = native_vector_env(venv)

    def seed(self, seed: int | None = None) -> Any:
        """Seed the envs (sub-env i: ``seed + i``) and, from ``seed``, this wrapper's levels."""
        if seed is not None:
            self.rng = np.random.default_rng([seed, 0x6E6F6973])
        return self.venv.seed(seed)

    def _draw(self, index: np.ndarray) -> None:
        if index.size:
            self.target.set_noise_scale(self.rng.uniform(self.low, self.high, size=index.size), index)

    def reset(self) -> Any:
        self._draw(np.arange(self.num_envs))
        return self.venv.reset()

    def step_wait(self) -> VecEnvStepReturn:
        obs, reward, done, infos = self.venv.step_wait()
        self._draw(np.flatnonzero(done))  # the episodes that start now
        return obs, reward, done, infos


MAX_NEAR_WALL_TRIES = 100  # object positions drawn before NearWallStarts gives up (never seen)


def near_wall_object(rng: np.random.Generator, params: PhysicsParams) -> tuple[float, float]:
    """An object centre [mm] near a wall: ``OBJECT_MARGIN`` (30 mm) to the contact distance
    (40 mm) from one of the four walls (each as likely), uniform along it within the margins.
    There no robot pose touches the object from the wall's side."""
    size, contact = float(params.workspace_size), float(params.contact_distance)
    wall = int(rng.integers(4))
    depth = float(rng.uniform(OBJECT_MARGIN, contact))
    along = float(rng.uniform(OBJECT_MARGIN, size - OBJECT_MARGIN))
    across = depth if wall < 2 else size - depth
    return (across, along) if wall % 2 == 0 else (along, across)


class NearWallStarts(VecEnvWrapper):
    """A share of the training episodes start with the object near a wall (``near_wall_object``):
    each new episode of each sub-env, with probability ``fraction``, is restarted at once with its
    object there and the rest of the start drawn by the scenario (``PushVectorEnv.reset`` with the
    ``object`` option and a ``reset_mask`` of that sub-env). On ``random`` about 3 % of the starts
    have the object that near a wall, and the agents succeed least there (docs/agents.md, "Limits").

    The draws (which episodes, where) come from this wrapper's own generator, seeded with
    ``seed``; the rest of a restarted start comes from the sub-env's own generator, so its later
    draws shift (deterministically). The restart happens in the step that ended the previous episode, before the agent
    sees the new one, so the wrappers below (``VecMonitor``'s episode counts, the noise level of
    ``RandomNoiseLevel``) count it as the episode that starts there. For training only: the
    evaluation envs keep the scenario's starts.
    """

    def __init__(self, venv: VecEnv, fraction: float, seed: int) -> None:
        super().__init__(venv)
        if isinstance(fraction, bool) or not isinstance(fraction, (int, float)) or not 0.0 <= fraction <= 1.0:
            raise ValueError(f"near-wall fraction must be a number in [0, 1], got {fraction!r}")
        self.fraction = float(fraction)
        self.target = native_vector_env(venv)
        params = self.target.params
        if not OBJECT_MARGIN < params.contact_distance < params.workspace_size / 2:
            raise ValueError(
                f"near-wall starts need a contact distance ({params.contact_distance} mm) between the object "
                f"margin ({OBJECT_MARGIN} mm) and half the workspace ({params.workspace_size / 2} mm)"
            )
        self.rng = np.random.default_rng([seed, 0x77616C6C])  # a stream of its own ("wall")

    def seed(self, seed: int | None = None) -> Any:
        """Seed the envs (sub-env i: ``seed + i``) and, from ``seed``, this wrapper's draws."""
        if seed is not None:
            self.rng = np.random.default_rng([seed, 0x77616C6C])
        return self.venv.seed(seed)

    def _restart(self, index: np.ndarray, obs: Any) -> Any:
        """Restart the chosen ones of the sub-envs ``index`` near a wall; ``obs`` updated in place."""
        chosen = index[self.rng.random(index.size) < self.fraction] if index.size else index
        for i in chosen.tolist():
            mask = np.zeros(self.num_envs, dtype=bool)
            mask[i] = True
            for _ in range(MAX_NEAR_WALL_TRIES):
                point = near_wall_object(self.rng, self.target.params)
                try:  # near a corner no start is solvable: another point (the refused reset draws nothing)
                    fresh, _ = self.target.reset(options={"object": point, "reset_mask": mask})
                except ValueError:
                    continue
                obs[i] = fresh[i]
                break
            else:  # pragma: no cover - about two in three points have a solvable start
                raise RuntimeError(f"no solvable start near a wall in {MAX_NEAR_WALL_TRIES} object positions")
        return obs

    def reset(self) -> Any:
        return self._restart(np.arange(self.num_envs), self.venv.reset())

    def step_wait(self) -> VecEnvStepReturn:
        obs, reward, done, infos = self.venv.step_wait()
        return self._restart(np.flatnonzero(done), obs), reward, done, infos


class FixedEpisodes(VecEnvWrapper):
    """Every ``reset()`` reseeds the envs with ``seed`` first: each evaluation of a training run
    plays the same episodes (one per sub-env: the same starts, the same noise), so checkpoints are
    compared on equal terms."""

    def __init__(self, venv: VecEnv, seed: int) -> None:
        super().__init__(venv)
        self.base_seed = int(seed)

    def reset(self) -> Any:
        self.venv.seed(self.base_seed)
        return self.venv.reset()

    def step_wait(self) -> VecEnvStepReturn:
        return self.venv.step_wait()


class TerminalTimeLimit(VecEnvWrapper):
    """The training envs' step limit as a terminal state: an episode cut by it is reported with
    ``infos[i]["TimeLimit.truncated"] = False``, so SB3 (PPO's rollouts, DQN's replay buffer) does
    not bootstrap its value there. For the agent an episode that never ends is then worth at most
    the limit's steps, not -1 / (1 - gamma). Works on any VecEnv that follows SB3's info
    conventions (the native env, ``DummyVecEnv``).

    With the env's potential-based shaping (``shaping_weight`` > 0, its ``shaping_gamma`` and
    ``shaping_length``, ``shaping_target``, the rewards already times ``reward_scale``), the cut step's reward gets
    ``-reward_scale * shaping_weight * shaping_gamma * Phi(s_T) / shaping_length`` more: the
    potential is 0 at the cut as at any other end, so the shaping of every episode sums to
    -Phi(s_0) and leaves the comparison of a failure with going on as it is unshaped
    (``pushenv_agents.config.failure_margin``). Phi is the env's (``pushenv._kernels.potential_one``)
    of the terminal observation.
    """

    def __init__(
        self,
        venv: VecEnv,
        shaping_weight: float = 0.0,
        shaping_gamma: float = 1.0,
        shaping_length: float = STEP_LENGTH,
        reward_scale: float = 1.0,
        contact_distance: float | None = None,
        shaping_target: str = "object",
    ) -> None:
        super().__init__(venv)
        self.potential_step = float(reward_scale) * float(shaping_weight) * float(shaping_gamma) / float(shaping_length)
        contact = PhysicsParams().contact_distance if contact_distance is None else contact_distance
        self.contact_distance = float(contact)  # robot + object radius [mm], the potential's gap
        self.shaping_prepush = RewardParams(shaping_target=shaping_target).shaping_prepush  # checks the name
        native = _native_or_none(venv)
        if native is not None and shaping_weight and native.world.reward.shaping_target != shaping_target:
            raise ValueError(
                f"TerminalTimeLimit: shaping_target {shaping_target!r} is not the env's "
                f"({native.world.reward.shaping_target!r}); the cut's potential must be the env's"
            )

    def reset(self) -> Any:
        return self.venv.reset()

    def step_wait(self) -> VecEnvStepReturn:
        obs, reward, done, infos = self.venv.step_wait()
        for i in np.flatnonzero(done).tolist():
            if infos[i].get("TimeLimit.truncated"):
                infos[i]["TimeLimit.truncated"] = False
                if self.potential_step:
                    last = np.asarray(infos[i]["terminal_observation"], dtype=np.float64)
                    rx, ry, _, ox, oy, gx, gy = (float(v) for v in last[:7])
                    phi = potential_one(rx, ry, ox, oy, gx, gy, self.contact_distance, self.shaping_prepush)
                    reward[i] -= self.potential_step * phi
        return obs, reward, done, infos


def _native_or_none(venv: VecEnv) -> PushVectorEnv | None:
    """The ``PushVectorEnv`` under ``venv``'s wrappers, or None for another VecEnv (a DummyVecEnv)."""
    try:
        return native_vector_env(venv)
    except ValueError:
        return None


def native_vector_env(venv: VecEnv) -> PushVectorEnv:
    """The ``PushVectorEnv`` under a stack of VecEnv wrappers; ValueError if there is none."""
    while isinstance(venv, VecEnvWrapper):
        venv = venv.venv
    if not isinstance(venv, PushSB3VecEnv):
        raise ValueError(f"needs pushenv's native vector env (pushenv.sb3_vec), got {type(venv).__name__}")
    return venv.venv
