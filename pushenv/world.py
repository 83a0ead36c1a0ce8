"""The world's transition as pure functions, shared by the single env and the vector env.

``world_step`` composes the physics (``pushenv.physics``) with the noise of SPEC §1, the mode
machine of the paper's Fig. 5 and the episode-end tests. It takes floats or arrays of shape (N,)
like the physics does, so that ``PushEnv`` and ``PushVectorEnv`` run one implementation.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from pushenv.observation import APPROACH, PUSH, REPUSH
from pushenv.physics import (
    PhysicsParams,
    contact_state,
    object_in_goal,
    outside_workspace,
    step_bodies,
    wrap_angle,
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
    if isinstance(pushing, np.ndarray):
        return np.where(pushing, PUSH, np.where(previous == APPROACH, APPROACH, REPUSH))
    if pushing:
        return PUSH
    return APPROACH if previous == APPROACH else REPUSH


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


def initial_state(start: Start, params: PhysicsParams) -> InitialState:
    """The state a reset to ``start`` gives: heading wrapped, mode, contact and success flags."""
    (rx, ry, th), (ox, oy), (gx, gy) = start.robot, start.object, start.goal
    th = float(wrap_angle(float(th)))
    contact, _ = contact_state(rx, ry, th, ox, oy, params)
    success = object_in_goal(ox, oy, gx, gy, params)
    mode = initial_mode(rx, ry, th, ox, oy, params)
    return InitialState(rx, ry, th, ox, oy, gx, gy, int(mode), bool(contact), bool(success))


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
    """One step of the world: motion with contact, then mode and episode-end flags."""
    rx, ry, th, ox, oy = step_bodies(
        robot_x, robot_y, robot_theta, object_x, object_y, omega_l, omega_r, params, slide_ratio
    )
    contact, pushing = contact_state(rx, ry, th, ox, oy, params)
    new_mode = next_mode(mode, pushing)
    success = object_in_goal(ox, oy, goal_x, goal_y, params)
    failure = outside_workspace(rx, ry, params) | outside_workspace(ox, oy, params)
    entered = (new_mode == REPUSH) & (mode == PUSH)
    return StepResult(rx, ry, th, ox, oy, new_mode, contact, success, failure, entered)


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
