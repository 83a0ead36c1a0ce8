"""The random scenario's rejection sampler, compiled (numba): private to ``pushenv.scenarios``.

A file of its own: it calls no kernel of another file, so numba's per-file cache cannot keep a
stale copy of one (see ``pushenv._kernels``). IEEE arithmetic, libm's ``sqrt``, as there.

``random_starts`` draws from numpy generators inside compiled code through their bit
generators' C interface (``BitGenerator.ctypes``: the ``next_double`` function and the state
address, numpy's documented way to use a bit generator from numba), passed as integers at each
call, so nothing process-specific is frozen into the cache. ``Generator.random(k)`` fills its k
values with the same ``next_double`` calls, so the draws, and the generator's state after them,
are those of one ``rng.random(k)`` per try.
"""

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np
from llvmlite import ir
from numba.extending import intrinsic

from pushenv._kernels import B, F, N, _nt
from pushenv._kernels import jit as _jit  # the decorator only: no kernel of that file is called here

START = _nt.UniTuple(F, 7)  # a start: robot x, y, theta, object x, y, goal x, y [mm, rad]


@_jit(F(F, F, F, F))
def _distance(ax: float, ay: float, bx: float, by: float) -> float:
    """Distance between two points [mm]."""
    dx = ax - bx
    dy = ay - by
    return math.sqrt(dx * dx + dy * dy)


@_jit(_nt.UniTuple(F, 4)(F, F, F, F, F))
def pre_push_point(ox: float, oy: float, gx: float, gy: float, back: float) -> Any:
    """(x, y, ux, uy): the point ``back`` [mm] behind the object on the goal-object line, and the
    unit vector from the object to the goal."""
    ux = gx - ox
    uy = gy - oy
    norm = math.sqrt(ux * ux + uy * uy)
    ux = ux / norm
    uy = uy / norm
    return ox - back * ux, oy - back * uy, ux, uy


@_jit(F(F, F, F))
def _uniform_in(u: float, margin: float, workspace_size: float) -> float:
    """A coordinate uniform in [margin, size - margin] [mm] from a draw u in [0, 1), as
    ``rng.uniform(lo, hi)`` computes it: ``lo + (hi - lo) * u``."""
    lo = margin
    hi = workspace_size - margin
    return lo + (hi - lo) * u


@_jit(_nt.Tuple((B, START))(F[::1], B, B, B, START, _nt.UniTuple(F, 5), F, F))
def random_try(u: Any, free_goal: bool, free_object: bool, free_robot: bool, fixed: Any, limits: Any,
               contact_distance: float, size: float) -> Any:  # fmt: skip
    """One try of the random scenario's rejection sampler: (accepted, start).

    ``u``: the try's draws in [0, 1), for the free parts only, in the order goal (x, y), object
    (x, y), robot (x, y, theta); ``fixed``: a start whose free parts are ignored; ``limits``: the
    goal, object and robot margins, the least object-goal distance and the least robot-object gap
    [mm]; ``size``: the workspace side [mm]. A constraint is tested only where it involves a free
    part.
    """
    goal_margin, object_margin, robot_margin, min_object_goal, min_gap = limits
    rx, ry, th, ox, oy, gx, gy = fixed
    j = 0
    if free_goal:
        gx, gy = _uniform_in(u[0], goal_margin, size), _uniform_in(u[1], goal_margin, size)
        j = 2
    if free_object:
        ox, oy = _uniform_in(u[j], object_margin, size), _uniform_in(u[j + 1], object_margin, size)
        j += 2
    if free_robot:
        rx, ry = _uniform_in(u[j], robot_margin, size), _uniform_in(u[j + 1], robot_margin, size)
        th = -math.pi + (math.pi - -math.pi) * u[j + 2]
    start = (rx, ry, th, ox, oy, gx, gy)
    if free_goal or free_object:
        if _distance(ox, oy, gx, gy) < min_object_goal:
            return False, start
        px, py, _, _ = pre_push_point(ox, oy, gx, gy, contact_distance)
        hi = size - robot_margin
        if not (robot_margin <= px <= hi and robot_margin <= py <= hi):
            return False, start
    if (free_robot or free_object) and _distance(rx, ry, ox, oy) < contact_distance + min_gap:
        return False, start
    return True, start


@intrinsic
def _next_double(typingctx: Any, function: Any, state: Any) -> Any:
    """``next_double(state)`` of a bit generator: a call of the C function at address ``function``
    with the state at address ``state`` (both from ``BitGenerator.ctypes``), a double in [0, 1)."""
    signature = _nt.float64(_nt.intp, _nt.intp)

    def codegen(context: Any, builder: Any, sig: Any, args: Any) -> Any:
        pointer = ir.IntType(8).as_pointer()
        function_type = ir.FunctionType(ir.DoubleType(), [pointer])
        call = builder.inttoptr(args[0], function_type.as_pointer())
        return builder.call(call, [builder.inttoptr(args[1], pointer)])

    return signature, codegen


# The GIL stays held: the generators' states are written in place, as numpy does under its lock.
@numba.njit(
    [N(_nt.intp[::1], _nt.intp[::1], B, B, B, START, _nt.UniTuple(F, 5), F, F, N, F[:, ::1])],
    cache=True, fastmath=False, nogil=False,
)  # fmt: skip
def random_starts(functions: Any, states: Any, free_goal: bool, free_object: bool, free_robot: bool, fixed: Any,
                  limits: Any, contact_distance: float, size: float, max_tries: int, out: Any) -> int:  # fmt: skip
    """The random scenario's rejection sampler for several generators: row j of ``out`` (robot
    x, y, theta, object x, y, goal x, y [mm, rad]) from the generator of ``functions[j]``,
    ``states[j]`` (its ``next_double`` and state addresses), in order.

    Each try draws the free parts' coordinates (``random_try``'s order) and tests them with
    ``random_try``, at most ``max_tries`` tries per row. Returns -1, or the first row j that found
    no start (rows after it untouched, their generators not drawn from).
    """
    n_draws = 2 * free_goal + 2 * free_object + 3 * free_robot
    u = np.zeros(7)
    for j in range(out.shape[0]):
        found = False
        for _ in range(max_tries):
            for q in range(n_draws):
                u[q] = _next_double(functions[j], states[j])  # type: ignore[call-arg]  # typed by numba
            accepted, start = random_try(u, free_goal, free_object, free_robot, fixed, limits, contact_distance, size)
            if accepted:
                for c in range(7):
                    out[j, c] = start[c]
                found = True
                break
        if not found:
            return j
    return -1
