"""The public physics of pushenv: differential-drive kinematics and contact (docs/model.md).

Every function here is pure and works on Python floats (the single env's fast path) and on
numpy arrays of any broadcastable shapes (the vector env and the planners' models). Each
operation is ONE scalar kernel of ``pushenv._kernels`` (compiled by numba, IEEE arithmetic: no
fastmath, so no reordering and no FMA contraction): floats call it directly, arrays call a
compiled loop that applies the same kernel to every element, so a float state and the same state
inside an array step to bit-identical results (``tests/test_physics.py`` checks this).
``atan2`` and ``hypot`` are avoided on purpose (libm's and numpy's round differently); ``sin``,
``cos`` and ``sqrt`` are libm's, as Python's ``math``.

Units: millimetres, seconds, radians.

Kinematics (the standard form; the paper's eq. 1 writes 1/R and eq. 4 drops R/L, typos that
docs/model.md notes)::

    v         = R (omega_r + omega_l) / 2        [mm/s]
    theta_dot = R (omega_r - omega_l) / L        [rad/s]

integrated exactly over a step of constant wheel speeds (a circular arc, a straight line or a
turn in place).

Contact (paper appendix, eqs. 10-11): whenever the robot disk overlaps the object disk by
``d = (r_robot + r_object) - |p_o - p_r| > 0`` the object centre moves by ``d`` along the line
from the robot centre to the object centre; the robot is never moved by the object. The rule is
applied after each of ``n`` equal substeps of the robot's exact motion, with ``n`` chosen so that
the robot centre travels at most ``max_substep_travel`` per substep, and at most
``PhysicsParams.max_substeps`` (a bound no motion reaches with parameters in their ranges). Only
the robot centre's path matters (the robot is a disk), so a turn in place never moves the
object, and a step whose start is farther than its travel from contact is integrated in one
piece.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from pushenv import _kernels as K
from pushenv._arrays import LOOP_CHUNK, any_array, on_arrays
from pushenv.params import PhysicsParams

__all__ = [
    "LOOP_CHUNK",
    "PhysicsParams",
    "contact_state",
    "integrate_arc",
    "object_in_goal",
    "outside_workspace",
    "relative_angle",
    "resolve_contact",
    "step_bodies",
    "wrap_angle",
]


def wrap_angle(angle: Any) -> Any:
    """Wrap an angle [rad] into [-pi, pi); an angle already in range is returned unchanged.

    The modulo alone perturbs in-range angles by rounding and can round to +pi (for an angle
    just below -pi, ``(a + pi) % 2pi`` rounds up to 2pi), so in-range angles skip it and that one
    value is folded back explicitly.
    """
    if not isinstance(angle, np.ndarray):
        return K.wrap_one(angle)
    return on_arrays(K.wrap_many, (angle,), 1, np.float64, ())[0]


def integrate_arc(
    x: Any, y: Any, theta: Any, omega_l: Any, omega_r: Any, duration: Any, params: PhysicsParams
) -> tuple[Any, Any, Any]:
    """Exact pose after ``duration`` [s] at constant wheel speeds [rad/s]; theta is wrapped."""
    k = params.kernel_constants
    if not any_array(x, y, theta, omega_l, omega_r, duration):
        return K.arc_one(x, y, theta, omega_l, omega_r, duration, k)
    return on_arrays(K.arc_many, (x, y, theta, omega_l, omega_r, duration), 3, np.float64, (k,))


def resolve_contact(
    robot_x: Any,
    robot_y: Any,
    object_x: Any,
    object_y: Any,
    params: PhysicsParams,
    slide_ratio: Any = 0.0,
) -> tuple[Any, Any]:
    """Apply the appendix rule once: push an overlapped object out along the line of centres.

    ``slide_ratio`` = tan(deflection) adds a tangential displacement ``slide_ratio * d`` (to the
    left of the line of centres), as friction at the contact would; with it the object ends
    at least touching, never overlapping.
    """
    reach = float(params.contact_distance)
    if not any_array(robot_x, robot_y, object_x, object_y, slide_ratio):
        return K.resolve_one(robot_x, robot_y, object_x, object_y, slide_ratio, reach)
    values = (robot_x, robot_y, object_x, object_y, slide_ratio)
    return on_arrays(K.resolve_many, values, 2, np.float64, (params.kernel_constants,))


def step_bodies(
    robot_x: Any,
    robot_y: Any,
    robot_theta: Any,
    object_x: Any,
    object_y: Any,
    omega_l: Any,
    omega_r: Any,
    params: PhysicsParams,
    slide_ratio: Any = 0.0,
) -> tuple[Any, Any, Any, Any, Any]:
    """Advance robot and object by one step of ``params.dt`` at constant wheel speeds.

    Returns ``(robot_x, robot_y, robot_theta, object_x, object_y)``; theta wrapped to [-pi, pi).
    The robot follows its exact arc in ``n`` substeps and the contact rule is applied after
    each, with ``n = 1`` when the object is out of reach during the step. For arrays each
    element uses its own ``n``, so it gets exactly what it would get alone.
    """
    k = params.kernel_constants
    args = (robot_x, robot_y, robot_theta, object_x, object_y, omega_l, omega_r, slide_ratio)
    if not any_array(*args):
        return K.step_one(*args, k)
    return on_arrays(K.step_many, args, 5, np.float64, (k,))


def contact_state(
    robot_x: Any, robot_y: Any, robot_theta: Any, object_x: Any, object_y: Any, params: PhysicsParams
) -> tuple[Any, Any]:
    """``(contact, pushing)``: bodies touching, and touching with |phi| <= push_half_angle.

    phi is the object's direction seen from the robot centre relative to the heading
    (the paper's phi of Fig. 4); compared through its cosine, so no atan2 is needed.
    """
    k = params.kernel_constants
    if not any_array(robot_x, robot_y, robot_theta, object_x, object_y):
        return K.contact_one(robot_x, robot_y, robot_theta, object_x, object_y, k)
    values = (robot_x, robot_y, robot_theta, object_x, object_y)
    return on_arrays(K.contact_many, values, 2, np.bool_, (k,))


def object_in_goal(object_x: Any, object_y: Any, goal_x: Any, goal_y: Any, params: PhysicsParams) -> Any:
    """Success test: the object centre inside the goal square (boundary included)."""
    half = 0.5 * params.goal_size
    if not any_array(object_x, object_y, goal_x, goal_y):
        return K.in_goal_one(object_x, object_y, goal_x, goal_y, half)
    return on_arrays(K.in_goal_many, (object_x, object_y, goal_x, goal_y), 1, np.bool_, (params.kernel_constants,))[0]


def outside_workspace(x: Any, y: Any, params: PhysicsParams) -> Any:
    """Failure test for a body centre: outside [0, workspace_size]^2."""
    size = float(params.workspace_size)
    if not any_array(x, y):
        return K.outside_one(x, y, size)
    return on_arrays(K.outside_many, (x, y), 1, np.bool_, (params.kernel_constants,))[0]


def relative_angle(robot_x: Any, robot_y: Any, robot_theta: Any, object_x: Any, object_y: Any) -> Any:
    """phi [rad], the object's bearing from the robot centre relative to the heading, in [-pi, pi).

    For reporting and for the planners' grids; not used inside the step (it needs atan2).
    """
    bearing = np.arctan2(np.asarray(object_y) - robot_y, np.asarray(object_x) - robot_x)
    return wrap_angle(bearing - robot_theta)
