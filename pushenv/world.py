"""The world's transition as pure functions, shared by the single env and the vector env.

``world_step`` composes the physics (``pushenv.physics``) with the noise of SPEC §1, the mode
machine of the paper's Fig. 5 and the episode-end tests. It takes floats or arrays of shape (N,)
like the physics does, so that ``PushEnv`` and ``PushVectorEnv`` run one implementation. Like the
physics it is one compiled scalar kernel (``_world_one``, built from the physics' kernels), called
directly on floats (one compiled call per env step) and by a compiled loop on arrays.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from pushenv.observation import APPROACH, PUSH, REPUSH
from pushenv.physics import (
    _B,
    _F,
    _I,
    _INP,
    _KT,
    PhysicsParams,
    _contact_one,
    _in_goal_one,
    _jit,
    _nt,
    _outside_one,
    _step_one,
    _wrap_one,
    any_array,
    broadcast_shape,
    contact_state,
    run_loop,
)
from pushenv.scenarios import NoiseConfig, Start

MAX_DEFLECTION = math.pi / 3  # push deflections are clipped to +-60 deg so tan() stays finite [rad]


class StepResult(NamedTuple):
    robot_x: Any
    robot_y: Any
    robot_theta: Any
    object_x: Any
    object_y: Any
    mode: Any  # APPROACH, PUSH or REPUSH
    contact: Any  # bodies touching
    success: Any  # object centre inside the goal square
    failure: Any  # robot or object centre outside the workspace
    entered_repush: Any  # contact mode was left this step (counts re-pushes)


@_jit(_I(_I, _B))
def _next_mode_one(previous: int, pushing: bool) -> int:
    """``next_mode`` of one world (see there)."""
    if pushing:
        return PUSH
    return APPROACH if previous == APPROACH else REPUSH


@_jit(_nt.void(_INP, _I, _I, _I[:, ::1]))
def _next_mode_many(inp: Any, start: int, count: int, out: Any) -> None:
    for i in range(count):
        out[0, start + i] = _next_mode_one(int(inp[0, i]), inp[1, i] != 0.0)


def next_mode(previous: Any, pushing: Any) -> Any:
    """Fig. 5: push while in push contact; before the first push approach, after it repush."""
    if not any_array(previous, pushing):
        return _next_mode_one(previous, pushing)
    shape, size = broadcast_shape(previous, pushing)
    out = np.empty((1, size), dtype=np.int64)
    run_loop(_next_mode_many, (previous, pushing), shape, (), out)
    return out[0].reshape(shape)


def initial_mode(
    robot_x: Any, robot_y: Any, robot_theta: Any, object_x: Any, object_y: Any, params: PhysicsParams
) -> Any:
    """Mode at reset: push if the object already sits in push contact, approach otherwise."""
    _, pushing = contact_state(robot_x, robot_y, robot_theta, object_x, object_y, params)
    return next_mode(APPROACH if not isinstance(pushing, np.ndarray) else np.full(pushing.shape, APPROACH), pushing)


class InitialState(NamedTuple):
    """The world at the start of an episode, as floats [mm, rad] and flags."""

    robot_x: float
    robot_y: float
    robot_theta: float  # wrapped to [-pi, pi)
    object_x: float
    object_y: float
    goal_x: float
    goal_y: float
    mode: int
    contact: bool
    success: bool


@_jit(_nt.Tuple((_F, _I, _B, _B))(_F, _F, _F, _F, _F, _F, _F, _KT))
def _initial_one(
    robot_x: float,
    robot_y: float,
    robot_theta: float,
    object_x: float,
    object_y: float,
    goal_x: float,
    goal_y: float,
    k: Any,
) -> tuple[float, int, bool, bool]:
    """``initial_state``'s (wrapped heading, mode, contact, success) in one compiled call."""
    th = _wrap_one(robot_theta)
    contact, pushing = _contact_one(robot_x, robot_y, th, object_x, object_y, *k)
    mode = _next_mode_one(APPROACH, pushing)  # initial_mode
    return th, mode, contact, _in_goal_one(object_x, object_y, goal_x, goal_y, k[8])


def initial_state(start: Start, params: PhysicsParams) -> InitialState:
    """The state a reset to ``start`` gives: heading wrapped, mode, contact and success flags.

    ``contact_state``, ``initial_mode`` and ``object_in_goal`` of the start, in one compiled call.
    """
    (rx, ry, th), (ox, oy), (gx, gy) = start.robot, start.object, start.goal
    th, mode, contact, success = _initial_one(rx, ry, th, ox, oy, gx, gy, params.kernel_constants)
    return InitialState(rx, ry, th, ox, oy, gx, gy, mode, contact, success)


def draw_noise(rng: np.random.Generator, noise: NoiseConfig) -> tuple[float, float, float]:
    """(left wheel factor, right wheel factor, slide ratio) for one step, from ``rng`` only.

    Draws three standard normals per step when any noise is on and nothing otherwise.
    """
    if not noise.enabled:
        return 1.0, 1.0, 0.0
    z = rng.standard_normal(3)
    return noise_factors(float(z[0]), float(z[1]), float(z[2]), noise)


def noise_factors(z_left: Any, z_right: Any, z_push: Any, noise: NoiseConfig) -> tuple[Any, Any, Any]:
    """(left wheel factor, right wheel factor, slide ratio) from one step's standard normals.

    Floats, or arrays (N,) for N sub-envs. ``tan`` is libm's in both cases: numpy's rounds
    differently in about 1 case in 200, and the vector env must match the single env bit for bit.
    """
    if isinstance(z_push, np.ndarray):
        deflection = np.clip(noise.push_deflection_std * z_push, -MAX_DEFLECTION, MAX_DEFLECTION)
        slide: Any = np.array([math.tan(d) for d in deflection.tolist()], dtype=np.float64)
    else:
        slide = math.tan(min(max(noise.push_deflection_std * z_push, -MAX_DEFLECTION), MAX_DEFLECTION))
    return 1.0 + noise.wheel_slip_std * z_left, 1.0 + noise.wheel_slip_std * z_right, slide


_WORLD_OUT = _nt.Tuple((_F, _F, _F, _F, _F, _I, _B, _B, _B, _B))


@_jit(_WORLD_OUT(_F, _F, _F, _F, _F, _F, _F, _I, _F, _F, _F, _KT))
def _world_one(
    robot_x: float,
    robot_y: float,
    robot_theta: float,
    object_x: float,
    object_y: float,
    goal_x: float,
    goal_y: float,
    mode: int,
    omega_l: float,
    omega_r: float,
    slide_ratio: float,
    k: Any,
) -> tuple[float, float, float, float, float, int, bool, bool, bool, bool]:
    """``world_step`` of one world (see there), the fields of ``StepResult`` in order."""
    rx, ry, th, ox, oy = _step_one(robot_x, robot_y, robot_theta, object_x, object_y, omega_l, omega_r, slide_ratio, *k)
    contact, pushing = _contact_one(rx, ry, th, ox, oy, *k)
    new_mode = _next_mode_one(mode, pushing)
    success = _in_goal_one(ox, oy, goal_x, goal_y, k[8])
    failure = _outside_one(rx, ry, k[9]) or _outside_one(ox, oy, k[9])
    entered = new_mode == REPUSH and mode == PUSH
    return rx, ry, th, ox, oy, new_mode, contact, success, failure, entered


@_jit(_nt.void(_INP, _I, _I, _KT, _F[:, ::1], _I[:, ::1], _B[:, ::1]))
def _world_many(inp: Any, start: int, count: int, k: Any, state: Any, mode: Any, flags: Any) -> None:
    for i in range(count):
        j = start + i
        r = _world_one(
            inp[0, i], inp[1, i], inp[2, i], inp[3, i], inp[4, i], inp[5, i], inp[6, i],
            int(inp[7, i]), inp[8, i], inp[9, i], inp[10, i], k,
        )  # fmt: skip
        state[0, j], state[1, j], state[2, j], state[3, j], state[4, j] = r[0], r[1], r[2], r[3], r[4]
        mode[0, j] = r[5]
        flags[0, j], flags[1, j], flags[2, j], flags[3, j] = r[6], r[7], r[8], r[9]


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
    """One step of the world: motion with contact (``step_bodies``), then mode and episode-end flags.

    The flags are ``contact_state``, ``next_mode``, ``object_in_goal`` and ``outside_workspace``
    of the new state, composed in one compiled kernel.
    """
    args = (robot_x, robot_y, robot_theta, object_x, object_y, goal_x, goal_y, mode, omega_l, omega_r, slide_ratio)
    if not any_array(*args):
        return StepResult._make(_world_one(*args, params.kernel_constants))
    shape, size = broadcast_shape(*args)
    state = np.empty((5, size))
    modes = np.empty((1, size), dtype=np.int64)
    flags = np.empty((4, size), dtype=np.bool_)
    run_loop(_world_many, args, shape, (params.kernel_constants,), state, modes, flags)
    s, f = [row.reshape(shape) for row in state], [row.reshape(shape) for row in flags]
    return StepResult(s[0], s[1], s[2], s[3], s[4], modes[0].reshape(shape), f[0], f[1], f[2], f[3])


def potential(
    robot_x: Any, robot_y: Any, object_x: Any, object_y: Any, goal_x: Any, goal_y: Any, params: PhysicsParams
) -> Any:
    """Shaping potential [mm]: minus (robot-object gap + object-goal distance).

    Squares are written ``d * d``: a float's ``** 2`` goes through libm's ``pow``, which rounds
    differently from numpy's array ``** 2`` in about 1 case in 1000, so the vector env's rewards
    would not be bit-identical to the single env's.
    """
    sqrt = np.sqrt if isinstance(robot_x, np.ndarray) else math.sqrt
    rox, roy = object_x - robot_x, object_y - robot_y
    ogx, ogy = goal_x - object_x, goal_y - object_y
    gap = sqrt(rox * rox + roy * roy) - params.contact_distance
    to_goal = sqrt(ogx * ogx + ogy * ogy)
    return -(gap + to_goal)
