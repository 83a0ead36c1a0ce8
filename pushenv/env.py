"""``PushEnv``: the Gymnasium adapter around the pure world functions of ``pushenv.world``."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from pushenv import observation as obs_layout
from pushenv.motions import N_MOTIONS, STEP_LENGTH, make_motions
from pushenv.observation import MODE_NAMES
from pushenv.physics import START_IN_GOAL, START_OVERLAP, PhysicsParams, _start_problem
from pushenv.render import HumanWindow, draw_state
from pushenv.scenarios import NoiseConfig, Scenario, Start, get_scenario
from pushenv.world import draw_noise, initial_state, potential, world_step

DEFAULT_MAX_EPISODE_STEPS = 400  # step limit of the registered ids (TimeLimit) [steps]
RESET_OPTIONS = ("robot", "object", "goal")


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
    ``env.unwrapped.motions`` (20, 2); ``env.unwrapped.dt`` is the step duration [s].

    ## Observation Space

    ``Box(10,)`` float64, the full state, so that a planner acts from the observation alone:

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
    Positions have 100 mm of slack beyond the workspace for the last step of a failed episode.

    ## Rewards

    -1 per step (the paper minimizes time). Leaving the workspace costs an extra
    ``failure_cost`` (default: 400, the registered step limit), so that no failure
    ever scores better than a success. Optional potential-based shaping for RL
    (``shaping_weight`` > 0) adds ``w (gamma Phi(s') - Phi(s)) / 10 mm`` with
    Phi = -(robot-object gap + object-goal distance) [mm] and Phi = 0 at termination; it keeps
    the optimal policy (Ng et al., 1999) when ``shaping_gamma`` is the agent's discount.

    ## Starting State

    By ``scenario``: ``paper`` (§5.1) puts the robot at (70 mm, 70 mm, 45 deg), the object
    touching it at phi_0 drawn uniformly in [-10, 10] deg, the goal at (200, 200) mm;
    ``random`` draws robot pose, object and goal uniformly with margins (object not touching,
    at least 50 mm from the goal, pre-push pose inside the workspace); ``noisy`` is ``random``
    with 5 % wheel slip and 5 deg push deflection (std per step). ``reset(options=...)`` fixes
    any of ``robot`` (x, y, theta), ``object`` (x, y), ``goal`` (x, y); the rest is sampled.

    ## Episode End

    Termination: success when the object centre is inside the goal square
    (``info["is_success"]``), failure when the robot or object centre leaves the workspace.
    Truncation: at 400 steps, by the ``TimeLimit`` of the registration.

    ## Arguments

    >>> import gymnasium as gym
    >>> import pushenv
    >>> env = gym.make("pushenv/Push-v0", scenario="random", render_mode="rgb_array")
    >>> obs, info = env.reset(seed=0)
    >>> obs.shape, sorted(info)[:4]
    ((10,), ['contact', 'goal', 'is_success', 'mode'])

    - ``scenario``: ``"paper"`` (default), ``"random"`` or ``"noisy"``.
    - ``render_mode``: ``None``, ``"rgb_array"`` (uint8 (540, 540, 3), no display needed) or
      ``"human"`` (a pygame window: ``pip install "pushenv[render]"``).
    - ``wheel_slip_std`` [1], ``push_deflection_std`` [rad]: noise levels; ``None`` takes the
      scenario's (zero except for ``noisy``).
    - ``shaping_weight`` [1], ``shaping_gamma`` [1]: optional potential-based shaping.
    - ``failure_cost`` [steps]: extra cost of leaving the workspace; ``None`` uses the registered
      step limit, 400 (pass it when you raise ``max_episode_steps``).
    - ``params``: a ``PhysicsParams`` to change the physical constants.

    ## Version History

    - v0: initial version.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 10}

    # World state as Python floats: the fast path of the physics [mm, rad].
    _rx: float
    _ry: float
    _th: float
    _ox: float
    _oy: float
    _gx: float
    _gy: float
    _mode: int
    _contact: bool
    _success: bool
    _n_repush: int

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
    ) -> None:
        self.scenario: Scenario = get_scenario(scenario)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        if params is not None and not isinstance(params, PhysicsParams):
            raise TypeError(f"params must be a PhysicsParams, got {type(params).__name__}")
        for name, value in (("shaping_weight", shaping_weight), ("shaping_gamma", shaping_gamma)):
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
        if shaping_gamma > 1:
            raise ValueError(f"shaping_gamma must be in [0, 1], got {shaping_gamma!r}")
        if failure_cost is not None and not (
            isinstance(failure_cost, (int, float)) and math.isfinite(failure_cost) and failure_cost >= 0
        ):
            raise ValueError(f"failure_cost must be a finite number >= 0 or None, got {failure_cost!r}")
        self.render_mode = render_mode
        self.params = params or PhysicsParams()
        default = self.scenario.noise
        self.noise = NoiseConfig(
            default.wheel_slip_std if wheel_slip_std is None else wheel_slip_std,
            default.push_deflection_std if push_deflection_std is None else push_deflection_std,
        )
        self.shaping_weight = float(shaping_weight)
        self.shaping_gamma = float(shaping_gamma)
        self._failure_cost = failure_cost
        self.motions = make_motions(self.params)
        self._motion_rows = [tuple(map(float, row)) for row in self.motions]
        self.action_space = spaces.Discrete(N_MOTIONS)
        self.observation_space = obs_layout.observation_space(self.params.workspace_size)
        self._window: HumanWindow | None = None
        self._set_state(Start((70.0, 70.0, 0.0), (150.0, 150.0), (200.0, 200.0)))

    # -- public properties -----------------------------------------------------------------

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
        return float(DEFAULT_MAX_EPISODE_STEPS if self._failure_cost is None else self._failure_cost)

    # -- gymnasium API ------------------------------------------------------------------------

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        fixed = validate_options(options, self.params)  # before reseeding: a bad call changes nothing
        saved_rng = (self._np_random, self._np_random_seed)
        super().reset(seed=seed)
        try:
            start = self.scenario.sample(self.np_random, fixed, self.params)
            check_start(start, self.params)
        except ValueError:
            self._np_random, self._np_random_seed = saved_rng
            raise
        self._set_state(start)
        if self.render_mode == "human":
            self.render()
        return self._observation(), self._info()

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        a = action if type(action) is int else _as_action(action)
        if not 0 <= a < N_MOTIONS:
            raise ValueError(f"action must be an integer in [0, {N_MOTIONS}), got {action!r}")
        omega_l, omega_r = self._motion_rows[a]
        slip_l, slip_r, slide = draw_noise(self.np_random, self.noise)
        r = world_step(
            self._rx,
            self._ry,
            self._th,
            self._ox,
            self._oy,
            self._gx,
            self._gy,
            self._mode,
            omega_l * slip_l,
            omega_r * slip_r,
            self.params,
            slide,
        )
        terminated = bool(r.success or r.failure)
        reward = -1.0
        if r.failure and not r.success:
            reward -= self.failure_cost
        if self.shaping_weight:
            before = potential(self._rx, self._ry, self._ox, self._oy, self._gx, self._gy, self.params)
            after = (
                0.0
                if terminated
                else potential(r.robot_x, r.robot_y, r.object_x, r.object_y, self._gx, self._gy, self.params)
            )
            reward += self.shaping_weight * (self.shaping_gamma * after - before) / STEP_LENGTH
        self._rx, self._ry, self._th, self._ox, self._oy = r.robot_x, r.robot_y, r.robot_theta, r.object_x, r.object_y
        self._mode, self._contact, self._success = r.mode, r.contact, r.success
        self._n_repush += int(r.entered_repush)
        if self.render_mode == "human":
            self.render()
        return self._observation(), reward, terminated, False, self._info()

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' or 'human'.")
            return None
        frame = draw_state(
            (self._rx, self._ry, self._th), (self._ox, self._oy), (self._gx, self._gy), self._mode, self.params
        )
        if self.render_mode == "rgb_array":
            return frame
        if self._window is None:
            self._window = HumanWindow(int(self.metadata["render_fps"]))
        self._window.show(frame)
        return None

    def close(self) -> None:
        if self._window is not None:
            self._window.close()
            self._window = None

    # -- state --------------------------------------------------------------------------------

    def _set_state(self, start: Start) -> None:
        s = initial_state(start, self.params)
        self._rx, self._ry, self._th, self._ox, self._oy, self._gx, self._gy = (
            s.robot_x,
            s.robot_y,
            s.robot_theta,
            s.object_x,
            s.object_y,
            s.goal_x,
            s.goal_y,
        )
        self._mode, self._contact, self._success = s.mode, s.contact, s.success
        self._n_repush = 0

    def _observation(self) -> np.ndarray:
        return obs_layout.encode(self._rx, self._ry, self._th, self._ox, self._oy, self._gx, self._gy, self._mode)

    def _info(self) -> dict[str, Any]:
        return {
            "robot": (self._rx, self._ry, self._th),
            "object": (self._ox, self._oy),
            "goal": (self._gx, self._gy),
            "mode": MODE_NAMES[self._mode],
            "contact": bool(self._contact),
            "is_success": bool(self._success),
            "n_repush": self._n_repush,
        }


def _as_action(action: Any) -> int:
    """Validate a non-``int`` action (numpy integer, 0-d or one-element integer array)."""
    if isinstance(action, (bool, np.bool_)):
        raise TypeError(f"action must be an integer in [0, {N_MOTIONS}), got the bool {action!r}")
    if isinstance(action, np.integer):
        return int(action)
    if isinstance(action, np.ndarray) and action.size == 1 and action.dtype.kind in "iu":
        return int(action.reshape(()))
    raise TypeError(f"action must be an integer in [0, {N_MOTIONS}), got {action!r} of type {type(action).__name__}")


def _finite_tuple(name: str, value: Any, size: int) -> tuple[float, ...]:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"reset option {name!r} must be {size} numbers, got {value!r}") from None
    if arr.shape != (size,):
        raise ValueError(f"reset option {name!r} must have shape ({size},), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"reset option {name!r} must be finite, got {value!r}")
    return tuple(float(v) for v in arr)


def validate_options(options: Mapping[str, Any] | None, params: PhysicsParams) -> dict[str, Any]:
    """Check ``reset`` options; return the fixed parts as float tuples. ValueError names the option."""
    if options is None:
        return {}
    if not isinstance(options, Mapping):
        raise ValueError(f"reset options must be a dict, got {type(options).__name__}")
    unknown = sorted(set(options) - set(RESET_OPTIONS), key=repr)  # keys of any type, e.g. {1: ..., "x": ...}
    if unknown:
        raise ValueError(f"unknown reset option(s) {unknown}; known: {list(RESET_OPTIONS)}")
    fixed: dict[str, Any] = {}
    size = params.workspace_size
    for name, n in (("robot", 3), ("object", 2), ("goal", 2)):
        if name not in options or options[name] is None:
            continue
        value = _finite_tuple(name, options[name], n)
        if not (0 <= value[0] <= size and 0 <= value[1] <= size):
            raise ValueError(f"reset option {name!r} = {value[:2]} lies outside the workspace [0, {size}]^2 mm")
        fixed[name] = value
    return fixed


def check_start(start: Start, params: PhysicsParams) -> None:
    """ValueError if the bodies overlap or the object starts in the goal (naming the options)."""
    (rx, ry, _), (ox, oy), (gx, gy) = start.robot, start.object, start.goal
    problem = _start_problem(rx, ry, ox, oy, gx, gy, params.kernel_constants)
    if problem == START_OVERLAP:
        dx, dy = ox - rx, oy - ry
        dist = math.sqrt(dx * dx + dy * dy)  # for the message; the test is the kernel's
        raise ValueError(
            f"reset options 'robot' and 'object' overlap: centres {dist:.3f} mm apart, "
            f"they need at least {params.contact_distance} mm"
        )
    if problem == START_IN_GOAL:
        raise ValueError("reset options 'object' and 'goal': the object starts inside the goal square")
