"""Solved approach and push planners: value functions and action choice at continuous states.

``PushPlanner`` and ``ApproachPlanner`` wrap a problem (``pushenv_planners.mdp``), build and solve its MDP
(or load the solution from the disk cache) and answer, for batches of world states given as
arrays (robot x, y, theta, object x, y, goal x, y) [mm, rad]:

- ``value(...)``: the cost-to-go [steps] interpolated at the continuous state (vectorized: the
  re-push planner evaluates it on many particles at once);
- ``cell_action(...)``: the paper's way to act, the action stored for the state's snapped node;
- ``lookahead_action(...)``: simulate all 20 motions from the exact state with
  ``pushenv.physics.step_bodies`` and pick the cheapest step cost + interpolated value.

``PushPlanner.value`` assumes the robot is in push contact (the push MDP's states): phi is the
object's bearing, clipped to the grid's phi range. ``ApproachPlanner.value`` is 0 inside the
target box around the pre-push pose.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pushenv.motions import BACKWARD, FORWARD, MIRROR, TURN_LEFT, TURN_RIGHT, make_motions
from pushenv.physics import contact_state, step_bodies
from pushenv_planners.cache import cache_key, cached_arrays
from pushenv_planners.mdp import (
    INTERIOR,
    SCHEMES,
    SHOVE_TOLERANCE,
    ApproachProblem,
    PushProblem,
    approach_coords,
    build_approach_mdp,
    build_push_mdp,
    classify_approach,
    classify_push,
    in_approach_target,
    push_coords,
)
from pushenv_planners.value_iteration import argmin_preferring, solve

__all__ = [
    "SolveStats",
    "PushPlanner",
    "ApproachPlanner",
    "ACT_MODES",
    "ACTION_PREFERENCE",
    "SNAP_ACTION_PREFERENCE",
    "action_preference",
]

ACT_MODES = ("cell", "lookahead")


def _preference() -> np.ndarray:
    """Tie-break order of the motions: straight ahead, then gentler arcs, turns, then backward.

    Mirror-symmetric (left before right at each level, which the goal frame's fold mirrors
    consistently only up to ties), so that equal-valued choices favour pushing straight on.
    """
    mid = len(FORWARD) // 2
    fwd = [FORWARD[mid]] + [FORWARD[mid + s * k] for k in range(1, mid + 1) for s in (1, -1)]
    back = [BACKWARD[mid]] + [BACKWARD[mid + s * k] for k in range(1, mid + 1) for s in (1, -1)]
    return np.array(fwd + [TURN_LEFT, TURN_RIGHT] + back, dtype=np.int64)


ACTION_PREFERENCE = _preference()


def _snap_preference() -> np.ndarray:
    """Tie-break order for the snapped scheme: motions whose heading change is a whole number of
    theta cells first (straight, +-10, +-20 deg arcs, turns in place, then backward ones), the
    half-cell arcs (+-5, +-15 deg) last.

    On Table 1's 10 deg theta grid a +-5 or +-15 deg arc ends exactly half-way between theta
    nodes (a rounding tie, 8 of the 20 motions), so it often snaps to the same successor node as
    a whole-cell arc: the snapped model cannot tell them apart, but the real robot that takes the
    half-cell arc leaves its heading on a tie, where every later cell lookup is decided by
    rounding noise. Among equally good actions the snapped planner therefore keeps the real
    heading on the grid's heading lattice (``docs/planners.md``, "The paper's discretization").
    """
    mid = len(FORWARD) // 2

    def split(seq: tuple[int, ...]) -> tuple[list[int], list[int]]:
        whole = [seq[mid]] + [seq[mid + s * k] for k in range(2, mid + 1, 2) for s in (1, -1)]
        half = [seq[mid + s * k] for k in range(1, mid + 1, 2) for s in (1, -1)]
        return whole, half

    fwd_whole, fwd_half = split(FORWARD)
    back_whole, back_half = split(BACKWARD)
    return np.array(fwd_whole + [TURN_LEFT, TURN_RIGHT] + back_whole + fwd_half + back_half, dtype=np.int64)


SNAP_ACTION_PREFERENCE = _snap_preference()


def action_preference(scheme: str) -> np.ndarray:
    """The tie-break order of the motions for a transition scheme (see the two orders above)."""
    return SNAP_ACTION_PREFERENCE if scheme == "snap" else ACTION_PREFERENCE


DEFAULT_TOL = 1e-3  # [steps] max-norm change at which value iteration stops
# [node units]: cell actions read a state this close to midway between two nodes as the tie (which
# goes to the even node). The paper's motions (10 mm, 5 and 10 deg) put states exactly on such ties;
# rounded to float32 by the observation (1.5e-5 mm, 1.2e-7 rad: a few 1e-6 node units) they would
# otherwise fall to either side by their last bits.
CELL_TIE_TOLERANCE = 1e-5


@dataclass(frozen=True)
class SolveStats:
    """How a table was obtained (times of the run that built it) [s]."""

    build_seconds: float
    solve_seconds: float
    sweeps: int
    residual: float
    method: str
    cache_hit: bool


def _arrays(*values: Any) -> list[np.ndarray]:
    arrs = [np.atleast_1d(np.asarray(v, dtype=np.float64)) for v in values]
    return list(np.broadcast_arrays(*arrs))


def _solve_cached(
    name: str, description: dict[str, Any], build: Any, tol: float, directory: Path | None
) -> tuple[np.ndarray, np.ndarray, SolveStats]:
    preference = action_preference(description["scheme"])

    def make() -> dict[str, np.ndarray]:
        t0 = time.perf_counter()
        built = build()
        t1 = time.perf_counter()
        sol = solve(built.mdp, tol=tol, action_order=preference)
        return {
            "values": sol.values,
            "policy": sol.policy,
            "stats": np.array([t1 - t0, sol.seconds, sol.sweeps, sol.residual]),
            "method": np.array(sol.method),
        }

    arrays, hit = cached_arrays(name, {**description, "tol": tol, "preference": preference}, make, directory)
    st = arrays["stats"]
    stats = SolveStats(float(st[0]), float(st[1]), int(st[2]), float(st[3]), str(arrays["method"]), hit)
    return arrays["values"].astype(np.float64), arrays["policy"].astype(np.int64), stats


class ActingPlanner:
    """Acting on batches of world states (robot x, y, theta, object x, y, goal x, y) [mm, rad]:
    ``action("cell" | "lookahead", ...)``, from a subclass's ``cell_action`` and ``q_values``
    (N, A); the lookahead's ties go by the scheme's preference order."""

    scheme: str

    def q_values(self, rx: Any, ry: Any, th: Any, ox: Any, oy: Any, gx: Any, gy: Any) -> np.ndarray:
        raise NotImplementedError

    def cell_action(self, rx: Any, ry: Any, th: Any, ox: Any, oy: Any, gx: Any, gy: Any) -> np.ndarray:
        raise NotImplementedError

    def lookahead_action(self, rx: Any, ry: Any, th: Any, ox: Any, oy: Any, gx: Any, gy: Any) -> np.ndarray:
        q = self.q_values(rx, ry, th, ox, oy, gx, gy)
        return argmin_preferring(q, action_preference(self.scheme)).astype(np.int64)

    def action(self, act: str, *state: Any) -> np.ndarray:
        if act == "cell":
            return self.cell_action(*state)
        if act == "lookahead":
            return self.lookahead_action(*state)
        raise ValueError(f"act must be one of {ACT_MODES}, got {act!r}")


class _Planner(ActingPlanner):
    """What the push and approach planners share: solving (cached), lookahead and acting."""

    interpolation: str
    values: np.ndarray
    policy: np.ndarray
    stats: SolveStats
    problem: Any
    grid: Any
    motions: np.ndarray
    key: str

    def _solve(
        self, name: str, problem: Any, scheme: str, interpolation: str, tol: float, cache_dir: Path | None, build: Any
    ) -> None:
        """Set the problem and solve it, or load its cached solution; ``build(problem)`` makes the MDP."""
        if scheme not in SCHEMES:
            raise ValueError(f"scheme must be one of {SCHEMES}, got {scheme!r}")
        self.scheme, self.interpolation = scheme, interpolation
        self.problem = problem
        self.grid = problem.grid
        self.motions = make_motions(problem.params)
        desc = {**problem.describe(), "scheme": scheme, "interpolation": interpolation, "motions": self.motions}
        self.key = cache_key(desc)
        self.values, self.policy, self.stats = _solve_cached(name, desc, lambda: build(problem), tol, cache_dir)

    def _successors(self, states: list[np.ndarray]) -> tuple[list[np.ndarray], tuple[Any, ...]]:
        """Each state repeated once per motion (N * A), and the exact step of every pair."""
        na = self.motions.shape[0]
        rep = [np.repeat(v, na) for v in states]
        acts = np.tile(np.arange(na), states[0].shape[0])
        rx, ry, th, ox, oy = rep[:5]
        stepped = step_bodies(rx, ry, th, ox, oy, self.motions[acts, 0], self.motions[acts, 1], self.problem.params)
        return rep, stepped

    def _lookahead_value(self, q: np.ndarray, status: np.ndarray, coords: np.ndarray, n: int) -> np.ndarray:
        """(N, A): the exit costs ``q`` plus the interpolated value where the successor is interior."""
        interior = status == INTERIOR
        if interior.any():
            q[interior] += self.grid.interpolate(self.values, coords[interior], self.interpolation)
        return q.reshape(n, self.motions.shape[0])



class PushPlanner(_Planner):
    """The solved push MDP of ``problem`` (``scheme`` "snap" or "interp")."""

    def __init__(
        self,
        problem: PushProblem | None = None,
        scheme: str = "interp",
        interpolation: str = "kuhn",
        tol: float = DEFAULT_TOL,
        cache_dir: Path | None = None,
        progress: bool = True,
    ) -> None:
        self._solve(
            "push",
            problem or PushProblem(),
            scheme,
            interpolation,
            tol,
            cache_dir,
            lambda pr: build_push_mdp(pr, scheme, interpolation, progress),
        )

    def _goal_check(self, gx: np.ndarray, gy: np.ndarray) -> None:
        if self.problem.frame == "absolute":
            gx0, gy0 = self.problem.goal
            if np.any(np.abs(gx - gx0) > 1e-6) or np.any(np.abs(gy - gy0) > 1e-6):
                raise ValueError(
                    f"this push planner was solved for the goal {self.problem.goal} (frame 'absolute'); "
                    "use frame 'goal' (a non-paper scenario) for other goals"
                )

    def coords(self, rx: Any, ry: Any, th: Any, ox: Any, oy: Any, gx: Any, gy: Any) -> tuple[np.ndarray, np.ndarray]:
        """Push-grid coordinates (N, 4) with phi clipped to the grid, and mirror parity (N,)."""
        rx, ry, th, ox, oy, gx, gy = _arrays(rx, ry, th, ox, oy, gx, gy)
        self._goal_check(gx, gy)
        coords, parity = push_coords(self.problem, rx, ry, th, ox, oy, gx, gy)
        phi_axis = self.grid.axes[3]
        coords[:, 3] = np.clip(coords[:, 3], phi_axis.low, phi_axis.high)
        return coords, parity

    def value(self, rx: Any, ry: Any, th: Any, ox: Any, oy: Any, gx: Any, gy: Any) -> np.ndarray:
        """V_push [steps] at world states assumed in push contact; the failure cost outside the grid."""
        coords, _ = self.coords(rx, ry, th, ox, oy, gx, gy)
        return self._value_at(coords)

    def _value_at(self, coords: np.ndarray) -> np.ndarray:
        v = self.grid.interpolate(self.values, coords, self.interpolation)
        outside = ~self.grid.contains(coords)
        v[outside] = self.problem.costs.failure
        return v

    def cell_action(self, rx: Any, ry: Any, th: Any, ox: Any, oy: Any, gx: Any, gy: Any) -> np.ndarray:
        """The action stored at each state's nearest node (mirrored where the frame reflects)."""
        coords, parity = self.coords(rx, ry, th, ox, oy, gx, gy)
        a = self.policy[self.grid.snap(coords, CELL_TIE_TOLERANCE)]
        return np.where(parity, MIRROR[a], a).astype(np.int64)

    def q_values(self, rx: Any, ry: Any, th: Any, ox: Any, oy: Any, gx: Any, gy: Any) -> np.ndarray:
        """(N, A): step cost + exit cost or interpolated V_push after each motion, simulated exactly."""
        states = _arrays(rx, ry, th, ox, oy, gx, gy)
        self._goal_check(states[5], states[6])
        rep, r = self._successors(states)
        _, pushing = contact_state(r[0], r[1], r[2], r[3], r[4], self.problem.params)
        status, cost, coords, _ = classify_push(self.problem, r[0], r[1], r[2], r[3], r[4], rep[5], rep[6], pushing)
        return self._lookahead_value(cost.copy(), status, coords, states[0].shape[0])


class ApproachPlanner(_Planner):
    """The solved approach MDP (object's frame, goal along +x) of ``problem``."""

    def __init__(
        self,
        problem: ApproachProblem | None = None,
        scheme: str = "interp",
        interpolation: str = "kuhn",
        tol: float = DEFAULT_TOL,
        cache_dir: Path | None = None,
        progress: bool = True,
    ) -> None:
        self._solve(
            "approach",
            problem or ApproachProblem(),
            scheme,
            interpolation,
            tol,
            cache_dir,
            lambda pr: build_approach_mdp(pr, scheme, interpolation, progress),
        )

    def coords(self, rx: Any, ry: Any, th: Any, ox: Any, oy: Any, gx: Any, gy: Any) -> np.ndarray:
        """Robot pose (N, 3) in the object's frame, goal along +x."""
        return approach_coords(*_arrays(rx, ry, th, ox, oy, gx, gy))

    def at_target(self, rx: Any, ry: Any, th: Any, ox: Any, oy: Any, gx: Any, gy: Any) -> np.ndarray:
        """True where the robot is in the target box around the pre-push pose."""
        return in_approach_target(self.problem, self.coords(rx, ry, th, ox, oy, gx, gy))

    def value(self, rx: Any, ry: Any, th: Any, ox: Any, oy: Any, gx: Any, gy: Any) -> np.ndarray:
        """V_approach [steps]: 0 in the target box, the failure cost outside the grid."""
        return self._value_at(self.coords(rx, ry, th, ox, oy, gx, gy))

    def _value_at(self, coords: np.ndarray) -> np.ndarray:
        v = self.grid.interpolate(self.values, coords, self.interpolation)
        v[in_approach_target(self.problem, coords)] = 0.0
        v[~self.grid.contains(coords)] = self.problem.costs.failure
        return v

    def cell_action(self, rx: Any, ry: Any, th: Any, ox: Any, oy: Any, gx: Any, gy: Any) -> np.ndarray:
        return self.policy[self.grid.snap(self.coords(rx, ry, th, ox, oy, gx, gy), CELL_TIE_TOLERANCE)].astype(np.int64)

    def q_values(self, rx: Any, ry: Any, th: Any, ox: Any, oy: Any, gx: Any, gy: Any) -> np.ndarray:
        """(N, A): step cost + exit cost or interpolated V_approach after each motion."""
        states = _arrays(rx, ry, th, ox, oy, gx, gy)
        rep, (rx1, ry1, th1, ox1, oy1) = self._successors(states)
        moved = np.hypot(ox1 - rep[3], oy1 - rep[4]) > SHOVE_TOLERANCE
        coords = approach_coords(rx1, ry1, th1, rep[3], rep[4], rep[5], rep[6])
        status, cost = classify_approach(self.problem, coords, moved)
        return self._lookahead_value(cost.copy(), status, coords, states[0].shape[0])
