"""``PushSB3VecEnv``: the native vector env behind Stable-Baselines3's ``VecEnv`` interface.

SB3 trains on it directly, without N Python env objects::

    from stable_baselines3 import PPO
    from pushenv.sb3_vec import make_sb3_vec_env

    env = make_sb3_vec_env(8, scenario="random", seed=0)  # VecMonitor(PushSB3VecEnv)
    PPO("MlpPolicy", env).learn(10_000)

It follows SB3's conventions (those of ``DummyVecEnv`` of ``PushEnv``): a sub-env whose episode
ended is reset in the same step and its last observation is in
``infos[i]["terminal_observation"]``; ``infos[i]["TimeLimit.truncated"]`` is True when the step
limit, not the task, ended it; the ended episode's info (``is_success``, ``mode``, ...) is in
``infos[i]``; observations (the native vector env's, float32 by default) and rewards are
float32. Seeds from ``seed(s)`` (sub-env i gets s + i) and options from ``set_options`` apply at
the next ``reset()``, as SB3 documents.

``reset_infos[i]`` is the start of sub-env i's current episode, after an autoreset too.

The sub-envs are one native vector env, not N env objects, so SB3's per-sub-env calls map onto
it thus: ``get_attr`` gives sub-env i's own value for the attributes held per sub-env
(``PER_SUB_ENV_ATTRIBUTES``: its generator, seed and noise scale) and the shared value otherwise;
``env_method`` passes the indices on to a method that takes them (``set_noise_scale``), returns
sub-env i's element of ``render``'s frames, and calls any other method once for the whole vector
env, which a subset of indices cannot ask for (ValueError, as ``set_attr``); ``env_is_wrapped``
is True for ``TimeLimit`` (and its bases) when the vector env has a step limit, which it applies
as ``TimeLimit`` does, False for any other wrapper.

One difference, for speed: by default the infos of sub-envs whose episode goes on are empty
(SB3 reads infos only at episode ends); ``full_infos=True`` fills every step's infos.
"""

from __future__ import annotations

import inspect
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env import VecEnv, VecMonitor
from stable_baselines3.common.vec_env.base_vec_env import VecEnvIndices, VecEnvStepReturn

from pushenv.scenarios import validate_options
from pushenv.vector import PushVectorEnv

PER_SUB_ENV_ATTRIBUTES = ("np_random", "np_random_seed", "noise_scale")  # one value per sub-env, by index
INDEXED_METHODS = {"set_noise_scale": "index"}  # methods that take the sub-env indices, as this keyword
PER_SUB_ENV_RESULTS = ("render",)  # methods without side effects that return one value per sub-env


class PushSB3VecEnv(VecEnv):
    """SB3 ``VecEnv`` over a ``PushVectorEnv`` in SAME_STEP autoreset mode.

    ``num_envs`` and ``**env_kwargs`` are ``PushVectorEnv``'s (scenario, noise, shaping,
    failure_cost, params, max_episode_steps, render_mode, observation_dtype).
    """

    def __init__(self, num_envs: int = 1, full_infos: bool = False, **env_kwargs: Any) -> None:
        if "autoreset_mode" in env_kwargs:
            raise ValueError("PushSB3VecEnv sets autoreset_mode itself (SB3 resets in the same step)")
        self.venv = PushVectorEnv(num_envs, autoreset_mode=AutoresetMode.SAME_STEP, **env_kwargs)
        self.full_infos = bool(full_infos)
        self._actions: np.ndarray | None = None
        super().__init__(self.venv.num_envs, self.venv.single_observation_space, self.venv.single_action_space)

    # -- VecEnv API ---------------------------------------------------------------------------

    def reset(self) -> np.ndarray:
        # compared as validate_options' float tuples: options may hold numpy arrays, which == cannot compare
        options, *others = (validate_options(o or None, self.venv.params) for o in self._options)
        if any(o != options for o in others):
            raise ValueError("PushSB3VecEnv applies one set of reset options to all sub-envs; got different ones")
        seeds = None if all(s is None for s in self._seeds) else list(self._seeds)
        obs, info = self.venv.reset(seed=seeds, options=options or None)
        self.reset_infos = _split(info, self.num_envs)
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions).reshape(self.num_envs)

    def step_wait(self) -> VecEnvStepReturn:
        if self._actions is None:
            raise RuntimeError("step_wait() called without step_async()")
        actions, self._actions = self._actions, None
        obs, reward, terminated, truncated, info = self.venv.step(actions)
        done = terminated | truncated
        infos: list[dict[str, Any]]
        if self.full_infos:
            infos = _split(info, self.num_envs)
            for item in infos:
                item["TimeLimit.truncated"] = False
        else:
            infos = [{} for _ in range(self.num_envs)]
        if "final_info" in info:
            final_info, final_obs = info["final_info"], info["final_obs"]
            for i in np.flatnonzero(done).tolist():
                infos[i] = _row(final_info, i)
                infos[i]["terminal_observation"] = final_obs[i]
                infos[i]["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
                self.reset_infos[i] = _row(info, i)  # SAME_STEP: info holds the new episode's start
        return obs, reward.astype(np.float32), done, infos

    def close(self) -> None:
        self.venv.close()

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """Sub-env i's value for ``PER_SUB_ENV_ATTRIBUTES``, else the vector env's, once per index."""
        value = getattr(self.venv, attr_name)
        if attr_name in PER_SUB_ENV_ATTRIBUTES:
            return [value[i] for i in self._get_indices(indices)]
        return [value for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Set an attribute of the vector env: only for all sub-envs at once."""
        if not self._all(indices):
            raise ValueError("PushSB3VecEnv can set attributes only for all sub-envs at once")
        setattr(self.venv, attr_name, value)

    def env_method(
        self, method_name: str, *method_args: Any, indices: VecEnvIndices = None, **method_kwargs: Any
    ) -> list[Any]:
        """The method on the sub-envs ``indices`` (see the module docstring): with the indices if it
        takes them, sub-env i's element of a per-sub-env result, else one call for all sub-envs."""
        index = list(self._get_indices(indices))
        method = getattr(self.venv, method_name)
        if method_name in INDEXED_METHODS:
            keyword = INDEXED_METHODS[method_name]
            if keyword in inspect.signature(method).bind_partial(*method_args, **method_kwargs).arguments:
                raise ValueError(
                    f"PushSB3VecEnv.env_method({method_name!r}): give the sub-envs as indices=..., not as {keyword}"
                )
            result = method(*method_args, **{keyword: index}, **method_kwargs)
            return [result for _ in index]
        if method_name in PER_SUB_ENV_RESULTS:
            results = method(*method_args, **method_kwargs)
            return [None if results is None else results[i] for i in index]
        if not self._all(indices):
            raise ValueError(
                f"PushSB3VecEnv calls {method_name} once for all sub-envs (one native vector env); indices "
                f"{index} name only some (per sub-env: {', '.join([*INDEXED_METHODS, *PER_SUB_ENV_RESULTS])})"
            )
        result = method(*method_args, **method_kwargs)
        return [result for _ in index]

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        """True for ``TimeLimit`` and its bases when the vector env has a step limit, else False."""
        limited = self.venv.max_episode_steps is not None and issubclass(gym.wrappers.TimeLimit, wrapper_class)
        return [limited for _ in self._get_indices(indices)]

    def _all(self, indices: VecEnvIndices) -> bool:
        return sorted(self._get_indices(indices)) == list(range(self.num_envs))

    def get_images(self) -> Sequence[np.ndarray | None]:
        frames = self.venv.render()
        return [None] * self.num_envs if frames is None else list(frames)


def make_sb3_vec_env(num_envs: int, seed: int | None = None, monitor: bool = True, **env_kwargs: Any) -> VecEnv:
    """``PushSB3VecEnv`` for SB3 training, wrapped in ``VecMonitor`` (episode returns and
    lengths for SB3's logger, as ``make_vec_env``'s ``Monitor`` gives) and seeded with ``seed``."""
    env: VecEnv = PushSB3VecEnv(num_envs, **env_kwargs)
    if seed is not None:
        env.seed(seed)
    return VecMonitor(env) if monitor else env


def _row(info: dict[str, Any], i: int) -> dict[str, Any]:
    """Sub-env ``i``'s info as ``PushEnv`` gives it (tuples of floats, Python scalars)."""
    return {
        "robot": tuple(info["robot"][i].tolist()),
        "object": tuple(info["object"][i].tolist()),
        "goal": tuple(info["goal"][i].tolist()),
        "mode": info["mode"][i],
        "contact": bool(info["contact"][i]),
        "is_success": bool(info["is_success"][i]),
        "n_repush": int(info["n_repush"][i]),
    }


def _split(info: dict[str, Any], n: int) -> list[dict[str, Any]]:
    """Per-sub-env infos from a batched info (sub-envs without data get an empty dict)."""
    mask = info.get("_is_success")
    return [_row(info, i) if mask is not None and mask[i] else {} for i in range(n)]
