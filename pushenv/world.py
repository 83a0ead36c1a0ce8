"""The world model in functional form: parameters, state, and pure functions of them.

As in Gymnasium's functional environments (``gymnasium.experimental.functional.FuncEnv``), the
model is data plus functions, and the envs are adapters over it:

- ``WorldParams``: everything fixed for an env's life (scenario, physics, noise, reward),
  frozen and validated;
- ``WorldState``: the world at one instant (floats, or arrays of shape (N,));
- ``initial(world, rng, fixed)``: a checked start drawn from the scenario (``sample_start``),
  and its state;
- ``transition(world, state, action, noise)``: the next state, the reward, the episode end;
- ``reward(world, state, next_state)`` and ``terminated(world, state)``: the reward and the
  end test on their own (``transition`` computes them in the same compiled call);
- ``draw_noise`` / ``noise_factors``: a step's noise from the generator or from normals.

``PushEnv`` keeps one ``WorldState``; ``PushVectorEnv`` keeps N of them in arrays and steps them
with ``pushenv._kernels.vector_step``, which applies ``transition``'s kernel to each. The
reward is ``pushenv._kernels.reward_one``, the one implementation both use.

``world_step`` is the transition without the reward, on floats or arrays of any shape, for the
planners' models; ``next_mode`` is the mode machine (the paper's Fig. 5).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any, NamedTuple

import numpy as np

from pushenv import _kernels as K
from pushenv._arrays import any_array, broadcast_shape, run_loop
from pushenv._kernels import MAX_DEFLECTION, REWARD_CONSTANTS
from pushenv.motions import STEP_LENGTH, make_motions
from pushenv.params import DEFAULT_MAX_EPISODE_STEPS, NoiseConfig, PhysicsParams, check_range
from pushenv.physics import outside_workspace
from pushenv.scenarios import Scenario, Start, check_start, get_scenario

__all__ = [
    "MAX_DEFLECTION",
    "NO_NOISE",
    "RewardParams",
    "StepResult",
    "Transition",
    "WorldParams",
    "WorldState",
    "draw_noise",
    "initial",
    "initial_state",
    "next_mode",
    "noise_factors",
    "reward",
    "sample_start",
    "terminated",
    "transition",
    "world_step",
]

_transition_one = K.transition_one  # module globals: the single env's hot path


SHAPING_TARGETS = ("object", "prepush")  # where the shaping's potential wants the robot (RewardParams)


@dataclass(frozen=True)
class RewardParams:
    """The reward: -1 per step, ``failure_cost`` more on failure, optional potential-based shaping
    ``shaping_weight (shaping_gamma Phi(s') - Phi(s)) / shaping_length`` with
    Phi = -(robot's distance to its target + object-goal distance) [mm] and Phi(s') = 0 at
    termination. The target (``shaping_target``): ``"object"``, the robot-object gap, or
    ``"prepush"``, the pre-push point (the robot touching the object from the side away from the goal)."""

    failure_cost: float = float(DEFAULT_MAX_EPISODE_STEPS)  # [steps], in [0, 1e9]
    shaping_weight: float = 0.0  # w [1], in [0, 1e6]; 0: no shaping
    shaping_gamma: float = 1.0  # the agent's discount [1], in [0, 1]
    shaping_length: float = STEP_LENGTH  # the potential's unit: one motion's path [mm], in (0, 1e6]
    shaping_target: str = "object"  # one of SHAPING_TARGETS

    def __post_init__(self) -> None:  # checked, and stored as floats
        if self.shaping_target not in SHAPING_TARGETS:
            raise ValueError(f"shaping_target must be one of {SHAPING_TARGETS}, got {self.shaping_target!r}")
        for name, value in (
            ("failure_cost", check_range("failure_cost", self.failure_cost, 0.0, 1e9, unit="steps")),
            ("shaping_weight", check_range("shaping_weight", self.shaping_weight, 0.0, 1e6)),
            ("shaping_gamma", check_range("shaping_gamma", self.shaping_gamma, 0.0, 1.0)),
            ("shaping_length", check_range("shaping_length", self.shaping_length, 0.0, 1e6, open_low=True, unit="mm")),
        ):
            object.__setattr__(self, name, value)

    @property
    def shaping_prepush(self) -> float:
        """1.0 when the potential's target is the pre-push point, else 0.0 (the kernel's flag)."""
        return float(self.shaping_target == "prepush")

    @cached_property
    def kernel_constants(self) -> tuple[float, ...]:
        """The constants as the compiled reward takes them, in the order of ``REWARD_CONSTANTS``."""
        return tuple(float(getattr(self, name)) for name in REWARD_CONSTANTS)


@dataclass(frozen=True)
class WorldParams:
    """Everything an env holds fixed: how episodes start, the physics, the noise, the reward."""

    scenario: Scenario = field(default_factory=lambda: get_scenario("paper"))
    physics: PhysicsParams = PhysicsParams()
    noise: NoiseConfig = NoiseConfig()
    reward: RewardParams = RewardParams()

    def __post_init__(self) -> None:
        for name, kind in (("scenario", Scenario), ("physics", PhysicsParams), ("noise", NoiseConfig),
                           ("reward", RewardParams)):  # fmt: skip
            value = getattr(self, name)
            if not isinstance(value, kind):
                raise TypeError(f"WorldParams.{name} must be a {kind.__name__}, got {type(value).__name__}")

    @classmethod
    def from_env_arguments(
        cls,
        scenario: str = "paper",
        wheel_slip_std: float | None = None,
        push_deflection_std: float | None = None,
        shaping_weight: float = 0.0,
        shaping_gamma: float = 1.0,
        failure_cost: float | None = None,
        params: PhysicsParams | None = None,
        shaping_target: str = "object",
    ) -> WorldParams:
        """The world of the envs' keyword arguments (both envs take these): ``None`` noise takes
        the scenario's, ``None`` failure cost the registered step limit. ValueError or TypeError
        naming the argument."""
        chosen = get_scenario(scenario)
        if params is not None and not isinstance(params, PhysicsParams):
            raise TypeError(f"params must be a PhysicsParams, got {type(params).__name__}")
        default = chosen.noise
        noise = NoiseConfig(
            default.wheel_slip_std if wheel_slip_std is None else wheel_slip_std,
            default.push_deflection_std if push_deflection_std is None else push_deflection_std,
        )
        cost = DEFAULT_MAX_EPISODE_STEPS if failure_cost is None else failure_cost
        reward = RewardParams(cost, shaping_weight, shaping_gamma, shaping_target=shaping_target)
        return cls(chosen, params or PhysicsParams(), noise, reward)

    @cached_property
    def motions(self) -> np.ndarray:
        """The (20, 2) motion table (omega_l, omega_r) [rad/s] of these physics, read-only."""
        return make_motions(self.physics)

    @cached_property
    def motion_rows(self) -> tuple[tuple[float, float], ...]:
        """The motion table as float pairs (the single env's fast path)."""
        return tuple((float(wl), float(wr)) for wl, wr in self.motions)


class WorldState(NamedTuple):
    """The world at one instant: floats, or arrays of shape (N,) for N worlds."""

    robot_x: Any  # [mm]
    robot_y: Any  # [mm]
    robot_theta: Any  # [rad], in [-pi, pi)
    object_x: Any  # [mm]
    object_y: Any  # [mm]
    goal_x: Any  # [mm]
    goal_y: Any  # [mm]
    mode: Any  # APPROACH, PUSH or REPUSH (int, or int64)
    contact: Any  # the bodies touch (bool)
    success: Any  # the object centre is inside the goal square (bool)
    n_repush: Any  # re-pushes since the start: entries into repush on steps the episode went on from (int)


class Transition(NamedTuple):
    """One step of ``transition``."""

    state: WorldState  # after the step
    reward: float  # ``reward(world, before, state)``
    terminated: bool  # success or failure: ``terminated(world, state)``
    failure: bool  # the robot or object centre left the workspace


class StepResult(NamedTuple):
    """One step of ``world_step``: floats, or arrays of the arguments' broadcast shape."""

    robot_x: Any
    robot_y: Any
    robot_theta: Any
    object_x: Any
    object_y: Any
    mode: Any  # APPROACH, PUSH or REPUSH
    contact: Any  # bodies touching
    success: Any  # object centre inside the goal square
    failure: Any  # robot or object centre outside the workspace
    entered_repush: Any  # push contact was left this step and the episode goes on (counts re-pushes)


NO_NOISE = (1.0, 1.0, 0.0)  # wheel factors and slide ratio of a step without noise


def initial_state(start: Start, params: PhysicsParams) -> WorldState:
    """The state a reset to ``start`` gives: heading wrapped, ``contact_state``, the mode from
    approach (``next_mode``) and ``object_in_goal`` of the start, in one compiled call."""
    (rx, ry, th), (ox, oy), (gx, gy) = start.robot, start.object, start.goal
    th, mode, contact, success = K.initial_one(rx, ry, th, ox, oy, gx, gy, params.kernel_constants)
    return WorldState(rx, ry, th, ox, oy, gx, gy, mode, contact, success, 0)


def sample_start(world: WorldParams, rng: np.random.Generator, fixed: Mapping[str, Any]) -> Start:
    """A start drawn from the scenario with the ``fixed`` parts (checked reset options), itself
    checked by ``check_start``: ValueError naming the reset options when it is not valid."""
    start = world.scenario.sample(rng, fixed, world.physics)
    check_start(start, world.physics, fixed)
    return start


def initial(world: WorldParams, rng: np.random.Generator, fixed: Mapping[str, Any]) -> tuple[Start, WorldState]:
    """``sample_start`` and its state (``initial_state``)."""
    start = sample_start(world, rng, fixed)
    return start, initial_state(start, world.physics)


def transition(
    world: WorldParams, state: WorldState, action: int, noise: tuple[float, float, float] = NO_NOISE
) -> Transition:
    """One step of motion ``action`` (an index of ``world.motions``, checked by the caller) with
    the step's ``noise`` (``draw_noise``): motion with contact, mode, reward and episode end."""
    omega_l, omega_r = world.motion_rows[action]
    s = _transition_one(
        state[0], state[1], state[2], state[3], state[4], state[5], state[6], state[7],
        omega_l * noise[0], omega_r * noise[1], noise[2],
        world.physics.kernel_constants, world.reward.kernel_constants,
    )  # fmt: skip
    after = WorldState(s[0], s[1], s[2], s[3], s[4], state[5], state[6], s[5], s[6], s[7], state[10] + s[9])
    return Transition(after, s[10], s[7] or s[8], s[8])


def terminated(world: WorldParams, state: WorldState) -> Any:
    """The episode-end test: the object in the goal (success) or a body centre outside the
    workspace (failure)."""
    return state.success | _failure(world.physics, state)


def _failure(params: PhysicsParams, state: WorldState) -> Any:
    return outside_workspace(state.robot_x, state.robot_y, params) | outside_workspace(
        state.object_x, state.object_y, params
    )


def reward(world: WorldParams, state: WorldState, next_state: WorldState) -> float:
    """The reward of the step from ``state`` to ``next_state`` (floats; ``RewardParams``)."""
    failure = bool(_failure(world.physics, next_state))
    return K.reward_one(
        state.robot_x, state.robot_y, state.object_x, state.object_y,
        next_state.robot_x, next_state.robot_y, next_state.object_x, next_state.object_y,
        state.goal_x, state.goal_y, bool(next_state.success), failure,
        world.physics.kernel_constants, world.reward.kernel_constants,
    )  # fmt: skip


def next_mode(previous: Any, pushing: Any) -> Any:
    """Fig. 5: push while in push contact; before the first push approach, after it repush."""
    if not any_array(previous, pushing):
        return K.next_mode_one(previous, pushing)
    shape, size = broadcast_shape(previous, pushing)
    out = np.empty((1, size), dtype=np.int64)
    run_loop(K.next_mode_many, (previous, pushing), shape, (), out)
    return out[0].reshape(shape)


def draw_noise(rng: np.random.Generator, noise: NoiseConfig) -> tuple[float, float, float]:
    """(left wheel factor, right wheel factor, slide ratio) for one step, from ``rng`` only.

    Draws three standard normals per step when any noise is on and nothing otherwise.
    """
    if not noise.enabled:
        return NO_NOISE
    z = rng.standard_normal(3)
    return noise_factors(float(z[0]), float(z[1]), float(z[2]), noise)


def noise_factors(z_left: Any, z_right: Any, z_push: Any, noise: NoiseConfig) -> tuple[Any, Any, Any]:
    """(left wheel factor, right wheel factor, slide ratio) from one step's standard normals.

    Floats, or arrays (N,) for N sub-envs. ``tan`` is libm's (compiled) in both cases: numpy's
    rounds differently in about 1 case in 200, and the vector env must match the single env bit
    for bit.
    """
    std = float(noise.push_deflection_std)
    if isinstance(z_push, np.ndarray):
        shape, size = broadcast_shape(z_push)
        out = np.empty((1, size))
        run_loop(K.slide_many, (z_push,), shape, (std,), out)
        slide: Any = out[0].reshape(shape)
    else:
        slide = K.slide_one(z_push, std)
    return 1.0 + noise.wheel_slip_std * z_left, 1.0 + noise.wheel_slip_std * z_right, slide


def world_step(
    robot_x: Any,
    robot_y: Any,
    robot_theta: Any,
    object_x: Any,
    object_y: Any,
    goal_x: Any,
    goal_y: Any,
    mode: Any,
    omega_l: Any,
    omega_r: Any,
    params: PhysicsParams,
    slide_ratio: Any = 0.0,
) -> StepResult:
    """One step of the world without the reward: motion with contact (``step_bodies``), then
    ``contact_state``, ``next_mode``, ``object_in_goal`` and ``outside_workspace`` of the new
    state, composed in one compiled kernel (``transition``'s). Floats or arrays."""
    args = (robot_x, robot_y, robot_theta, object_x, object_y, goal_x, goal_y, mode, omega_l, omega_r, slide_ratio)
    if not any_array(*args):  # floats: one compiled call
        return StepResult._make(K.world_one(*args, params.kernel_constants))
    shape, size = broadcast_shape(*args)
    state = np.empty((5, size))
    modes = np.empty((1, size), dtype=np.int64)
    flags = np.empty((4, size), dtype=np.bool_)
    run_loop(K.world_many, args, shape, (params.kernel_constants,), state, modes, flags)
    s, f = [row.reshape(shape) for row in state], [row.reshape(shape) for row in flags]
    return StepResult(s[0], s[1], s[2], s[3], s[4], modes[0].reshape(shape), f[0], f[1], f[2], f[3])
