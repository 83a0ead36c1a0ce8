"""The one implementation of pushenv's physics: differential-drive kinematics and contact.

Every function here is pure and works unchanged on Python floats (the single env's fast path)
and on numpy arrays of any common shape (the vector env and the planners' models). The math
backend is picked from the argument types and both backends perform the same IEEE operations in
the same order, so a float state and the same state inside an array step to bit-identical
results (``tests/test_physics.py`` checks this). ``atan2`` and ``hypot`` are avoided on purpose:
numpy's vectorized versions round differently from libm's.

Units: millimetres, seconds, radians.

Kinematics (the standard form; the paper's eq. 1 writes 1/R and eq. 4 drops R/L, see SPEC §1)::

    v         = R (omega_r + omega_l) / 2        [mm/s]
    theta_dot = R (omega_r - omega_l) / L        [rad/s]

integrated exactly over a step of constant wheel speeds (a circular arc, a straight line or a
turn in place).

Contact (paper appendix, eqs. 10-11): whenever the robot disk overlaps the object disk by
``d = (r_robot + r_object) - |p_o - p_r| > 0`` the object centre moves by ``d`` along the line
from the robot centre to the object centre; the robot is never moved by the object. The rule is
applied after each of ``n`` equal substeps of the robot's exact motion, with ``n`` chosen so that
the robot centre travels at most ``max_substep_travel`` per substep. Only the robot centre's
path matters (the robot is a disk), so a turn in place never moves the object, and a step whose
start is farther than its travel from contact is integrated in one piece.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = [
    "PhysicsParams",
    "wrap_angle",
    "integrate_arc",
    "resolve_contact",
    "step_bodies",
    "contact_state",
    "object_in_goal",
    "outside_workspace",
]


@dataclass(frozen=True)
class PhysicsParams:
    """Physical constants of the world (paper §5.1), validated on creation."""

    wheel_radius: float = 20.0  # R [mm]
    axle_length: float = 50.0  # L, distance between the wheels [mm]
    robot_radius: float = 25.0  # robot body disk, centred on the axle midpoint [mm]
    object_radius: float = 15.0  # pushed disk [mm]
    workspace_size: float = 250.0  # the workspace is [0, size] x [0, size] [mm]
    goal_size: float = 20.0  # side of the goal square (R_g of the paper) [mm]
    dt: float = 1.0  # duration of one env step [s]
    max_substep_travel: float = 0.5  # robot-centre travel per contact substep [mm]
    contact_tolerance: float = 1e-6  # gap below which the bodies count as touching [mm]
    push_half_angle: float = math.radians(30.0)  # |phi| limit of the push mode (Table 1) [rad]

    def __post_init__(self) -> None:
        for name in (
            "wheel_radius",
            "axle_length",
            "robot_radius",
            "object_radius",
            "workspace_size",
            "goal_size",
            "dt",
            "max_substep_travel",
        ):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"PhysicsParams.{name} must be a finite positive number, got {value!r}")
        for name in ("contact_tolerance", "push_half_angle"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value)):
                raise ValueError(f"PhysicsParams.{name} must be a finite number, got {value!r}")
        if not (0 <= self.contact_tolerance < self.object_radius):
            raise ValueError(f"PhysicsParams.contact_tolerance out of range: {self.contact_tolerance!r}")
        if not (0 < self.push_half_angle <= math.pi):
            raise ValueError(f"PhysicsParams.push_half_angle must be in (0, pi], got {self.push_half_angle!r}")

    @property
    def contact_distance(self) -> float:
        """Centre distance at which robot and object touch [mm]."""
        return self.robot_radius + self.object_radius

    def as_dict(self) -> dict[str, float]:
        """The constants by name (``env.unwrapped.params`` of SPEC §4 exposes this object)."""
        return {k: float(getattr(self, k)) for k in self.__dataclass_fields__}


class _ScalarOps:
    """Math on Python floats."""

    sin = staticmethod(math.sin)
    cos = staticmethod(math.cos)
    sqrt = staticmethod(math.sqrt)

    @staticmethod
    def where(cond: Any, a: Any, b: Any) -> Any:
        return a if cond else b

    @staticmethod
    def maximum(a: float, b: float) -> float:
        return a if a > b else b

    @staticmethod
    def ceil_int(a: float) -> int:
        return math.ceil(a)


class _ArrayOps:
    """The same math on numpy arrays, operation for operation."""

    sin = staticmethod(np.sin)
    cos = staticmethod(np.cos)
    sqrt = staticmethod(np.sqrt)
    where = staticmethod(np.where)
    maximum = staticmethod(np.maximum)

    @staticmethod
    def ceil_int(a: Any) -> Any:
        return np.ceil(a).astype(np.int64)


# Up to this many array elements needing contact substeps run them on floats: below it the
# per-call cost of numpy on tiny arrays exceeds the float loop (scripts/bench.py, N = 8 vs 256).
SCALAR_SUBSTEP_ELEMENTS = 4


def _ops(*values: Any) -> Any:
    """The backend for these arguments: arrays if any is an array, floats otherwise."""
    for v in values:
        if isinstance(v, np.ndarray):
            return _ArrayOps
    return _ScalarOps


def wrap_angle(angle: Any) -> Any:
    """Wrap an angle [rad] into [-pi, pi); an angle already in range is returned unchanged.

    The modulo alone perturbs in-range angles by rounding and can round to +pi (for an angle
    just below -pi, ``(a + pi) % 2pi`` rounds up to 2pi), so in-range angles skip it and that one
    value is folded back explicitly. Same operations for floats and arrays.
    """
    if isinstance(angle, np.ndarray):
        wrapped = (angle + math.pi) % (2.0 * math.pi) - math.pi
        wrapped = np.where(wrapped >= math.pi, wrapped - 2.0 * math.pi, wrapped)
        return np.where((angle >= -math.pi) & (angle < math.pi), angle, wrapped)
    if -math.pi <= angle < math.pi:
        return angle
    wrapped = (angle + math.pi) % (2.0 * math.pi) - math.pi
    return wrapped - 2.0 * math.pi if wrapped >= math.pi else wrapped


def _sinc(ops: Any, u: Any) -> Any:
    """sin(u) / u with sinc(0) = 1, by the same operations for floats and arrays."""
    if ops is _ScalarOps:
        return math.sin(u) / u if u != 0.0 else 1.0
    nonzero = u != 0.0
    safe = np.where(nonzero, u, 1.0)
    return np.where(nonzero, np.sin(safe) / safe, 1.0)


def _arc_terms(ops: Any, v: Any, w: Any, t: Any) -> tuple[Any, Any, Any]:
    """(half turn [rad], chord [mm], turn [rad]) of an arc of duration ``t``: the pose-free part."""
    half = 0.5 * w * t
    return half, v * t * _sinc(ops, half), w * t


def _advance(ops: Any, x: Any, y: Any, theta: Any, half: Any, chord: Any, turn: Any) -> tuple[Any, Any, Any]:
    """The pose after an arc of terms ``_arc_terms`` (the chord leaves at the mid heading)."""
    mid = theta + half
    return x + chord * ops.cos(mid), y + chord * ops.sin(mid), theta + turn


def _arc(ops: Any, x: Any, y: Any, theta: Any, v: Any, w: Any, t: Any) -> tuple[Any, Any, Any]:
    return _advance(ops, x, y, theta, *_arc_terms(ops, v, w, t))


def integrate_arc(
    x: Any, y: Any, theta: Any, omega_l: Any, omega_r: Any, duration: Any, params: PhysicsParams
) -> tuple[Any, Any, Any]:
    """Exact pose after ``duration`` [s] at constant wheel speeds [rad/s]; theta is wrapped."""
    ops = _ops(x, y, theta, omega_l, omega_r, duration)
    v = params.wheel_radius * (omega_r + omega_l) * 0.5
    w = params.wheel_radius * (omega_r - omega_l) / params.axle_length
    x1, y1, th1 = _arc(ops, x, y, theta, v, w, duration)
    return x1, y1, wrap_angle(th1)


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
    ops = _ops(robot_x, robot_y, object_x, object_y, slide_ratio)
    return _resolve(ops, robot_x, robot_y, object_x, object_y, params.contact_distance, slide_ratio)


def _resolve(
    ops: Any, robot_x: Any, robot_y: Any, object_x: Any, object_y: Any, contact_distance: float, slide_ratio: Any
) -> tuple[Any, Any]:
    """``resolve_contact`` with its backend and constant resolved (the substep loops call this)."""
    dx = object_x - robot_x
    dy = object_y - robot_y
    dist = ops.sqrt(dx * dx + dy * dy)
    dist = ops.maximum(dist, 1e-12)
    depth = ops.maximum(contact_distance - dist, 0.0)
    nx = dx / dist
    ny = dy / dist
    return (
        object_x + depth * (nx - slide_ratio * ny),
        object_y + depth * (ny + slide_ratio * nx),
    )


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
    ops = _ops(robot_x, robot_y, robot_theta, object_x, object_y, omega_l, omega_r, slide_ratio)
    dt = params.dt
    v = params.wheel_radius * (omega_r + omega_l) * 0.5
    w = params.wheel_radius * (omega_r - omega_l) / params.axle_length
    travel = ops.sqrt(v * v) * dt  # |v| dt: path length of the robot centre [mm]
    dx = object_x - robot_x
    dy = object_y - robot_y
    gap = ops.sqrt(dx * dx + dy * dy) - params.contact_distance
    reachable = gap < travel + params.contact_tolerance
    n = ops.where(reachable, ops.maximum(ops.ceil_int(travel / params.max_substep_travel), 1), 1)
    h = dt / n
    x, y, th, ox, oy = robot_x, robot_y, robot_theta, object_x, object_y
    if ops is _ScalarOps:
        half, chord, turn = _arc_terms(ops, v, w, h)  # the same for every substep
        reach = params.contact_distance
        for _ in range(n):
            x, y, th = _advance(ops, x, y, th, half, chord, turn)
            ox, oy = _resolve(ops, x, y, ox, oy, reach, slide_ratio)
    else:
        x, y, th, ox, oy = _substeps_on_arrays(x, y, th, ox, oy, v, w, h, n, params, slide_ratio)
    return x, y, wrap_angle(th), ox, oy


def _substeps_on_arrays(
    x: Any, y: Any, th: Any, ox: Any, oy: Any, v: Any, w: Any, h: Any, n: Any, params: PhysicsParams, slide_ratio: Any
) -> tuple[Any, Any, Any, Any, Any]:
    """``step_bodies``' substep loop on arrays: element i takes its own ``n[i]`` substeps of ``h[i]``.

    Each element goes through the scalar loop's operations in the same order (bit-identical),
    organised for speed: the first substep runs on every element, the further ones only on the
    elements with ``n > 1`` (gathered, usually few: those within reach of the object), on floats
    when they are very few, and finished elements are masked out only once the first is done.
    """
    # Broadcast to one shape so that per-element gathering and masking are well defined.
    x, y, th, ox, oy, v, w, h, slide = np.broadcast_arrays(
        *(np.asarray(a, dtype=float) for a in (x, y, th, ox, oy, v, w, h, slide_ratio))
    )
    shape = x.shape
    if x.size == 0:
        return x, y, th, ox, oy
    # Work on 1-d arrays (so 0-d and N-d inputs gather alike); results take the input shape.
    x, y, th, ox, oy, v, w, h, slide = (a.reshape(-1) for a in (x, y, th, ox, oy, v, w, h, slide))
    n = np.broadcast_to(n, shape).reshape(-1)
    x, y, th, ox, oy = _flat_substeps(x, y, th, ox, oy, v, w, h, n, params, slide)
    return x.reshape(shape), y.reshape(shape), th.reshape(shape), ox.reshape(shape), oy.reshape(shape)


def _flat_substeps(
    x: np.ndarray,
    y: np.ndarray,
    th: np.ndarray,
    ox: np.ndarray,
    oy: np.ndarray,
    v: np.ndarray,
    w: np.ndarray,
    h: np.ndarray,
    n: np.ndarray,
    params: PhysicsParams,
    slide: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``_substeps_on_arrays`` on 1-d arrays of one length."""
    half, chord, turn = _arc_terms(_ArrayOps, v, w, h)
    x, y, th = _advance(_ArrayOps, x, y, th, half, chord, turn)
    ox, oy = resolve_contact(x, y, ox, oy, params, slide)
    more = np.flatnonzero(n > 1)
    if more.size == 0:
        return x, y, th, ox, oy
    n_more, s = n[more], slide[more]
    half, chord, turn = half[more], chord[more], turn[more]
    mx, my, mth, mox, moy = x[more], y[more], th[more], ox[more], oy[more]
    if n_more.size <= SCALAR_SUBSTEP_ELEMENTS:  # a few elements: the float loop is faster
        for j in range(n_more.size):
            xj, yj, thj, oxj, oyj = float(mx[j]), float(my[j]), float(mth[j]), float(mox[j]), float(moy[j])
            terms, sj = (float(half[j]), float(chord[j]), float(turn[j])), float(s[j])
            for _ in range(1, int(n_more[j])):
                xj, yj, thj = _advance(_ScalarOps, xj, yj, thj, *terms)
                oxj, oyj = _resolve(_ScalarOps, xj, yj, oxj, oyj, params.contact_distance, sj)
            mx[j], my[j], mth[j], mox[j], moy[j] = xj, yj, thj, oxj, oyj
        x[more], y[more], th[more], ox[more], oy[more] = mx, my, mth, mox, moy
        return x, y, th, ox, oy
    n_min, n_max = int(n_more.min()), int(n_more.max())
    for k in range(1, n_max):
        x1, y1, th1 = _advance(_ArrayOps, mx, my, mth, half, chord, turn)
        ox1, oy1 = _resolve(_ArrayOps, x1, y1, mox, moy, params.contact_distance, s)
        if k < n_min:  # every gathered element is still moving
            mx, my, mth, mox, moy = x1, y1, th1, ox1, oy1
        else:
            active = k < n_more
            mx, my, mth = np.where(active, x1, mx), np.where(active, y1, my), np.where(active, th1, mth)
            mox, moy = np.where(active, ox1, mox), np.where(active, oy1, moy)
    x[more], y[more], th[more], ox[more], oy[more] = mx, my, mth, mox, moy
    return x, y, th, ox, oy


def contact_state(
    robot_x: Any, robot_y: Any, robot_theta: Any, object_x: Any, object_y: Any, params: PhysicsParams
) -> tuple[Any, Any]:
    """``(contact, pushing)``: bodies touching, and touching with |phi| <= push_half_angle.

    phi is the object's direction seen from the robot centre relative to the heading
    (the paper's phi of Fig. 4); compared through its cosine, so no atan2 is needed.
    """
    dx = object_x - robot_x
    dy = object_y - robot_y
    ops = _ops(dx, dy, robot_theta)
    dist = ops.sqrt(dx * dx + dy * dy)
    contact = dist <= params.contact_distance + params.contact_tolerance
    ahead = dx * ops.cos(robot_theta) + dy * ops.sin(robot_theta)
    pushing = contact & (ahead >= math.cos(params.push_half_angle) * dist)
    return contact, pushing


def object_in_goal(object_x: Any, object_y: Any, goal_x: Any, goal_y: Any, params: PhysicsParams) -> Any:
    """Success test: the object centre inside the goal square (boundary included)."""
    half = 0.5 * params.goal_size
    return (abs(object_x - goal_x) <= half) & (abs(object_y - goal_y) <= half)


def outside_workspace(x: Any, y: Any, params: PhysicsParams) -> Any:
    """Failure test for a body centre: outside [0, workspace_size]^2."""
    size = params.workspace_size
    return (x < 0.0) | (x > size) | (y < 0.0) | (y > size)


def relative_angle(robot_x: Any, robot_y: Any, robot_theta: Any, object_x: Any, object_y: Any) -> Any:
    """phi [rad], the object's bearing from the robot centre relative to the heading, in [-pi, pi).

    For reporting and for the planners' grids; not used inside the step (it needs atan2).
    """
    bearing = np.arctan2(np.asarray(object_y) - robot_y, np.asarray(object_x) - robot_x)
    return wrap_angle(bearing - robot_theta)
