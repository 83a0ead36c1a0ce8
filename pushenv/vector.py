"""``PushVectorEnv``: N pushing worlds stepped at once on arrays of shape (N,).

``gym.make_vec("pushenv/Push-v0", num_envs=N)`` builds it (the registration's
``vector_entry_point``). It is an adapter over the world model of ``pushenv.world``, as
``PushEnv`` is: a step is one compiled call (``pushenv._kernels.vector_step``) that applies
``transition``'s kernel, reward included, to every world in place; resets draw from the
scenario's sampler, are checked by ``check_start`` and set by ``initial_state``'s kernel (all
sub-envs that reset in a step in one call); noise is ``pushenv.world.noise_factors``
(``draw_noise``'s). The state lives in the observation array (``pushenv.observation``'s
layout, float64), so an observation is one copy, rounded to the observation dtype (float32 by
default, as ``PushEnv``'s; ``observation_dtype=np.float64`` for the exact state). Every
sub-env owns its generator, seeded as the i-th env of a ``SyncVectorEnv`` would be
(``reset(seed=s)`` seeds sub-env i with ``s + i``), and draws its starts and its noise in the
same order as a single ``PushEnv`` (noise is read ahead 32 steps at a time and the generator
rewound before a reset draws, which gives the same numbers), so ``PushVectorEnv`` and N
``gym.make`` envs agree step for step, bit for bit (``tests/test_vector.py``).

Differences from ``SyncVectorEnv`` of ``PushEnv`` (documented in docs/performance.md):

- the vector env truncates by itself at ``max_episode_steps`` (the registry's 400), as the
  single env's ``TimeLimit`` does;
- ``info["robot"]``, ``info["object"]`` and ``info["goal"]`` are float arrays (N, 3), (N, 2),
  (N, 2) (views of one fresh array) instead of object arrays of tuples; ``info["mode"]`` is an
  object array of mode names as with ``SyncVectorEnv``; every key has its ``"_key"`` mask.
- ``render_mode="rgb_array"`` only: ``render()`` returns a tuple of N frames.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.error import ResetNeeded
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from pushenv import _kernels as K
from pushenv import observation as obs_layout
from pushenv.motions import N_MOTIONS
from pushenv.observation import INDEX, MODE_NAMES, OBS_SIZE
from pushenv.params import DEFAULT_MAX_EPISODE_STEPS, NoiseConfig, PhysicsParams
from pushenv.render import draw_state
from pushenv.scenarios import Start, check_start, validate_options
from pushenv.world import NO_NOISE, WorldParams, noise_factors

_MODE_NAMES = np.array(MODE_NAMES, dtype=object)
# The observation columns of the info's robot (x, y, theta), object (x, y) and goal (x, y).
_ROBOT = slice(INDEX["robot_x"], INDEX["robot_theta"] + 1)
_OBJECT = slice(INDEX["object_x"], INDEX["object_y"] + 1)
_GOAL = slice(INDEX["goal_x"], INDEX["goal_y"] + 1)
NOISE_READ_AHEAD = 32  # steps of noise each sub-env draws from its generator at once
_INT64_MAX = np.iinfo(np.int64).max
_INFO_KEYS = ("robot", "object", "goal", "mode", "contact", "is_success", "n_repush")  # PushEnv's, in its order
_MASK_KEYS = tuple("_" + key for key in _INFO_KEYS)


class PushVectorEnv(VectorEnv):
    """N independent ``PushEnv`` worlds stepped together (see the module docstring).

    Arguments are ``PushEnv``'s (``scenario``, ``render_mode``, ``wheel_slip_std``,
    ``push_deflection_std``, ``shaping_weight``, ``shaping_gamma``, ``shaping_target``,
    ``failure_cost``, ``params``, ``observation_dtype``) plus ``num_envs``, ``max_episode_steps``
    [steps] (truncation, as the single env's TimeLimit; None: never) and ``autoreset_mode``
    (``NEXT_STEP``, Gymnasium's default, or ``SAME_STEP``, which puts ``final_obs`` and
    ``final_info`` in the info of the step that ended an episode).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10, "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(
        self,
        num_envs: int = 1,
        scenario: str = "paper",
        render_mode: str | None = None,
        wheel_slip_std: float | None = None,
        push_deflection_std: float | None = None,
        shaping_weight: float = 0.0,
        shaping_gamma: float = 1.0,
        failure_cost: float | None = None,
        params: PhysicsParams | None = None,
        shaping_target: str = "object",
        max_episode_steps: int | None = DEFAULT_MAX_EPISODE_STEPS,
        autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP,
        observation_dtype: Any = obs_layout.OBSERVATION_DTYPE,
    ) -> None:
        mode = _check_arguments(num_envs, render_mode, max_episode_steps, autoreset_mode)
        self.observation_dtype = obs_layout.check_dtype(observation_dtype)
        self.world = WorldParams.from_env_arguments(
            scenario, wheel_slip_std, push_deflection_std, shaping_weight, shaping_gamma, failure_cost, params,
            shaping_target,
        )  # fmt: skip
        self.num_envs = int(num_envs)
        self.autoreset_mode = mode
        self.metadata = {**self.metadata, "autoreset_mode": mode}
        self.render_mode = render_mode
        self.scenario = self.world.scenario
        self.params = self.world.physics
        self.noise = self.world.noise
        self.shaping_weight = self.world.reward.shaping_weight
        self.shaping_gamma = self.world.reward.shaping_gamma
        self.shaping_target = self.world.reward.shaping_target
        self.failure_cost = self.world.reward.failure_cost
        self.motions = self.world.motions
        self.max_episode_steps = None if max_episode_steps is None else int(max_episode_steps)
        self.single_observation_space = obs_layout.observation_space(self.params.workspace_size, self.observation_dtype)
        self.single_action_space = spaces.Discrete(N_MOTIONS)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self._position_bounds = obs_layout.position_bounds(self.single_observation_space)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._motions = np.array(self.motions, dtype=np.float64, order="C")  # (20, 2) [rad/s], writable for numba
        self._rngs: list[np.random.Generator | None] = [None] * self.num_envs
        # Noise read ahead per sub-env (see _step_normals): rows drawn, rows used, state before.
        self._normals = np.zeros((self.num_envs, NOISE_READ_AHEAD, 3))
        self._used = np.full(self.num_envs, NOISE_READ_AHEAD, dtype=np.int64)
        self._snapshots: list[Mapping[str, Any] | None] = [None] * self.num_envs
        self._seeds: list[int | None] = [None] * self.num_envs
        n = self.num_envs
        # World state: each sub-env's observation row holds its pose, object, goal and one-hot mode
        # [mm, rad] (pushenv.observation's layout, float64); the compiled kernels update it in place.
        self._obs = np.zeros((n, OBS_SIZE))
        self._mode = np.zeros(n, dtype=np.int64)
        # Contact, success, then seven True rows: one copy gives the info's contact, is_success and
        # its seven "_key" masks.
        self._flags = np.zeros((2 + len(_INFO_KEYS), n), dtype=bool)
        self._flags[2:] = True
        self._contact, self._success = self._flags[0], self._flags[1]
        self._n_repush = np.zeros(n, dtype=np.int64)
        self._elapsed = np.zeros(n, dtype=np.int64)  # steps since reset (the TimeLimit's count)
        self._needs_reset = np.zeros(n, dtype=bool)  # NEXT_STEP: ended last step, reset on this one
        self._restart = np.zeros(n, dtype=np.int64)  # vector_step's list of the sub-envs that restart
        self._no_noise = np.repeat(np.array(NO_NOISE)[:, None], n, axis=1)  # wheel factors, slide ratio (3, N)
        self._noise_scale: np.ndarray | None = None  # per-sub-env multiplier of the noise stds (None: all 1)
        self._has_reset = False

    # -- seeding --------------------------------------------------------------------------

    @property  # type: ignore[misc]  # read-only here: one generator per sub-env
    def np_random(self) -> tuple[np.random.Generator, ...]:  # type: ignore[override]
        """The sub-envs' generators (as ``SyncVectorEnv.np_random``)."""
        return tuple(self._rng(i) for i in range(self.num_envs))

    @property
    def np_random_seed(self) -> tuple[int | None, ...]:  # type: ignore[override]
        """The seeds the sub-envs' generators were last created from (None: not seeded yet)."""
        return tuple(self._seeds)

    def _rng(self, i: int) -> np.random.Generator:
        """Sub-env i's generator at its logical position (the noise read-ahead undone)."""
        rng = self._rngs[i]
        if rng is None:  # as gym.Env.reset(seed=None) on a fresh env
            rng, seed = seeding.np_random(None)
            self._rngs[i], self._seeds[i] = rng, seed
        snapshot = self._snapshots[i]
        if snapshot is not None:
            self._snapshots[i] = None
            if self._used[i] < NOISE_READ_AHEAD:  # rewind, then redraw only the rows used
                rng.bit_generator.state = snapshot
                rng.standard_normal((int(self._used[i]), 3))
            self._used[i] = NOISE_READ_AHEAD
        return rng

    def _step_normals(self, index: np.ndarray) -> np.ndarray:
        """The three standard normals of this step for the sub-envs ``index``, (len, 3).

        ``draw_noise`` takes ``rng.standard_normal(3)`` per step; drawing ``NOISE_READ_AHEAD``
        steps' worth in one call gives the same numbers (the generator fills them in order), so
        each sub-env reads ahead and ``_rng`` rewinds it before anything else draws (a reset).
        """
        refill = index[self._used[index] >= NOISE_READ_AHEAD]
        for i in refill.tolist():
            rng = self._rng(i)
            self._snapshots[i] = rng.bit_generator.state  # a new dict on every read
            rng.standard_normal(out=self._normals[i])
        self._used[refill] = 0
        z = self._normals[index, self._used[index]]
        self._used[index] += 1
        return z

    # -- gymnasium API ----------------------------------------------------------------------

    def reset(
        self, *, seed: int | Sequence[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset every sub-env (or those of ``options["reset_mask"]``), as ``SyncVectorEnv``.

        ``seed``: None, an int s (sub-env i gets s + i) or one seed (or None) per sub-env.
        ``options``: ``PushEnv``'s reset options (``robot``, ``object``, ``goal``), the same
        for every reset sub-env, and optionally ``reset_mask``, a bool array (N,).
        """
        n = self.num_envs
        if seed is None:
            seeds: list[int | None] = [None] * n
        elif isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            seeds = [int(seed) + i for i in range(n)]
        else:
            try:
                seeds = list(seed)  # type: ignore[arg-type]  # a sequence of int | None
            except TypeError:
                raise ValueError(f"seed must be None, an int or a list of {n} seeds, got {seed!r}") from None
            if len(seeds) != n:
                raise ValueError(f"seed must be None, an int or a list of {n} seeds, got {len(seeds)} seeds")
        if options is not None and not isinstance(options, Mapping):
            raise ValueError(f"reset options must be a dict, got {type(options).__name__}")
        options = dict(options) if options is not None else {}
        mask = options.pop("reset_mask", None)
        if mask is None:
            mask = np.ones(n, dtype=bool)
        else:
            mask = np.asarray(mask)
            if mask.shape != (n,) or mask.dtype != np.bool_ or not mask.any():
                raise ValueError(f"options['reset_mask'] must be a bool array of shape ({n},) with a True value")
        fixed = validate_options(options or None, self.params)  # before reseeding, as PushEnv
        index = np.flatnonzero(mask)
        for value in seeds:  # every seed checked, then every generator made, before any state changes
            _check_seed(value, seed)
        fresh = {i: seeding.np_random(int(value)) for i in index.tolist() if (value := seeds[i]) is not None}
        saved = (list(self._rngs), list(self._seeds), list(self._snapshots), self._used.copy())
        states = {i: rng.bit_generator.state for i in index.tolist() if (rng := self._rngs[i]) is not None}  # copies
        for i, (rng, used_seed) in fresh.items():
            self._rngs[i], self._seeds[i] = rng, used_seed
            self._snapshots[i], self._used[i] = None, NOISE_READ_AHEAD
        try:
            self._reset_worlds(index, fixed)
        except ValueError:  # a rejected start: the generators as they were, their draws undone, as PushEnv
            self._rngs, self._seeds, self._snapshots, self._used = saved
            for i, state in states.items():
                self._rngs[i].bit_generator.state = state  # type: ignore[union-attr]
            raise
        self._needs_reset[index] = False
        self._has_reset = True
        return self._observations(), self._infos(mask)

    def step(self, actions: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Step every sub-env; sub-envs that ended the previous step are reset instead (NEXT_STEP)."""
        a = self._check_actions(actions)
        if not self._has_reset:
            raise ResetNeeded("Cannot call step() before calling reset()")
        noise = self._no_noise
        if self.noise.enabled:  # the noise is drawn before the step: the actions' range checked first
            if not K.actions_in_range(a, N_MOTIONS):
                raise ValueError(f"actions must be integers in [0, {N_MOTIONS}), got {a!r}")
            noise = self._noise_factors()
        n = self.num_envs
        reward, ends = np.empty(n), np.empty((2, n), dtype=bool)
        next_step = self.autoreset_mode is AutoresetMode.NEXT_STEP
        limit = self.max_episode_steps or 0  # 0: no limit
        n_ended, n_restart = K.vector_step(
            self._obs, self._mode, self._contact, self._success, self._n_repush, self._elapsed, a, self._motions,
            noise, self._needs_reset, next_step, limit, self.params.kernel_constants,
            self.world.reward.kernel_constants, reward, ends, self._restart,
        )  # fmt: skip
        if n_ended < 0:  # nothing changed
            raise ValueError(f"actions must be integers in [0, {N_MOTIONS}), got {a!r}")
        terminated, truncated = ends[0], ends[1]
        if n_restart:  # these sub-envs started a new episode instead of stepping (NEXT_STEP)
            self._reset_worlds(self._restart[:n_restart], {})
        if next_step or not n_ended:
            return self._observations(terminated if n_ended else None), reward, terminated, truncated, self._infos()
        # SAME_STEP: report the final observation and info, then reset at once.
        done = terminated | truncated
        final_obs = self._observations(terminated)
        final_info = self._infos(done)
        ended = np.flatnonzero(done)
        self._reset_worlds(ended, {})
        infos = self._infos()
        boxed = np.full(n, None, dtype=object)
        for i in ended.tolist():
            boxed[i] = final_obs[i]
        infos["final_obs"], infos["_final_obs"] = boxed, done
        infos["final_info"], infos["_final_info"] = final_info, done.copy()
        return self._observations(), reward, terminated, truncated, infos

    def render(self) -> tuple[np.ndarray, ...] | None:
        """One uint8 (H, W, 3) frame per sub-env, as ``SyncVectorEnv.render`` returns."""
        if self.render_mode is None:
            return None
        if not self._has_reset:
            raise ResetNeeded("PushVectorEnv.render() called before reset()")
        frames = []
        for (rx, ry, th, ox, oy, gx, gy, *_), mode in zip(self._obs.tolist(), self._mode.tolist()):
            frames.append(draw_state((rx, ry, th), (ox, oy), (gx, gy), mode, self.params))
        return tuple(frames)

    # -- internals --------------------------------------------------------------------------

    def _check_actions(self, actions: Any) -> np.ndarray:
        """The actions as int64 (N,); TypeError/ValueError for a wrong dtype or shape."""
        a = actions if type(actions) is np.ndarray else np.asarray(actions)
        if a.dtype.kind not in "iu":
            raise TypeError(f"actions must be integers in [0, {N_MOTIONS}), got dtype {a.dtype}")
        if a.shape != (self.num_envs,):
            raise ValueError(f"actions must have shape ({self.num_envs},), got {a.shape}")
        if a.dtype != np.int64 or not a.flags.c_contiguous:
            a = np.ascontiguousarray(a, dtype=np.int64) if a.dtype.kind == "i" or a.max() <= _INT64_MAX else a
        if a.dtype != np.int64:
            raise ValueError(f"actions must be integers in [0, {N_MOTIONS}), got {a!r}")
        return a  # the range is checked by vector_step, before any state changes

    def _noise_factors(self) -> np.ndarray:
        """(3, N): wheel factors and slide ratio of this step (``draw_noise``'s) for the stepping
        sub-envs; 1, 1, 0 for those that reset instead (they draw nothing)."""
        stepping = ~self._needs_reset
        index = np.flatnonzero(stepping) if not stepping.all() else np.arange(self.num_envs)
        z = self._step_normals(index)
        if self._noise_scale is not None:  # scaling the normals scales both stds
            z = z * self._noise_scale[index, None]
        factors = self._no_noise.copy()
        factors[0, index], factors[1, index], factors[2, index] = noise_factors(z[:, 0], z[:, 1], z[:, 2], self.noise)
        return factors

    @property
    def noise_scale(self) -> np.ndarray:
        """(N,) multipliers of the noise stds, per sub-env (a copy; all 1 unless set)."""
        return np.ones(self.num_envs) if self._noise_scale is None else self._noise_scale.copy()

    def set_noise_scale(self, scale: Any, index: Any = None) -> None:
        """Multiply sub-envs' noise stds (wheel slip and push deflection) by ``scale`` from their next step on
        (a noiseless scenario stays noiseless).

        ``scale``: a number or one per index; ``index``: sub-env indices (None: all). For
        domain randomization (e.g. a noise level drawn per episode by a training wrapper); the
        draws of the generators do not change, only their scale. ValueError if a scale is not
        finite and >= 0, or takes a std out of ``NoiseConfig``'s range.
        """
        if index is None:
            rows = np.arange(self.num_envs)
        else:
            given = np.asarray(index)
            if given.size and (given.dtype == np.bool_ or not np.issubdtype(given.dtype, np.integer)):
                raise ValueError(f"noise scale index must be integers (not bools or fractions), got {given.tolist()}")
            rows = given.astype(np.int64).reshape(-1)
        if np.asarray(scale).dtype == np.bool_:
            raise ValueError(f"noise scale must be a number, not a bool: got {np.asarray(scale).tolist()}")
        if rows.size and (rows.min() < 0 or rows.max() >= self.num_envs):
            raise ValueError(f"noise scale index must be in [0, {self.num_envs}), got {rows.tolist()}")
        values = np.broadcast_to(np.asarray(scale, dtype=np.float64), rows.shape)
        if not np.all(np.isfinite(values)) or np.any(values < 0):
            raise ValueError(f"noise scale must be finite and >= 0, got {np.asarray(scale).tolist()}")
        if values.size:
            top = float(values.max())
            try:
                NoiseConfig(self.noise.wheel_slip_std * top, self.noise.push_deflection_std * top)
            except ValueError as exc:
                raise ValueError(f"noise scale {top} is too large for {self.noise}: {exc}") from None
        current = self.noise_scale
        current[rows] = values
        self._noise_scale = current

    def _reset_worlds(self, index: np.ndarray, fixed: dict[str, Any]) -> None:
        """Draw new starts for the sub-envs ``index`` (in order) and set their state.

        Every start is checked before any state changes, as ``PushEnv.reset`` does; then one
        compiled call (``initial_state``'s kernel) sets them all.
        """
        if index.size == 0:
            return
        physics = self.params
        rows = self.world.scenario.sample_many([self._rng(i) for i in index.tolist()], fixed, physics)
        k = physics.kernel_constants
        bad = K.first_bad_start(rows, k)  # check_start's test of all of them in one compiled call
        if bad >= 0:
            row = rows[bad].tolist()
            start = Start(robot=(row[0], row[1], row[2]), object=(row[3], row[4]), goal=(row[5], row[6]))
            check_start(start, physics, fixed)  # its message, naming the reset options
            raise AssertionError(f"start {start} failed the compiled start check but not check_start")
        K.reset_many(rows, index, k, self._obs, self._mode, self._contact, self._success, self._n_repush, self._elapsed)

    def _observations(self, ended: np.ndarray | None = None) -> np.ndarray:
        """The observations: the state rows rounded to the observation dtype (a new array), the
        rows of ``ended`` episodes' last observations clipped to the space (``clip_ended_positions``)."""
        obs = self._obs.astype(self.observation_dtype)
        if ended is not None:
            K.clip_ended_positions(obs, np.ascontiguousarray(ended), *self._position_bounds)
        return obs

    def _infos(self, mask: np.ndarray | None = None) -> dict[str, Any]:
        """Batched info of ``PushEnv``'s keys, each with its ``"_key"`` mask (default: all)."""
        poses = self._obs[:, : _GOAL.stop].copy()  # one copy; the three keys are views of it
        flags = self._flags.copy()  # contact, is_success, and a True row per key
        info: dict[str, Any] = {
            "robot": poses[:, _ROBOT],
            "object": poses[:, _OBJECT],
            "goal": poses[:, _GOAL],
            "mode": _MODE_NAMES.take(self._mode),
            "contact": flags[0],
            "is_success": flags[1],
            "n_repush": self._n_repush.copy(),
        }
        if mask is None:
            masks = flags[2:]
        else:
            masks = np.empty((len(_INFO_KEYS), self.num_envs), dtype=bool)
            masks[:] = mask
            if not mask.all():
                for key, value in info.items():
                    info[key] = _masked(value, mask)
        for key, row in zip(_MASK_KEYS, masks):
            info[key] = row
        return info


def _check_arguments(num_envs: Any, render_mode: Any, max_episode_steps: Any, autoreset_mode: Any) -> AutoresetMode:
    """ValueError naming the vector env's own argument that is invalid; the autoreset mode."""
    if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
        raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
    if render_mode not in (None, "rgb_array"):
        raise ValueError(f"render_mode must be None or 'rgb_array' for the vector env, got {render_mode!r}")
    if max_episode_steps is not None and (
        isinstance(max_episode_steps, bool)
        or not isinstance(max_episode_steps, (int, np.integer))
        or max_episode_steps < 1
    ):
        raise ValueError(f"max_episode_steps must be an integer >= 1 or None, got {max_episode_steps!r}")
    try:
        mode = AutoresetMode(autoreset_mode)
    except ValueError:
        raise ValueError(
            f"autoreset_mode must be {AutoresetMode.NEXT_STEP} or {AutoresetMode.SAME_STEP}, got {autoreset_mode!r}"
        ) from None
    if mode not in (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP):
        raise ValueError(f"autoreset_mode {mode} is not supported; use NEXT_STEP or SAME_STEP")
    return mode


def _masked(value: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """``value`` where ``mask``, zero (None for objects) elsewhere, as ``VectorEnv._add_info`` fills."""
    out = np.full(value.shape, None, dtype=object) if value.dtype == object else np.zeros_like(value)
    out[mask] = value[mask]
    return out


def _check_seed(value: Any, given: Any) -> None:
    """ValueError naming ``given`` (the whole ``seed`` argument) unless ``value`` is None or a
    non-negative integer (what Gymnasium's ``seeding.np_random`` takes)."""
    if value is None:
        return
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
        raise ValueError(f"seed must be None, a non-negative int or one such seed (or None) per sub-env, got {given!r}")
