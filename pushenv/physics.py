"""The one implementation of pushenv's physics: differential-drive kinematics and contact.

Every function here is pure and works on Python floats (the single env's fast path) and on
numpy arrays of any broadcastable shapes (the vector env and the planners' models). Each
operation is ONE scalar kernel compiled by numba (``@numba.njit(cache=True)``, IEEE arithmetic:
no fastmath, so no reordering and no FMA contraction): floats call it directly, arrays call a
compiled loop that applies the same kernel to every element. So a float state and the same state
inside an array step to bit-identical results (``tests/test_physics.py`` checks this), and the
kernels perform the operations, in the order, of the numpy/float code they replaced (checked to
the bit, docs/performance.md). ``atan2`` and ``hypot`` are avoided on purpose (libm's and numpy's
round differently); ``sin``, ``cos`` and ``sqrt`` are libm's, as Python's ``math``.

The compiled code is cached in ``__pycache__`` (the first import compiles it, for some seconds;
later imports and spawned worker processes load it). The other compiled code of the package lives
here too, because numba's cache is per file: the world's kernels (``pushenv.world``), the start
kernels (the random scenario's rejection test, ``check_start``'s test) and the vector env's
in-place step and reset (``pushenv.vector``).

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
from functools import cached_property
from typing import Any

import numpy as np

from pushenv.observation import APPROACH, FIELD_NAMES, INDEX, PUSH, REPUSH

try:
    import numba
    from numba import types as _nt
except ImportError as exc:  # a hard dependency: there is no slow fallback (one implementation)
    raise ImportError(
        "pushenv's physics is compiled with numba, which is not installed: pip install 'numba>=0.60'"
    ) from exc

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

    @cached_property
    def kernel_constants(self) -> tuple[float, ...]:
        """The constants as the compiled kernels take them, in the order of ``KERNEL_CONSTANTS``.

        Derived values are computed here once, by the same Python operations as before.
        """
        values = {
            "wheel_radius": float(self.wheel_radius),
            "axle_length": float(self.axle_length),
            "dt": float(self.dt),
            "max_substep_travel": float(self.max_substep_travel),
            "contact_tolerance": float(self.contact_tolerance),
            "contact_distance": float(self.contact_distance),
            "touch_distance": float(self.contact_distance + self.contact_tolerance),
            "cos_push_half_angle": math.cos(self.push_half_angle),
            "goal_half_size": 0.5 * self.goal_size,
            "workspace_size": float(self.workspace_size),
        }
        return tuple(values[name] for name in KERNEL_CONSTANTS)


# Order of PhysicsParams.kernel_constants (the kernels' trailing arguments, unpacked).
KERNEL_CONSTANTS = (
    "wheel_radius",  # R [mm]
    "axle_length",  # L [mm]
    "dt",  # [s]
    "max_substep_travel",  # [mm]
    "contact_tolerance",  # [mm]
    "contact_distance",  # r_robot + r_object [mm]
    "touch_distance",  # contact_distance + contact_tolerance [mm]
    "cos_push_half_angle",  # cos of the push mode's |phi| limit [1]
    "goal_half_size",  # half the goal square's side [mm]
    "workspace_size",  # [mm]
)

# -- compiled scalar kernels: the implementation ------------------------------------------------

_F = _nt.float64
_B = _nt.boolean
_I = _nt.int64
_K = (_F,) * len(KERNEL_CONSTANTS)  # the kernel constants
_KT = _nt.UniTuple(_F, len(KERNEL_CONSTANTS))  # the kernel constants as one tuple
_INP = _F[:, ::1]  # a compiled loop's inputs, one row per argument
_PI = math.pi
_TWO_PI = 2.0 * math.pi


def _jit(*signatures: Any) -> Any:
    """Compile eagerly for these signatures, cached on disk, IEEE arithmetic (no fastmath)."""
    return numba.njit(list(signatures), cache=True, fastmath=False, nogil=True)


@_jit(_F(_F))
def _wrap_one(angle: float) -> float:
    """``wrap_angle`` of one angle (see there)."""
    if -_PI <= angle < _PI:
        return angle
    wrapped = (angle + _PI) % _TWO_PI - _PI
    return wrapped - _TWO_PI if wrapped >= _PI else wrapped


@_jit(_F(_F))
def _sinc(u: float) -> float:
    """sin(u) / u with sinc(0) = 1."""
    return math.sin(u) / u if u != 0.0 else 1.0


@_jit(_F(_F, _F))
def _max(a: float, b: float) -> float:
    return a if a > b else b


@_jit(_nt.UniTuple(_F, 2)(_F, _F, _F, _F, _F, _F))
def _resolve_one(
    robot_x: float, robot_y: float, object_x: float, object_y: float, slide_ratio: float, contact_distance: float
) -> tuple[float, float]:
    """``resolve_contact`` of one pair of bodies (see there)."""
    dx = object_x - robot_x
    dy = object_y - robot_y
    dist = math.sqrt(dx * dx + dy * dy)
    dist = _max(dist, 1e-12)
    depth = _max(contact_distance - dist, 0.0)
    nx = dx / dist
    ny = dy / dist
    return object_x + depth * (nx - slide_ratio * ny), object_y + depth * (ny + slide_ratio * nx)


@_jit(_nt.UniTuple(_F, 3)(_F, _F, _F, _F, _F, _F, *_K))
def _arc_one(
    x: float,
    y: float,
    theta: float,
    omega_l: float,
    omega_r: float,
    duration: float,
    wheel_radius: float,
    axle_length: float,
    dt: float,
    max_substep_travel: float,
    contact_tolerance: float,
    contact_distance: float,
    touch_distance: float,
    cos_push_half_angle: float,
    goal_half_size: float,
    workspace_size: float,
) -> tuple[float, float, float]:
    """``integrate_arc`` of one pose (see there)."""
    v = wheel_radius * (omega_r + omega_l) * 0.5
    w = wheel_radius * (omega_r - omega_l) / axle_length
    half = 0.5 * w * duration
    chord = v * duration * _sinc(half)
    mid = theta + half
    return x + chord * math.cos(mid), y + chord * math.sin(mid), _wrap_one(theta + w * duration)


@_jit(_nt.UniTuple(_F, 5)(_F, _F, _F, _F, _F, _F, _F, _F, *_K))
def _step_one(
    robot_x: float,
    robot_y: float,
    robot_theta: float,
    object_x: float,
    object_y: float,
    omega_l: float,
    omega_r: float,
    slide_ratio: float,
    wheel_radius: float,
    axle_length: float,
    dt: float,
    max_substep_travel: float,
    contact_tolerance: float,
    contact_distance: float,
    touch_distance: float,
    cos_push_half_angle: float,
    goal_half_size: float,
    workspace_size: float,
) -> tuple[float, float, float, float, float]:
    """``step_bodies`` of one world (see there): the substep count, the arc substeps, the contact rule."""
    v = wheel_radius * (omega_r + omega_l) * 0.5
    w = wheel_radius * (omega_r - omega_l) / axle_length
    travel = math.sqrt(v * v) * dt  # |v| dt: path length of the robot centre [mm]
    dx = object_x - robot_x
    dy = object_y - robot_y
    gap = math.sqrt(dx * dx + dy * dy) - contact_distance
    n = 1
    if gap < travel + contact_tolerance and math.isfinite(travel):  # the object is within reach
        n = max(math.ceil(travel / max_substep_travel), 1)
    h = dt / n
    half = 0.5 * w * h  # the arc's pose-free terms, the same for every substep
    chord = v * h * _sinc(half)
    turn = w * h
    x, y, th, ox, oy = robot_x, robot_y, robot_theta, object_x, object_y
    for _ in range(n):
        mid = th + half  # the chord leaves at the mid heading
        x = x + chord * math.cos(mid)
        y = y + chord * math.sin(mid)
        th = th + turn
        ox, oy = _resolve_one(x, y, ox, oy, slide_ratio, contact_distance)
    return x, y, _wrap_one(th), ox, oy


@_jit(_nt.UniTuple(_B, 2)(_F, _F, _F, _F, _F, *_K))
def _contact_one(
    robot_x: float,
    robot_y: float,
    robot_theta: float,
    object_x: float,
    object_y: float,
    wheel_radius: float,
    axle_length: float,
    dt: float,
    max_substep_travel: float,
    contact_tolerance: float,
    contact_distance: float,
    touch_distance: float,
    cos_push_half_angle: float,
    goal_half_size: float,
    workspace_size: float,
) -> tuple[bool, bool]:
    """``contact_state`` of one world (see there)."""
    dx = object_x - robot_x
    dy = object_y - robot_y
    dist = math.sqrt(dx * dx + dy * dy)
    contact = dist <= touch_distance
    ahead = dx * math.cos(robot_theta) + dy * math.sin(robot_theta)
    return contact, contact and ahead >= cos_push_half_angle * dist


@_jit(_B(_F, _F, _F, _F, _F))
def _in_goal_one(object_x: float, object_y: float, goal_x: float, goal_y: float, goal_half_size: float) -> bool:
    """``object_in_goal`` of one object (see there)."""
    return abs(object_x - goal_x) <= goal_half_size and abs(object_y - goal_y) <= goal_half_size


@_jit(_B(_F, _F, _F))
def _outside_one(x: float, y: float, workspace_size: float) -> bool:
    """``outside_workspace`` of one point (see there)."""
    return x < 0.0 or x > workspace_size or y < 0.0 or y > workspace_size


# -- world kernels: the mode machine and the episode-end flags composed with the step ---------------
#
# pushenv.world's functions call these. They live in this file because numba's cache is keyed by
# the source file of each kernel: a cached kernel in another file would keep running an old copy
# of the physics kernels it inlines after this file changed.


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


# -- start kernels: the random scenario's rejection test and the start check ----------------------
#
# pushenv.scenarios and pushenv.env call these for the single env and the vector env alike.

_START = _nt.UniTuple(_F, 7)  # a start: robot x, y, theta, object x, y, goal x, y [mm, rad]


@_jit(_F(_F, _F, _F, _F))
def _centre_distance(ax: float, ay: float, bx: float, by: float) -> float:
    """Distance between two points [mm]."""
    dx = ax - bx
    dy = ay - by
    return math.sqrt(dx * dx + dy * dy)


@_jit(_nt.UniTuple(_F, 4)(_F, _F, _F, _F, _F))
def _pre_push_point(
    object_x: float, object_y: float, goal_x: float, goal_y: float, back: float
) -> tuple[float, float, float, float]:
    """(x, y, ux, uy): the point ``back`` [mm] behind the object on the goal-object line, and the
    unit vector from the object to the goal (``pre_push_pose``'s terms)."""
    ux = goal_x - object_x
    uy = goal_y - object_y
    norm = math.sqrt(ux * ux + uy * uy)
    ux = ux / norm
    uy = uy / norm
    return object_x - back * ux, object_y - back * uy, ux, uy


@_jit(_F(_F, _F, _F))
def _uniform_in(u: float, margin: float, workspace_size: float) -> float:
    """A coordinate uniform in [margin, size - margin] [mm] from a draw u in [0, 1).

    ``lo + (hi - lo) * u`` is what ``rng.uniform(lo, hi)`` computes.
    """
    lo = margin
    hi = workspace_size - margin
    return lo + (hi - lo) * u


@_jit(_nt.Tuple((_B, _START))(_F[::1], _B, _B, _B, _START, _nt.UniTuple(_F, 5), _KT))
def _random_try(
    u: Any, free_goal: bool, free_object: bool, free_robot: bool, fixed: Any, limits: Any, k: Any
) -> tuple[bool, tuple[float, ...]]:
    """One try of the random scenario's rejection sampler: (accepted, start).

    ``u``: the try's draws in [0, 1), for the free parts only, in the order goal (x, y), object
    (x, y), robot (x, y, theta); ``fixed``: a start whose free parts are ignored; ``limits``: the
    goal, object and robot margins, the least object-goal distance and the least robot-object gap
    [mm]. A constraint is tested only where it involves a free part.
    """
    goal_margin, object_margin, robot_margin, min_object_goal, min_gap = limits
    size = k[9]
    rx, ry, th, ox, oy, gx, gy = fixed
    j = 0
    if free_goal:
        gx = _uniform_in(u[0], goal_margin, size)
        gy = _uniform_in(u[1], goal_margin, size)
        j = 2
    if free_object:
        ox = _uniform_in(u[j], object_margin, size)
        oy = _uniform_in(u[j + 1], object_margin, size)
        j += 2
    if free_robot:
        rx = _uniform_in(u[j], robot_margin, size)
        ry = _uniform_in(u[j + 1], robot_margin, size)
        th = -_PI + (_PI - -_PI) * u[j + 2]
    start = (rx, ry, th, ox, oy, gx, gy)
    if free_goal or free_object:
        if _centre_distance(ox, oy, gx, gy) < min_object_goal:
            return False, start
        px, py, _, _ = _pre_push_point(ox, oy, gx, gy, k[5])
        hi = size - robot_margin
        if not (robot_margin <= px <= hi and robot_margin <= py <= hi):
            return False, start
    if (free_robot or free_object) and _centre_distance(rx, ry, ox, oy) < k[5] + min_gap:
        return False, start
    return True, start


START_OK, START_OVERLAP, START_IN_GOAL = 0, 1, 2  # _start_problem's codes


@_jit(_I(_F, _F, _F, _F, _F, _F, _KT))
def _start_problem(
    robot_x: float, robot_y: float, object_x: float, object_y: float, goal_x: float, goal_y: float, k: Any
) -> int:
    """What is wrong with a start: START_OK, START_OVERLAP (the bodies overlap by more than
    1e-6 mm) or START_IN_GOAL (the object starts inside the goal square)."""
    if _centre_distance(object_x, object_y, robot_x, robot_y) < k[5] - 1e-6:
        return START_OVERLAP
    if _in_goal_one(object_x, object_y, goal_x, goal_y, k[8]):
        return START_IN_GOAL
    return START_OK


# -- vector env kernels: N worlds stepped and reset in place ---------------------------------------
#
# pushenv.vector keeps each world's state in its row of the observation array (N, OBS_SIZE), in
# pushenv.observation's layout: robot x, y, theta, object x, y, goal x, y, then the one-hot mode.

_MODE_COLUMN = INDEX["mode_approach"]  # first of the three one-hot mode columns
assert FIELD_NAMES[:7] == ("robot_x", "robot_y", "robot_theta", "object_x", "object_y", "goal_x", "goal_y")
assert FIELD_NAMES[_MODE_COLUMN : _MODE_COLUMN + 3] == ("mode_approach", "mode_push", "mode_repush")


@_jit(_nt.void(_F[:, ::1], _I, _I))
def _set_mode(obs: Any, i: int, mode: int) -> None:
    """Write the one-hot mode flags of row ``i`` of an observation array."""
    for m in range(3):
        obs[i, _MODE_COLUMN + m] = 1.0 if m == mode else 0.0


_VSTEP_SIG = _I(
    _F[:, ::1], _I[::1], _B[::1], _B[::1], _I[::1], _I[::1],  # obs, mode, contact, success, n_repush, elapsed
    _I[::1], _F[:, ::1], _F[:, ::1], _B[::1], _F, _I, _KT,  # actions, motions, noise, skip, failure_cost, limit, k
    _F[::1], _B[:, ::1],  # reward, ends
)  # fmt: skip


@_jit(_VSTEP_SIG)
def _vector_step(
    obs: Any,
    mode: Any,
    contact: Any,
    success: Any,
    n_repush: Any,
    elapsed: Any,
    actions: Any,
    motions: Any,
    noise: Any,
    skip: Any,
    failure_cost: float,
    max_steps: int,
    k: Any,
    reward: Any,
    ends: Any,
) -> int:
    """``world_step`` of every world i with ``skip[i]`` False, in place, with the env's reward.

    ``actions`` (N,) index ``motions`` (20, 2) [rad/s] (checked by the caller); ``noise`` (3, N):
    left and right wheel factors and slide ratio (1, 1, 0 without noise). Fills ``reward`` (N,)
    (-1, -1 - failure_cost on failure, 0 where skipped) and ``ends`` (2, N) (terminated,
    truncated: ``elapsed`` reached ``max_steps``; 0 means no limit). Returns the number of worlds
    whose episode ended.
    """
    n_ended = 0
    for i in range(obs.shape[0]):
        if skip[i]:
            reward[i], ends[0, i], ends[1, i] = 0.0, False, False
            continue
        a = actions[i]
        rx, ry, th, ox, oy, new_mode, touching, in_goal, failure, entered = _world_one(
            obs[i, 0], obs[i, 1], obs[i, 2], obs[i, 3], obs[i, 4], obs[i, 5], obs[i, 6], mode[i],
            motions[a, 0] * noise[0, i], motions[a, 1] * noise[1, i], noise[2, i], k,
        )  # fmt: skip
        obs[i, 0], obs[i, 1], obs[i, 2], obs[i, 3], obs[i, 4] = rx, ry, th, ox, oy
        _set_mode(obs, i, new_mode)
        mode[i], contact[i], success[i] = new_mode, touching, in_goal
        if entered:
            n_repush[i] += 1
        elapsed[i] += 1
        reward[i] = -1.0 - failure_cost if failure and not in_goal else -1.0
        ends[0, i] = in_goal or failure
        ends[1, i] = max_steps > 0 and elapsed[i] >= max_steps
        if ends[0, i] or ends[1, i]:
            n_ended += 1
    return n_ended


@_jit(_nt.void(_F[:, ::1], _I[::1], _KT, _F[:, ::1], _I[::1], _B[::1], _B[::1], _I[::1], _I[::1]))
def _reset_many(
    starts: Any, index: Any, k: Any, obs: Any, mode: Any, contact: Any, success: Any, n_repush: Any, elapsed: Any
) -> None:
    """Set world ``index[j]`` to the initial state of ``starts[j]`` (robot x, y, theta, object
    x, y, goal x, y [mm, rad], checked by the caller), as ``initial_state`` does."""
    for j in range(index.shape[0]):
        i = index[j]
        rx, ry, ox, oy, gx, gy = starts[j, 0], starts[j, 1], starts[j, 3], starts[j, 4], starts[j, 5], starts[j, 6]
        th, new_mode, touching, in_goal = _initial_one(rx, ry, starts[j, 2], ox, oy, gx, gy, k)
        obs[i, 0], obs[i, 1], obs[i, 2], obs[i, 3], obs[i, 4], obs[i, 5], obs[i, 6] = rx, ry, th, ox, oy, gx, gy
        _set_mode(obs, i, new_mode)
        mode[i], contact[i], success[i], n_repush[i], elapsed[i] = new_mode, touching, in_goal, 0, 0


# -- compiled loops: the same kernels over the elements of arrays --------------------------------
#
# A loop takes its inputs as the rows of one C-contiguous float64 array ``inp`` (m, >= count),
# fills columns ``start`` to ``start + count`` of its outputs, and is called by ``run_loop``. One
# exact argument type per loop keeps numba's dispatch fast (no conversions, no recompiling).

LOOP_CHUNK = 1 << 15  # elements per loop call on large arrays: bounds the input copy [elements]


@_jit(_nt.void(_INP, _I, _I, _F[:, ::1]))
def _wrap_many(inp: Any, start: int, count: int, out: Any) -> None:
    for i in range(count):
        out[0, start + i] = _wrap_one(inp[0, i])


@_jit(_nt.void(_INP, _I, _I, _KT, _F[:, ::1]))
def _resolve_many(inp: Any, start: int, count: int, k: Any, out: Any) -> None:
    for i in range(count):
        out[0, start + i], out[1, start + i] = _resolve_one(inp[0, i], inp[1, i], inp[2, i], inp[3, i], inp[4, i], k[5])


@_jit(_nt.void(_INP, _I, _I, _KT, _F[:, ::1]))
def _arc_many(inp: Any, start: int, count: int, k: Any, out: Any) -> None:
    for i in range(count):
        j = start + i
        out[0, j], out[1, j], out[2, j] = _arc_one(inp[0, i], inp[1, i], inp[2, i], inp[3, i], inp[4, i], inp[5, i], *k)


@_jit(_nt.void(_INP, _I, _I, _KT, _F[:, ::1]))
def _step_many(inp: Any, start: int, count: int, k: Any, out: Any) -> None:
    for i in range(count):
        j = start + i
        out[0, j], out[1, j], out[2, j], out[3, j], out[4, j] = _step_one(
            inp[0, i], inp[1, i], inp[2, i], inp[3, i], inp[4, i], inp[5, i], inp[6, i], inp[7, i], *k
        )


@_jit(_nt.void(_INP, _I, _I, _KT, _B[:, ::1]))
def _contact_many(inp: Any, start: int, count: int, k: Any, out: Any) -> None:
    for i in range(count):
        out[0, start + i], out[1, start + i] = _contact_one(inp[0, i], inp[1, i], inp[2, i], inp[3, i], inp[4, i], *k)


@_jit(_nt.void(_INP, _I, _I, _KT, _B[:, ::1]))
def _in_goal_many(inp: Any, start: int, count: int, k: Any, out: Any) -> None:
    for i in range(count):
        out[0, start + i] = _in_goal_one(inp[0, i], inp[1, i], inp[2, i], inp[3, i], k[8])


@_jit(_nt.void(_INP, _I, _I, _KT, _B[:, ::1]))
def _outside_many(inp: Any, start: int, count: int, k: Any, out: Any) -> None:
    for i in range(count):
        out[0, start + i] = _outside_one(inp[0, i], inp[1, i], k[9])


_NDARRAY = np.ndarray  # a module global: faster to look up than np.ndarray in this hot loop


def any_array(*values: Any) -> bool:
    """True if any value is a numpy array: the call takes the array path."""
    for v in values:
        if isinstance(v, _NDARRAY):
            return True
    return False


def broadcast_shape(*values: Any) -> tuple[tuple[int, ...], int]:
    """(broadcast shape, its number of elements) of scalars and arrays."""
    shapes = {v.shape if isinstance(v, np.ndarray) else np.shape(v) for v in values}
    shapes.discard(())
    if len(shapes) <= 1:  # the usual case, without np.broadcast_shapes' cost (tens of us)
        shape = shapes.pop() if shapes else ()
    else:
        shape = np.broadcast_shapes(*shapes)
    return shape, math.prod(shape)


def run_loop(loop: Any, values: tuple[Any, ...], shape: tuple[int, ...], extra: tuple[Any, ...], *outs: Any) -> None:
    """Call a compiled loop on ``values`` broadcast to ``shape``; it fills ``outs`` (rows, size).

    The values are copied as float64 rows of one input array, ``LOOP_CHUNK`` elements at a time
    for large arrays (scalars and broadcast dimensions need no copy of their own).
    """
    m, size = len(values), math.prod(shape)
    if size <= LOOP_CHUNK:
        inp = np.empty((m, *shape))
        for j, v in enumerate(values):
            inp[j] = v
        loop(inp.reshape(m, size), 0, size, *extra, *outs)
        return
    flat = [np.broadcast_to(np.asarray(v, dtype=np.float64), shape).reshape(-1) for v in values]
    inp = np.empty((m, LOOP_CHUNK))
    for start in range(0, size, LOOP_CHUNK):
        count = min(LOOP_CHUNK, size - start)
        for row, f in zip(inp, flat):
            row[:count] = f[start : start + count]
        loop(inp, start, count, *extra, *outs)


def _on_arrays(loop: Any, values: tuple[Any, ...], n_out: int, dtype: Any, extra: tuple[Any, ...]) -> tuple[Any, ...]:
    """The outputs of a compiled loop over ``values``, each in their broadcast shape."""
    shape, size = broadcast_shape(*values)
    out = np.empty((n_out, size), dtype=dtype)
    run_loop(loop, values, shape, extra, out)
    return tuple(row.reshape(shape) for row in out)


# -- the public functions --------------------------------------------------------------------------


def wrap_angle(angle: Any) -> Any:
    """Wrap an angle [rad] into [-pi, pi); an angle already in range is returned unchanged.

    The modulo alone perturbs in-range angles by rounding and can round to +pi (for an angle
    just below -pi, ``(a + pi) % 2pi`` rounds up to 2pi), so in-range angles skip it and that one
    value is folded back explicitly.
    """
    if not isinstance(angle, np.ndarray):
        return _wrap_one(angle)
    return _on_arrays(_wrap_many, (angle,), 1, np.float64, ())[0]


def integrate_arc(
    x: Any, y: Any, theta: Any, omega_l: Any, omega_r: Any, duration: Any, params: PhysicsParams
) -> tuple[Any, Any, Any]:
    """Exact pose after ``duration`` [s] at constant wheel speeds [rad/s]; theta is wrapped."""
    k = params.kernel_constants
    if not any_array(x, y, theta, omega_l, omega_r, duration):
        return _arc_one(x, y, theta, omega_l, omega_r, duration, *k)
    return _on_arrays(_arc_many, (x, y, theta, omega_l, omega_r, duration), 3, np.float64, (k,))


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
        return _resolve_one(robot_x, robot_y, object_x, object_y, slide_ratio, reach)
    values = (robot_x, robot_y, object_x, object_y, slide_ratio)
    return _on_arrays(_resolve_many, values, 2, np.float64, (params.kernel_constants,))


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
        return _step_one(*args, *k)
    return _on_arrays(_step_many, args, 5, np.float64, (k,))


def contact_state(
    robot_x: Any, robot_y: Any, robot_theta: Any, object_x: Any, object_y: Any, params: PhysicsParams
) -> tuple[Any, Any]:
    """``(contact, pushing)``: bodies touching, and touching with |phi| <= push_half_angle.

    phi is the object's direction seen from the robot centre relative to the heading
    (the paper's phi of Fig. 4); compared through its cosine, so no atan2 is needed.
    """
    k = params.kernel_constants
    if not any_array(robot_x, robot_y, robot_theta, object_x, object_y):
        return _contact_one(robot_x, robot_y, robot_theta, object_x, object_y, *k)
    values = (robot_x, robot_y, robot_theta, object_x, object_y)
    return _on_arrays(_contact_many, values, 2, np.bool_, (k,))


def object_in_goal(object_x: Any, object_y: Any, goal_x: Any, goal_y: Any, params: PhysicsParams) -> Any:
    """Success test: the object centre inside the goal square (boundary included)."""
    half = 0.5 * params.goal_size
    if not any_array(object_x, object_y, goal_x, goal_y):
        return _in_goal_one(object_x, object_y, goal_x, goal_y, half)
    return _on_arrays(_in_goal_many, (object_x, object_y, goal_x, goal_y), 1, np.bool_, (params.kernel_constants,))[0]


def outside_workspace(x: Any, y: Any, params: PhysicsParams) -> Any:
    """Failure test for a body centre: outside [0, workspace_size]^2."""
    size = float(params.workspace_size)
    if not any_array(x, y):
        return _outside_one(x, y, size)
    return _on_arrays(_outside_many, (x, y), 1, np.bool_, (params.kernel_constants,))[0]


def relative_angle(robot_x: Any, robot_y: Any, robot_theta: Any, object_x: Any, object_y: Any) -> Any:
    """phi [rad], the object's bearing from the robot centre relative to the heading, in [-pi, pi).

    For reporting and for the planners' grids; not used inside the step (it needs atan2).
    """
    bearing = np.arctan2(np.asarray(object_y) - robot_y, np.asarray(object_x) - robot_x)
    return wrap_angle(bearing - robot_theta)
