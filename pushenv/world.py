"""The world's transition as pure functions, shared by the single env and the vector env.

``world_step`` composes the physics (``pushenv.physics``) with the noise of SPEC §1, the mode
machine of the paper's Fig. 5 and the episode-end tests. It takes floats or arrays of shape (N,)
like the physics does, so that ``PushEnv`` and ``PushVectorEnv`` run one implementation. Like the
physics it is one compiled scalar kernel (``pushenv.physics._world_one``, built from the physics'
kernels and kept in that file so that one cache stamp covers them all), called directly on floats
(one compiled call per env step) and by a compiled loop on arrays.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from pushenv.physics import (
    _F,
    _I,
    _INP,
    PhysicsParams,
    _initial_one,
    _jit,
    _next_mode_many,
    _next_mode_one,
    _nt,
    _world_many,
    _world_one,
    any_array,
    broadcast_shape,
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


def next_mode(previous: Any, pushing: Any) -> Any:
    """Fig. 5: push while in push contact; before the first push approach, after it repush."""
    if not any_array(previous, pushing):
        return _next_mode_one(previous, pushing)
    shape, size = broadcast_shape(previous, pushing)
    out = np.empty((1, size), dtype=np.int64)
    run_loop(_next_mode_many, (previous, pushing), shape, (), out)
    return out[0].reshape(shape)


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


def initial_state(start: Start, params: PhysicsParams) -> InitialState:
    """The state a reset to ``start`` gives: heading wrapped, mode, contact and success flags.

    ``contact_state``, ``next_mode`` from approach and ``object_in_goal`` of the start, in one
    compiled call.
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


@_jit(_F(_F, _F))
def _slide_one(z_push: float, push_deflection_std: float) -> float:
    """The slide ratio tan(deflection) of one step, the deflection clipped to +-MAX_DEFLECTION.

    A kernel of this file (it calls no kernel of another file, so its cache cannot go stale).
    """
    deflection = push_deflection_std * z_push
    if deflection < -MAX_DEFLECTION:
        deflection = -MAX_DEFLECTION
    elif deflection > MAX_DEFLECTION:
        deflection = MAX_DEFLECTION
    return math.tan(deflection)


@_jit(_nt.void(_INP, _I, _I, _F, _F[:, ::1]))
def _slide_many(inp: Any, start: int, count: int, push_deflection_std: float, out: Any) -> None:
    for i in range(count):
        out[0, start + i] = _slide_one(inp[0, i], push_deflection_std)


def noise_factors(z_left: Any, z_right: Any, z_push: Any, noise: NoiseConfig) -> tuple[Any, Any, Any]:
    """(left wheel factor, right wheel factor, slide ratio) from one step's standard normals.

    Floats, or arrays (N,) for N sub-envs. ``tan`` is libm's (compiled, ``_slide_one``) in both
    cases: numpy's rounds differently in about 1 case in 200, and the vector env must match the
    single env bit for bit.
    """
    std = float(noise.push_deflection_std)
    if isinstance(z_push, np.ndarray):
        shape, size = broadcast_shape(z_push)
        out = np.empty((1, size))
        run_loop(_slide_many, (z_push,), shape, (std,), out)
        slide: Any = out[0].reshape(shape)
    else:
        slide = _slide_one(z_push, std)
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
    """One step of the world: motion with contact (``step_bodies``), then mode and episode-end flags.

    The flags are ``contact_state``, ``next_mode``, ``object_in_goal`` and ``outside_workspace``
    of the new state, composed in one compiled kernel.
    """
    args = (robot_x, robot_y, robot_theta, object_x, object_y, goal_x, goal_y, mode, omega_l, omega_r, slide_ratio)
    if not any_array(*args):  # floats: the single env's step, one compiled call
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
