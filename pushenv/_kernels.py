"""The compiled code of the world model: one scalar numba kernel per operation, and their loops.

Private: ``pushenv.physics``, ``pushenv.world``, ``pushenv.scenarios`` and ``pushenv.vector``
wrap these. Every kernel is ``@numba.njit(cache=True)`` with IEEE arithmetic (no fastmath, so no
reordering and no FMA contraction), so a float state and the same state inside an array step to
bit-identical results. ``atan2`` and ``hypot`` are avoided (libm's and numpy's round
differently); ``sin``, ``cos``, ``sqrt`` and ``tan`` are libm's, as Python's ``math``.

All of them live in this one file because numba's cache is keyed by the source file of each
kernel: a cached kernel in another file would keep running an old copy of the kernels it inlines
after this file changed. For the same reason the constants the kernels read are defined here;
the only ones read from another module are ``pushenv.observation``'s mode codes and column order,
frozen into the cache (a change there needs ``__pycache__`` cleared). The first import compiles
the kernels (some seconds); later imports and spawned worker processes load them from
``__pycache__``.

Physical constants arrive as one tuple ``k`` (``PhysicsParams.kernel_constants``) read by the
named indices below (``k[CONTACT_DISTANCE]``), the reward's as ``r`` (``RewardParams``). Units:
millimetres, seconds, radians. (The start sampler's kernel is a leaf of its own file,
``pushenv._start_kernels``.)
"""

from __future__ import annotations

import math
from typing import Any

from pushenv.observation import APPROACH, FIELD_NAMES, INDEX, MODE_NAMES, PUSH, REPUSH

try:
    import numba
    from numba import types as _nt
except ImportError as exc:  # a hard dependency: there is no slow fallback (one implementation)
    raise ImportError(
        "pushenv's physics is compiled with numba, which is not installed: pip install 'numba>=0.60'"
    ) from exc

# The physical constants k, in this order (PhysicsParams.kernel_constants builds the tuple). They
# are defined here, with the kernels that read them, so that the kernels' cache covers them.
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
    "max_substeps",  # the most contact substeps of one step [1, a whole number]
)
(WHEEL_RADIUS, AXLE_LENGTH, DT, MAX_SUBSTEP_TRAVEL, CONTACT_TOLERANCE, CONTACT_DISTANCE, TOUCH_DISTANCE,
 COS_PUSH_HALF_ANGLE, GOAL_HALF_SIZE, WORKSPACE_SIZE, MAX_SUBSTEPS) = range(len(KERNEL_CONSTANTS))  # fmt: skip
# The reward's constants r, in this order (RewardParams.kernel_constants).
REWARD_CONSTANTS = ("failure_cost", "shaping_weight", "shaping_gamma", "shaping_length", "shaping_prepush")
FAILURE_COST, SHAPING_WEIGHT, SHAPING_GAMMA, SHAPING_LENGTH, SHAPING_PREPUSH = range(len(REWARD_CONSTANTS))
MAX_DEFLECTION = math.pi / 3  # push deflections are clipped to +-60 deg so tan() stays finite [rad]

F, B, N = _nt.float64, _nt.boolean, _nt.int64  # float, bool, integer
KT = _nt.UniTuple(F, len(KERNEL_CONSTANTS))  # the physical constants k
RT = _nt.UniTuple(F, len(REWARD_CONSTANTS))  # the reward's constants r
INP = F[:, ::1]  # a compiled loop's inputs, one row per argument
_PI = math.pi
_TWO_PI = 2.0 * math.pi
N_MODES = len(MODE_NAMES)


def jit(*signatures: Any) -> Any:
    """Compile eagerly for these signatures, cached on disk, IEEE arithmetic (no fastmath)."""
    return numba.njit(list(signatures), cache=True, fastmath=False, nogil=True)


# -- physics: kinematics and contact ------------------------------------------------------------


@jit(F(F))
def wrap_one(angle: float) -> float:
    """``physics.wrap_angle`` of one angle."""
    if -_PI <= angle < _PI:
        return angle
    wrapped = (angle + _PI) % _TWO_PI - _PI
    return wrapped - _TWO_PI if wrapped >= _PI else wrapped


@jit(F(F))
def _sinc(u: float) -> float:
    """sin(u) / u with sinc(0) = 1."""
    return math.sin(u) / u if u != 0.0 else 1.0


@jit(F(F, F))
def _max(a: float, b: float) -> float:
    return a if a > b else b


@jit(F(F, F, F, F))
def centre_distance(ax: float, ay: float, bx: float, by: float) -> float:
    """Distance between two points [mm]."""
    dx = ax - bx
    dy = ay - by
    return math.sqrt(dx * dx + dy * dy)


@jit(_nt.UniTuple(F, 2)(F, F, F, F, F, F))
def resolve_one(rx: float, ry: float, ox: float, oy: float, slide_ratio: float, contact_distance: float) -> Any:
    """``physics.resolve_contact`` of one pair of bodies."""
    dx = ox - rx
    dy = oy - ry
    dist = math.sqrt(dx * dx + dy * dy)
    dist = _max(dist, 1e-12)  # coincident centres: push along +x rather than divide by zero
    depth = _max(contact_distance - dist, 0.0)
    nx = dx / dist
    ny = dy / dist
    return ox + depth * (nx - slide_ratio * ny), oy + depth * (ny + slide_ratio * nx)


@jit(_nt.UniTuple(F, 3)(F, F, F, F, F, F, KT))
def arc_one(x: float, y: float, theta: float, omega_l: float, omega_r: float, duration: float, k: Any) -> Any:
    """``physics.integrate_arc`` of one pose."""
    v = k[WHEEL_RADIUS] * (omega_r + omega_l) * 0.5
    w = k[WHEEL_RADIUS] * (omega_r - omega_l) / k[AXLE_LENGTH]
    half = 0.5 * w * duration
    chord = v * duration * _sinc(half)
    mid = theta + half
    return x + chord * math.cos(mid), y + chord * math.sin(mid), wrap_one(theta + w * duration)


@jit(N(F, F, KT))
def substep_count(travel: float, gap: float, k: Any) -> int:
    """Contact substeps of a step whose robot centre travels ``travel`` [mm] from ``gap`` [mm] off
    contact: 1 when the object is out of reach, else enough for ``max_substep_travel`` each, at
    most ``max_substeps``. A NaN travel gives 1."""
    if not (gap < travel + k[CONTACT_TOLERANCE] and math.isfinite(travel)):
        return 1
    ratio = travel / k[MAX_SUBSTEP_TRAVEL]
    if ratio >= k[MAX_SUBSTEPS]:
        return int(k[MAX_SUBSTEPS])
    return max(math.ceil(ratio), 1)


@jit(_nt.UniTuple(F, 5)(F, F, F, F, F, F, F, F, KT))
def step_one(rx: float, ry: float, th: float, ox: float, oy: float, omega_l: float, omega_r: float,
             slide_ratio: float, k: Any) -> Any:  # fmt: skip
    """``physics.step_bodies`` of one world: the substep count, the arc substeps, the contact rule."""
    v = k[WHEEL_RADIUS] * (omega_r + omega_l) * 0.5
    w = k[WHEEL_RADIUS] * (omega_r - omega_l) / k[AXLE_LENGTH]
    dt = k[DT]
    travel = math.sqrt(v * v) * dt  # |v| dt: path length of the robot centre [mm]
    n = substep_count(travel, centre_distance(ox, oy, rx, ry) - k[CONTACT_DISTANCE], k)
    h = dt / n
    half = 0.5 * w * h  # the arc's pose-free terms, the same for every substep
    chord = v * h * _sinc(half)
    turn = w * h
    reach = k[CONTACT_DISTANCE]
    for _ in range(n):
        mid = th + half  # the chord leaves at the mid heading
        rx = rx + chord * math.cos(mid)
        ry = ry + chord * math.sin(mid)
        th = th + turn
        ox, oy = resolve_one(rx, ry, ox, oy, slide_ratio, reach)
    return rx, ry, wrap_one(th), ox, oy


@jit(_nt.UniTuple(B, 2)(F, F, F, F, F, KT))
def contact_one(rx: float, ry: float, th: float, ox: float, oy: float, k: Any) -> Any:
    """``physics.contact_state`` of one world: (touching, touching with |phi| <= the push limit)."""
    dx = ox - rx
    dy = oy - ry
    dist = math.sqrt(dx * dx + dy * dy)
    if not dist <= k[TOUCH_DISTANCE]:  # apart: the heading need not be looked at
        return False, False
    ahead = dx * math.cos(th) + dy * math.sin(th)
    return True, ahead >= k[COS_PUSH_HALF_ANGLE] * dist


@jit(B(F, F, F, F, F))
def in_goal_one(ox: float, oy: float, gx: float, gy: float, goal_half_size: float) -> bool:
    """``physics.object_in_goal`` of one object."""
    return abs(ox - gx) <= goal_half_size and abs(oy - gy) <= goal_half_size


@jit(B(F, F, F))
def outside_one(x: float, y: float, workspace_size: float) -> bool:
    """``physics.outside_workspace`` of one point."""
    return x < 0.0 or x > workspace_size or y < 0.0 or y > workspace_size


# -- the world: noise, mode machine, transition, reward -----------------------------------------


@jit(F(F, F))
def slide_one(z_push: float, push_deflection_std: float) -> float:
    """The slide ratio tan(deflection) of one step, the deflection clipped to +-MAX_DEFLECTION."""
    deflection = push_deflection_std * z_push
    if deflection < -MAX_DEFLECTION:
        deflection = -MAX_DEFLECTION
    elif deflection > MAX_DEFLECTION:
        deflection = MAX_DEFLECTION
    return math.tan(deflection)


@jit(N(N, B))
def next_mode_one(previous: int, pushing: bool) -> int:
    """``world.next_mode`` of one world (Fig. 5)."""
    if pushing:
        return PUSH
    return APPROACH if previous == APPROACH else REPUSH


@jit(_nt.Tuple((F, N, B, B))(F, F, F, F, F, F, F, KT))
def initial_one(rx: float, ry: float, th: float, ox: float, oy: float, gx: float, gy: float, k: Any) -> Any:
    """``world.initial_state``'s (wrapped heading, mode, contact, success)."""
    th = wrap_one(th)
    contact, pushing = contact_one(rx, ry, th, ox, oy, k)
    return th, next_mode_one(APPROACH, pushing), contact, in_goal_one(ox, oy, gx, gy, k[GOAL_HALF_SIZE])


WORLD_OUT = _nt.Tuple((F, F, F, F, F, N, B, B, B, B))


@jit(WORLD_OUT(F, F, F, F, F, F, F, N, F, F, F, KT))
def world_one(rx: float, ry: float, th: float, ox: float, oy: float, gx: float, gy: float, mode: int,
              omega_l: float, omega_r: float, slide_ratio: float, k: Any) -> Any:  # fmt: skip
    """``world.world_step`` of one world, the fields of ``StepResult`` in order."""
    rx, ry, th, ox, oy = step_one(rx, ry, th, ox, oy, omega_l, omega_r, slide_ratio, k)
    contact, pushing = contact_one(rx, ry, th, ox, oy, k)
    new_mode = next_mode_one(mode, pushing)
    success = in_goal_one(ox, oy, gx, gy, k[GOAL_HALF_SIZE])
    failure = outside_one(rx, ry, k[WORKSPACE_SIZE]) or outside_one(ox, oy, k[WORKSPACE_SIZE])
    # A re-push: push contact left on a step the episode goes on from (a step that reaches the goal
    # or leaves the workspace ends it, with nothing left to recover; its mode still says repush).
    entered = new_mode == REPUSH and mode == PUSH and not (success or failure)
    return rx, ry, th, ox, oy, new_mode, contact, success, failure, entered


@jit(F(F, F, F, F, F, F, F, F))
def potential_one(rx: float, ry: float, ox: float, oy: float, gx: float, gy: float, contact_distance: float,
                  prepush: float) -> float:  # fmt: skip
    """Shaping potential [mm]: minus (the robot's distance to where it should be + object-goal
    distance). ``prepush`` 0: the robot-object gap (centre distance - contact distance); else the
    robot's distance to the pre-push point, where its centre touches the object from the side away
    from the goal (the gap again when the object sits on the goal point)."""
    ogx, ogy = gx - ox, gy - oy
    distance = math.sqrt(ogx * ogx + ogy * ogy)
    if prepush != 0.0 and distance > 0.0:
        px, py = ox - contact_distance * ogx / distance - rx, oy - contact_distance * ogy / distance - ry
        return -(math.sqrt(px * px + py * py) + distance)
    rox, roy = ox - rx, oy - ry
    gap = math.sqrt(rox * rox + roy * roy) - contact_distance
    return -(gap + distance)


@jit(F(F, F, F, F, F, F, F, F, F, F, B, B, KT, RT))
def reward_one(rx: float, ry: float, ox: float, oy: float, nrx: float, nry: float, nox: float, noy: float,
               gx: float, gy: float, success: bool, failure: bool, k: Any, r: Any) -> float:  # fmt: skip
    """``world.reward`` of one step from bodies (rx, ry, ox, oy) to (nrx, nry, nox, noy)."""
    reward = -1.0 - r[FAILURE_COST] if failure and not success else -1.0
    if r[SHAPING_WEIGHT] != 0.0:
        cd, target = k[CONTACT_DISTANCE], r[SHAPING_PREPUSH]
        before = potential_one(rx, ry, ox, oy, gx, gy, cd, target)
        after = 0.0 if success or failure else potential_one(nrx, nry, nox, noy, gx, gy, cd, target)
        reward = reward + r[SHAPING_WEIGHT] * (r[SHAPING_GAMMA] * after - before) / r[SHAPING_LENGTH]
    return reward


TRANSITION_OUT = _nt.Tuple((F, F, F, F, F, N, B, B, B, B, F))


@jit(TRANSITION_OUT(F, F, F, F, F, F, F, N, F, F, F, KT, RT))
def transition_one(rx: float, ry: float, th: float, ox: float, oy: float, gx: float, gy: float, mode: int,
                   omega_l: float, omega_r: float, slide_ratio: float, k: Any, r: Any) -> Any:  # fmt: skip
    """``world.transition`` of one world: ``world_one``'s fields, then the reward."""
    s = world_one(rx, ry, th, ox, oy, gx, gy, mode, omega_l, omega_r, slide_ratio, k)
    reward = reward_one(rx, ry, ox, oy, s[0], s[1], s[3], s[4], gx, gy, s[7], s[8], k, r)
    return s[0], s[1], s[2], s[3], s[4], s[5], s[6], s[7], s[8], s[9], reward


# -- the vector env: N worlds stepped and reset in place ----------------------------------------
#
# pushenv.vector keeps each world's state in its row of the observation array (N, OBS_SIZE), in
# pushenv.observation's layout: robot x, y, theta, object x, y, goal x, y, then the one-hot mode.

MODE_COLUMN = INDEX["mode_approach"]  # first of the one-hot mode columns
assert FIELD_NAMES[:7] == ("robot_x", "robot_y", "robot_theta", "object_x", "object_y", "goal_x", "goal_y")
assert FIELD_NAMES[MODE_COLUMN : MODE_COLUMN + N_MODES] == tuple(f"mode_{m}" for m in MODE_NAMES)


@jit(_nt.void(F[:, ::1], N, N))
def _set_mode(obs: Any, i: int, mode: int) -> None:
    """Write the one-hot mode flags of row ``i`` of an observation array."""
    for m in range(N_MODES):
        obs[i, MODE_COLUMN + m] = 1.0 if m == mode else 0.0


_VSTEP_SIG = _nt.UniTuple(N, 2)(
    F[:, ::1], N[::1], B[::1], B[::1], N[::1], N[::1],  # obs, mode, contact, success, n_repush, elapsed
    N[::1], F[:, ::1], F[:, ::1], B[::1], B, N, KT, RT,  # actions, motions, noise, skip, next_step, limit, k, r
    F[::1], B[:, ::1], N[::1],  # reward, ends, restart
)  # fmt: skip


@jit(_VSTEP_SIG)
def vector_step(obs: Any, mode: Any, contact: Any, success: Any, n_repush: Any, elapsed: Any, actions: Any,
                motions: Any, noise: Any, skip: Any, next_step: bool, max_steps: int, k: Any, r: Any, reward: Any,
                ends: Any, restart: Any) -> Any:  # fmt: skip
    """``transition_one`` of every world i with ``skip[i]`` False, in place.

    ``actions`` (N,) index ``motions`` (n_motions, 2) [rad/s]: if one is not a motion index,
    nothing changes and (-1, -1) is returned. ``noise`` (3, N): left and right wheel factors and
    slide ratio (1, 1, 0 without noise). Fills ``reward`` (N,) (0 where skipped) and ``ends``
    (2, N) (terminated, truncated: ``elapsed`` reached ``max_steps``; 0 means no limit); the
    skipped worlds' indices go to the front of ``restart`` (N,), in order. ``next_step``: set
    ``skip[i]`` to whether world i's episode ended (the next step restarts it). Returns (the
    number of worlds whose episode ended, the number skipped).
    """
    n_motions = motions.shape[0]
    for i in range(actions.shape[0]):  # every action checked before anything changes
        if actions[i] < 0 or actions[i] >= n_motions:
            return -1, -1
    n_ended = 0
    n_skipped = 0
    for i in range(obs.shape[0]):
        if skip[i]:
            reward[i], ends[0, i], ends[1, i] = 0.0, False, False
            restart[n_skipped] = i
            n_skipped += 1
            if next_step:
                skip[i] = False
            continue
        a = actions[i]
        s = transition_one(
            obs[i, 0], obs[i, 1], obs[i, 2], obs[i, 3], obs[i, 4], obs[i, 5], obs[i, 6], mode[i],
            motions[a, 0] * noise[0, i], motions[a, 1] * noise[1, i], noise[2, i], k, r,
        )  # fmt: skip
        obs[i, 0], obs[i, 1], obs[i, 2], obs[i, 3], obs[i, 4] = s[0], s[1], s[2], s[3], s[4]
        _set_mode(obs, i, s[5])
        mode[i], contact[i], success[i] = s[5], s[6], s[7]
        if s[9]:
            n_repush[i] += 1
        elapsed[i] += 1
        reward[i] = s[10]
        ends[0, i] = s[7] or s[8]
        ends[1, i] = max_steps > 0 and elapsed[i] >= max_steps
        if ends[0, i] or ends[1, i]:
            n_ended += 1
            if next_step:
                skip[i] = True
    return n_ended, n_skipped


@jit(B(N[::1], N))
def actions_in_range(actions: Any, n_motions: int) -> bool:
    """Whether every action is a motion index, 0 <= a < ``n_motions``."""
    for i in range(actions.shape[0]):
        if actions[i] < 0 or actions[i] >= n_motions:
            return False
    return True


@jit(N(F[:, ::1], KT))
def first_bad_start(starts: Any, k: Any) -> int:
    """``scenarios.check_start``'s test of each row of ``starts`` (robot x, y, theta, object x, y,
    goal x, y [mm, rad]): a centre outside the workspace, the bodies overlapping by more than the
    contact tolerance, or the object in the goal. The first failing row, -1 if none."""
    size = k[WORKSPACE_SIZE]
    for j in range(starts.shape[0]):
        rx, ry, ox, oy, gx, gy = starts[j, 0], starts[j, 1], starts[j, 3], starts[j, 4], starts[j, 5], starts[j, 6]
        if outside_one(rx, ry, size) or outside_one(ox, oy, size) or outside_one(gx, gy, size):
            return j
        dx = ox - rx
        dy = oy - ry
        if math.sqrt(dx * dx + dy * dy) < k[CONTACT_DISTANCE] - k[CONTACT_TOLERANCE]:
            return j
        if in_goal_one(ox, oy, gx, gy, k[GOAL_HALF_SIZE]):
            return j
    return -1


@jit(_nt.void(F[:, ::1], N[::1], KT, F[:, ::1], N[::1], B[::1], B[::1], N[::1], N[::1]))
def reset_many(starts: Any, index: Any, k: Any, obs: Any, mode: Any, contact: Any, success: Any, n_repush: Any,
               elapsed: Any) -> None:  # fmt: skip
    """Set world ``index[j]`` to the initial state of ``starts[j]`` (robot x, y, theta, object
    x, y, goal x, y [mm, rad], checked by the caller), as ``initial_one`` does."""
    for j in range(index.shape[0]):
        i = index[j]
        rx, ry, ox, oy, gx, gy = starts[j, 0], starts[j, 1], starts[j, 3], starts[j, 4], starts[j, 5], starts[j, 6]
        th, new_mode, touching, in_goal = initial_one(rx, ry, starts[j, 2], ox, oy, gx, gy, k)
        obs[i, 0], obs[i, 1], obs[i, 2], obs[i, 3], obs[i, 4], obs[i, 5], obs[i, 6] = rx, ry, th, ox, oy, gx, gy
        _set_mode(obs, i, new_mode)
        mode[i], contact[i], success[i], n_repush[i], elapsed[i] = new_mode, touching, in_goal, 0, 0


# -- loops: the same kernels over the elements of arrays -----------------------------------------
#
# A loop takes its inputs as the rows of one C-contiguous float64 array ``inp`` (m, >= count) and
# fills columns ``start`` to ``start + count`` of its outputs (``pushenv._arrays.run_loop`` calls
# them). One exact argument type per loop keeps numba's dispatch fast.


@jit(_nt.void(INP, N, N, F[:, ::1]))
def wrap_many(inp: Any, start: int, count: int, out: Any) -> None:
    for i in range(count):
        out[0, start + i] = wrap_one(inp[0, i])


@jit(_nt.void(INP, N, N, KT, F[:, ::1]))
def resolve_many(inp: Any, start: int, count: int, k: Any, out: Any) -> None:
    for i in range(count):
        j = start + i
        out[0, j], out[1, j] = resolve_one(inp[0, i], inp[1, i], inp[2, i], inp[3, i], inp[4, i], k[CONTACT_DISTANCE])


@jit(_nt.void(INP, N, N, KT, F[:, ::1]))
def arc_many(inp: Any, start: int, count: int, k: Any, out: Any) -> None:
    for i in range(count):
        j = start + i
        out[0, j], out[1, j], out[2, j] = arc_one(inp[0, i], inp[1, i], inp[2, i], inp[3, i], inp[4, i], inp[5, i], k)


@jit(_nt.void(INP, N, N, KT, F[:, ::1]))
def step_many(inp: Any, start: int, count: int, k: Any, out: Any) -> None:
    for i in range(count):
        j = start + i
        out[0, j], out[1, j], out[2, j], out[3, j], out[4, j] = step_one(
            inp[0, i], inp[1, i], inp[2, i], inp[3, i], inp[4, i], inp[5, i], inp[6, i], inp[7, i], k
        )


@jit(_nt.void(INP, N, N, KT, B[:, ::1]))
def contact_many(inp: Any, start: int, count: int, k: Any, out: Any) -> None:
    for i in range(count):
        out[0, start + i], out[1, start + i] = contact_one(inp[0, i], inp[1, i], inp[2, i], inp[3, i], inp[4, i], k)


@jit(_nt.void(INP, N, N, KT, B[:, ::1]))
def in_goal_many(inp: Any, start: int, count: int, k: Any, out: Any) -> None:
    for i in range(count):
        out[0, start + i] = in_goal_one(inp[0, i], inp[1, i], inp[2, i], inp[3, i], k[GOAL_HALF_SIZE])


@jit(_nt.void(INP, N, N, KT, B[:, ::1]))
def outside_many(inp: Any, start: int, count: int, k: Any, out: Any) -> None:
    for i in range(count):
        out[0, start + i] = outside_one(inp[0, i], inp[1, i], k[WORKSPACE_SIZE])


@jit(_nt.void(INP, N, N, F, F[:, ::1]))
def slide_many(inp: Any, start: int, count: int, push_deflection_std: float, out: Any) -> None:
    for i in range(count):
        out[0, start + i] = slide_one(inp[0, i], push_deflection_std)


@jit(_nt.void(INP, N, N, N[:, ::1]))
def next_mode_many(inp: Any, start: int, count: int, out: Any) -> None:
    for i in range(count):
        out[0, start + i] = next_mode_one(int(inp[0, i]), inp[1, i] != 0.0)


@jit(_nt.void(INP, N, N, KT, F[:, ::1], N[:, ::1], B[:, ::1]))
def world_many(inp: Any, start: int, count: int, k: Any, state: Any, mode: Any, flags: Any) -> None:
    for i in range(count):
        j = start + i
        s = world_one(
            inp[0, i], inp[1, i], inp[2, i], inp[3, i], inp[4, i], inp[5, i], inp[6, i],
            int(inp[7, i]), inp[8, i], inp[9, i], inp[10, i], k,
        )  # fmt: skip
        state[0, j], state[1, j], state[2, j], state[3, j], state[4, j] = s[0], s[1], s[2], s[3], s[4]
        mode[0, j] = s[5]
        flags[0, j], flags[1, j], flags[2, j], flags[3, j] = s[6], s[7], s[8], s[9]


# -- observations: decode's checks ---------------------------------------------------------------

NOT_FINITE, NOT_ONE_HOT = 1, 2  # modes_of's findings
_FIRST_MODE_COLUMN = INDEX["mode_approach"]


@jit(N(_nt.Array(F, 2, "A", readonly=True), N[::1]))
def modes_of(obs: Any, mode: Any) -> int:
    """``observation.decode``'s checks in one pass over a batch (N, 10): ``NOT_FINITE`` if a value
    is NaN or inf, else ``NOT_ONE_HOT`` if a row's mode columns are not one 1.0 and zeros, else 0
    with ``mode[k]`` the mode of row k (the column of its 1.0)."""
    n = obs.shape[0]
    for k in range(n):
        for j in range(obs.shape[1]):
            if not math.isfinite(obs[k, j]):
                return NOT_FINITE
    for k in range(n):
        ones = 0
        for j in range(N_MODES):
            v = obs[k, _FIRST_MODE_COLUMN + j]
            if v == 1.0:
                ones += 1
                mode[k] = j
            elif v != 0.0:
                return NOT_ONE_HOT
        if ones != 1:
            return NOT_ONE_HOT
    return 0


# -- observations: the last observation of an ended episode, within the space -----------------

_POSITION_COLUMNS = (INDEX["robot_x"], INDEX["robot_y"], INDEX["object_x"], INDEX["object_y"])


@jit(_nt.void(_nt.float32[:, ::1], B[::1], F, F), _nt.void(F[:, ::1], B[::1], F, F))
def clip_ended_positions(obs: Any, ended: Any, low: float, high: float) -> None:
    """The positions of the rows of ``obs`` (N, 10) that ``ended`` marks clipped in place to
    [``low``, ``high``] [mm] (``observation.position_bounds``): the last observation of an ended
    episode, in the single env (one row) and the vector env alike. ``obs`` C-contiguous float32
    or float64, ``ended`` a contiguous bool array of length N."""
    assert ended.shape[0] == obs.shape[0]
    for k in range(obs.shape[0]):
        if ended[k]:
            for j in _POSITION_COLUMNS:
                if obs[k, j] < low:
                    obs[k, j] = low
                elif obs[k, j] > high:
                    obs[k, j] = high
