"""``PushEnv``: the Gymnasium adapter over the world model of ``pushenv.world``."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.error import ResetNeeded

from pushenv import _kernels as K
from pushenv import observation as obs_layout
from pushenv.motions import N_MOTIONS
from pushenv.observation import MODE_NAMES
from pushenv.params import DEFAULT_MAX_EPISODE_STEPS, PhysicsParams
from pushenv.render import HumanWindow, draw_state
from pushenv.scenarios import RESET_OPTIONS, Scenario, check_start, validate_options
from pushenv.world import WorldParams, WorldState, draw_noise, initial, transition

STEP_AFTER_END = (
    "You are calling 'step()' even though this environment has already returned terminated = True. "
    "You should always call 'reset()' once you receive 'terminated = True': PushEnv stays in the terminal "
    "state (same observation and info, reward 0, terminated = True) until reset()."
)

__all__ = ["DEFAULT_MAX_EPISODE_STEPS", "RESET_OPTIONS", "PushEnv", "check_start", "validate_options"]


class PushEnv(gym.Env[np.ndarray, np.int64]):
    """A two-wheeled robot pushes a disk into a goal square (Kobayashi et al.'s pushing task).

    ## Description

    A differential-drive robot (a disk of radius 25 mm, wheel radius R = 20 mm, axle L = 50 mm)
    and a free disk (radius 15 mm) move in the square workspace [0, 250] mm x [0, 250] mm. The
    robot must push the object until its centre lies inside a 20 mm goal square. The object has no
    dynamics of its own: whenever the robot overlaps it by d, it is moved by d along the line of
    centres (the paper's appendix), applied in substeps of at most 0.5 mm of robot travel. Pushing
    is unstable: an object off the robot's axis slides off unless the robot steers, which is why
    leaving contact and pushing again (re-pushing) pays.

    ## Action Space

    ``Discrete(20)``: one of 20 wheel-speed pairs (omega_l, omega_r) [rad/s], held for dt = 1 s.

    | index | motion                         | omega_l | omega_r |
    |-------|--------------------------------|---------|---------|
    | 0     | turn left in place, +10 deg    | -0.2182 | +0.2182 |
    | 1     | turn right in place, -10 deg   | +0.2182 | -0.2182 |
    | 2     | forward 10 mm, turn -20 deg    | +0.9363 | +0.0637 |
    | 3     | forward 10 mm, turn -15 deg    | +0.8272 | +0.1728 |
    | 4     | forward 10 mm, turn -10 deg    | +0.7182 | +0.2818 |
    | 5     | forward 10 mm, turn -5 deg     | +0.6091 | +0.3909 |
    | 6     | forward 10 mm, straight        | +0.5000 | +0.5000 |
    | 7     | forward 10 mm, turn +5 deg     | +0.3909 | +0.6091 |
    | 8     | forward 10 mm, turn +10 deg    | +0.2818 | +0.7182 |
    | 9     | forward 10 mm, turn +15 deg    | +0.1728 | +0.8272 |
    | 10    | forward 10 mm, turn +20 deg    | +0.0637 | +0.9363 |
    | 11    | backward 10 mm, turn +20 deg   | -0.9363 | -0.0637 |
    | 12    | backward 10 mm, turn +15 deg   | -0.8272 | -0.1728 |
    | 13    | backward 10 mm, turn +10 deg   | -0.7182 | -0.2818 |
    | 14    | backward 10 mm, turn +5 deg    | -0.6091 | -0.3909 |
    | 15    | backward 10 mm, straight       | -0.5000 | -0.5000 |
    | 16    | backward 10 mm, turn -5 deg    | -0.3909 | -0.6091 |
    | 17    | backward 10 mm, turn -10 deg   | -0.2818 | -0.7182 |
    | 18    | backward 10 mm, turn -15 deg   | -0.1728 | -0.8272 |
    | 19    | backward 10 mm, turn -20 deg   | -0.0637 | -0.9363 |

    One step moves the robot about one cell of the paper's grid (10 mm, 10 deg). The table is
    ``env.unwrapped.motions`` (20, 2); ``env.unwrapped.dt`` is the step duration [s]. An action
    is an ``int``, a numpy integer or an integer array of shape () or (1,) (SB3's ``predict`` of
    one observation, or of a batch of one); any other type or shape is a TypeError naming it, a
    value outside [0, 20) a ValueError, and the episode goes on as before the call.

    ## Observation Space

    ``Box(10,)`` float32, the full state, so that a planner acts from the observation alone:

    | index | name          | unit | bounds      |
    |-------|---------------|------|-------------|
    | 0     | robot_x       | mm   | [-100, 350] |
    | 1     | robot_y       | mm   | [-100, 350] |
    | 2     | robot_theta   | rad  | [-pi, pi]   |
    | 3     | object_x      | mm   | [-100, 350] |
    | 4     | object_y      | mm   | [-100, 350] |
    | 5     | goal_x        | mm   | [0, 250]    |
    | 6     | goal_y        | mm   | [0, 250]    |
    | 7     | mode_approach | 1    | {0, 1}      |
    | 8     | mode_push     | 1    | {0, 1}      |
    | 9     | mode_repush   | 1    | {0, 1}      |

    Modes (paper Fig. 5): ``push`` while the bodies touch with the object within +-30 deg of the
    heading; ``approach`` before the first push; ``repush`` out of push contact after a push.
    ``info["n_repush"]`` counts the re-pushes: push contact left on a step the episode goes on
    from (a step that reaches the goal or leaves the workspace counts none, whatever its mode).
    Positions have 100 mm of slack beyond the workspace for the last step of a failed episode,
    and that last observation is clipped to it (a step of extreme slip can travel farther).
    The world state is float64; the observation is that state rounded to float32 (within 1.6e-5
    mm and 1.2e-7 rad), the dtype most RL libraries expect, and the bounds are the table's
    rounded to float32 (so every observation lies in the space); the info's ``robot``,
    ``object`` and ``goal`` hold the exact float64 state. ``observation_dtype=np.float64`` gives
    the exact state as the observation instead, but for a last observation clipped to the slack
    (``pushenv.observation``).

    ## Rewards

    -1 per step (the paper minimizes time). Leaving the workspace costs an extra
    ``failure_cost`` (default: 400, the registered step limit), so that no failure
    ever scores better than a success. Optional potential-based shaping for RL
    (``shaping_weight`` > 0) adds ``w (gamma Phi(s') - Phi(s)) / 10 mm`` with
    Phi = -(robot-object gap + object-goal distance) [mm] and Phi = 0 at termination; it keeps
    the optimal policy (Ng et al., 1999) when ``shaping_gamma`` is the agent's discount. With
    ``shaping_target="prepush"`` the robot's term is its distance to the pre-push point instead
    (its centre touching the object from the side away from the goal), where a push starts.

    ## Starting State

    By ``scenario``: ``paper`` (§5.1) puts the robot at (70 mm, 70 mm, 45 deg), the object
    touching it at phi_0 drawn uniformly in [-10, 10] deg, the goal at (200, 200) mm;
    ``random`` draws robot pose, object and goal uniformly with margins (object not touching,
    at least 50 mm from the goal, pre-push pose inside the workspace); ``noisy`` is ``random``
    with 5 % wheel slip and 5 deg push deflection (std per step). ``reset(options=...)`` fixes
    any of ``robot`` (x, y, theta), ``object`` (x, y), ``goal`` (x, y); the rest is sampled.
    Every start, sampled or fixed, passes ``check_start``: each centre inside the workspace, the
    bodies not overlapping, the object not in the goal; otherwise ``reset`` raises a ValueError
    naming the options and leaves the env as it was (e.g. ``paper`` with a fixed robot facing a
    near corner, which would place the object outside).

    ## Episode End

    Termination: success when the object centre is inside the goal square
    (``info["is_success"]``), failure when the robot or object centre leaves the workspace.
    Truncation: at 400 steps, by the ``TimeLimit`` of the registration.

    The terminal state is absorbing: a ``step()`` after ``terminated=True`` without ``reset()``
    logs Gymnasium's warning (once per episode, as CartPole does) and returns the terminal
    observation and info again with reward 0 and ``terminated=True``; the world does not move and
    the generator draws nothing. ``step()`` before the first ``reset()`` raises
    ``gymnasium.error.ResetNeeded``.

    ## Arguments

    >>> import gymnasium as gym
    >>> import pushenv
    >>> env = gym.make("pushenv/PushRandom-v0", render_mode="rgb_array")
    >>> obs, info = env.reset(seed=0)
    >>> obs.shape, sorted(info)[:4]
    ((10,), ['contact', 'goal', 'is_success', 'mode'])

    Registered ids: ``pushenv/Push-v0`` (``scenario`` by keyword, ``"paper"`` by default) and
    one id per scenario, ``pushenv/PushPaper-v0``, ``pushenv/PushRandom-v0`` and
    ``pushenv/PushNoisy-v0``; each has a 400-step TimeLimit and a native vector env
    (``gym.make_vec(id, num_envs=N)``). Keywords (a value outside its range raises a ValueError
    naming the argument and the range):

    - ``scenario``: ``"paper"`` (default), ``"random"`` or ``"noisy"``.
    - ``render_mode``: ``None``, ``"rgb_array"`` (uint8 (540, 540, 3), no display needed) or
      ``"human"`` (a pygame window: ``pip install "pushenv[render]"``).
    - ``wheel_slip_std`` [1], in [0, 1], ``push_deflection_std`` [rad], in [0, pi/4): noise
      levels; ``None`` takes the scenario's (zero except for ``noisy``).
    - ``shaping_weight`` [1], in [0, 1e6], ``shaping_gamma`` [1], in [0, 1]: optional
      potential-based shaping; ``shaping_target``: ``"object"`` (default) or ``"prepush"``, the
      robot's term of its potential (above).
    - ``failure_cost`` [steps], in [0, 1e9]: extra cost of leaving the workspace; ``None`` uses
      the registered step limit, 400 (pass it when you raise ``max_episode_steps``).
    - ``params``: a ``PhysicsParams`` to change the physical constants (each with its range,
      see ``pushenv.params``).
    - ``observation_dtype``: ``np.float32`` (default) or ``np.float64`` (the exact state); any
      other value raises a ValueError.

    ``env.unwrapped.world`` is the resulting ``pushenv.world.WorldParams`` (scenario, physics,
    noise, reward); the env is an adapter over that model's ``initial`` and ``transition``.

    ## Version History

    - v0: first version.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 10}

    def __init__(
        self,
        scenario: str = "paper",
        render_mode: str | None = None,
        wheel_slip_std: float | None = None,
        push_deflection_std: float | None = None,
        shaping_weight: float = 0.0,
        shaping_gamma: float = 1.0,
        failure_cost: float | None = None,
        params: PhysicsParams | None = None,
        shaping_target: str = "object",
        observation_dtype: Any = obs_layout.OBSERVATION_DTYPE,
    ) -> None:
        self.observation_dtype = obs_layout.check_dtype(observation_dtype)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        self.world = WorldParams.from_env_arguments(
            scenario, wheel_slip_std, push_deflection_std, shaping_weight, shaping_gamma, failure_cost, params,
            shaping_target,
        )
        self.render_mode = render_mode
        self.action_space = spaces.Discrete(N_MOTIONS)
        self.observation_space = obs_layout.observation_space(self.params.workspace_size, self.observation_dtype)
        self._position_bounds = obs_layout.position_bounds(self.observation_space)
        self._window: HumanWindow | None = None
        self._state: WorldState | None = None  # None until the first reset
        self._ended = False  # the episode has terminated (the state is absorbing until reset)
        self._warned = False  # STEP_AFTER_END was logged in this episode

    # -- the world's parameters, by name -------------------------------------------------------

    @property
    def scenario(self) -> Scenario:
        return self.world.scenario

    @property
    def params(self) -> PhysicsParams:
        """The physical constants (``PhysicsParams``)."""
        return self.world.physics

    @property
    def noise(self) -> Any:
        """The noise levels (``NoiseConfig``)."""
        return self.world.noise

    @property
    def motions(self) -> np.ndarray:
        """The (20, 2) motion table (omega_l, omega_r) [rad/s]."""
        return self.world.motions

    @property
    def shaping_weight(self) -> float:
        return self.world.reward.shaping_weight

    @property
    def shaping_gamma(self) -> float:
        return self.world.reward.shaping_gamma

    @property
    def shaping_target(self) -> str:
        return self.world.reward.shaping_target

    @property
    def dt(self) -> float:
        """Duration of one step [s]."""
        return self.params.dt

    @property
    def failure_cost(self) -> float:
        """Extra cost of leaving the workspace [steps]: the argument, else the registered limit.

        Gymnasium hides the TimeLimit's limit from the unwrapped env, so the default is the
        registration's constant (400); with ``gym.make(..., max_episode_steps=M)`` for M > 400,
        pass ``failure_cost=M`` too, so that no failure scores better than a success.
        """
        return self.world.reward.failure_cost

    # -- gymnasium API ------------------------------------------------------------------------

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode: ``seed`` reseeds the generator, ``options`` may fix ``robot`` (x, y,
        theta) [mm, rad], ``object`` (x, y) and ``goal`` (x, y) [mm]; the rest is sampled by the
        scenario. A start that fails ``check_start`` raises a ValueError and changes nothing.
        Returns the observation and the info."""
        fixed = validate_options(options, self.params)  # before reseeding: a bad call changes nothing
        saved_rng = (self._np_random, self._np_random_seed)
        saved_state = None if self._np_random is None else self._np_random.bit_generator.state  # a copy
        super().reset(seed=seed)
        try:
            _, self._state = initial(self.world, self.np_random, fixed)
        except ValueError:  # the generator as it was: the sampler's draws undone too
            self._np_random, self._np_random_seed = saved_rng
            if self._np_random is not None and saved_state is not None:
                self._np_random.bit_generator.state = saved_state
            raise
        self._ended = self._warned = False
        if self.render_mode == "human":
            self.render()
        return self._observation(), self._info()

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Apply motion ``action`` (an integer in [0, 20)) for dt = 1 s. Returns the observation,
        the reward (-1 per step, minus ``failure_cost`` on leaving the workspace), terminated
        (success or failure), truncated (always False here: the registration's TimeLimit
        truncates) and the info (``mode``, ``is_success``, ``n_repush``, the exact state)."""
        a = action if type(action) is int else _as_action(action)
        if not 0 <= a < N_MOTIONS:
            raise ValueError(f"action must be an integer in [0, {N_MOTIONS}), got {action!r}")
        if self._state is None:
            raise ResetNeeded("PushEnv.step() called before reset()")
        if self._ended:  # the terminal state is absorbing: no motion, no draw, reward 0
            if not self._warned:
                gym.logger.warn(STEP_AFTER_END)
                self._warned = True
            return self._observation(), 0.0, True, False, self._info()
        t = transition(self.world, self._state, a, draw_noise(self.np_random, self.noise))
        self._state, self._ended = t.state, t.terminated
        if self.render_mode == "human":
            self.render()
        return self._observation(), t.reward, t.terminated, False, self._info()

    def render(self) -> np.ndarray | None:
        """The current state drawn: a uint8 (540, 540, 3) frame for ``"rgb_array"``, a pygame
        window for ``"human"`` (returns None), a warning and None without a render mode."""
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' or 'human'.")
            return None
        s = self._current()
        frame = draw_state((s.robot_x, s.robot_y, s.robot_theta), (s.object_x, s.object_y), (s.goal_x, s.goal_y),
                           s.mode, self.params)  # fmt: skip
        if self.render_mode == "rgb_array":
            return frame
        if self._window is None:
            self._window = HumanWindow(int(self.metadata["render_fps"]))
        self._window.show(frame)
        return None

    def close(self) -> None:
        """Close the ``"human"`` window, if one is open."""
        if self._window is not None:
            self._window.close()
            self._window = None

    # -- state --------------------------------------------------------------------------------

    def _current(self) -> WorldState:
        if self._state is None:
            raise ResetNeeded("call PushEnv.reset() first: the world has no state yet")
        return self._state

    def _observation(self) -> np.ndarray:
        s = self._current()
        obs = obs_layout.encode(s[0], s[1], s[2], s[3], s[4], s[5], s[6], s[7], self.observation_dtype)
        if self._ended:  # a failure may have ended beyond the slack: clipped as the vector env clips
            K.clip_ended_positions(obs.reshape(1, -1), _ONE_ENDED, *self._position_bounds)
        return obs

    def _info(self) -> dict[str, Any]:
        s = self._current()
        return {
            "robot": (s.robot_x, s.robot_y, s.robot_theta),
            "object": (s.object_x, s.object_y),
            "goal": (s.goal_x, s.goal_y),
            "mode": MODE_NAMES[s.mode],
            "contact": bool(s.contact),
            "is_success": bool(s.success),
            "n_repush": s.n_repush,
        }


_ONE_ENDED = np.ones(1, dtype=np.bool_)  # the single env's one row, for clip_ended_positions


def _as_action(action: Any) -> int:
    """Validate a non-``int`` action (numpy integer, integer array of shape () or (1,): SB3's
    ``predict`` of one observation, or of a batch of one). Any other shape is refused, even of one
    element: (1, 1) is a batch of a batch, a caller's bug."""
    if isinstance(action, (bool, np.bool_)):
        raise TypeError(f"action must be an integer in [0, {N_MOTIONS}), got the bool {action!r}")
    if isinstance(action, np.integer):
        return int(action)
    if isinstance(action, np.ndarray) and action.dtype.kind in "iu":
        if action.shape not in ((), (1,)):
            raise TypeError(
                f"action must be an integer in [0, {N_MOTIONS}), got an array of shape {action.shape} "
                "(one action: shape () or (1,))"
            )
        return int(action.reshape(()))
    raise TypeError(f"action must be an integer in [0, {N_MOTIONS}), got {action!r} of type {type(action).__name__}")
