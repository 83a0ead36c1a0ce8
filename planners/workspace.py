"""The paper-frame approach planner: the approach DP over (x, y, theta) of the workspace (Table 1).

The paper discretizes x and y over the workspace, [0, 250] mm in 26 divisions, and theta in 36
for the non-contact mode as for the contact mode; its approach planner therefore lives in the
workspace, where leaving it is a state like any other. ``WorkspaceApproachProblem`` is that
problem: the robot pose (x, y, theta) on the (x, y, theta) axes of the push grid, the object an
obstacle that must not move (moving it is shoving, a failure), the walls a failure, and as target
the pre-push pose behind the object on the goal line (§3.2), snapped to its nearest node: the
*target cell*. docs/planners.md, "The paper's frame", gives every choice and the paper's sentence
it rests on.

The target moves with the object, so one DP is solved per target cell (on demand; memoized in
the process and cached on disk through ``pushenv_planners.cache``, deflated, keyed by the problem and the
cell). The model puts the object where it touches a robot standing on the target node, so the
target node is exactly at contact in the model; the real object may lie up to half a cell away
(the "inherent error caused by discretization" of §4.1).

Every transition is ``pushenv.physics.step_bodies``; the scheme is the paper's (successor snapped
to its nearest node, deterministic) and the policy acts by the stored action of the state's node
(``act="cell"``) or by a one-step lookahead on the snapped values (``act="lookahead"``).

Units: mm, rad; values in steps.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pushenv.motions import STEP_LENGTH, make_motions
from pushenv.physics import PhysicsParams, outside_workspace, step_bodies
from pushenv_planners.cache import cached_arrays
from pushenv_planners.grid import Axis, Grid, table1_push_grid
from pushenv_planners.mdp import FAILURE, INTERIOR, SHOVE_TOLERANCE, SUCCESS, Costs, MDPBuild
from pushenv_planners.planner import CELL_TIE_TOLERANCE, DEFAULT_TOL, ActingPlanner, action_preference
from pushenv_planners.policy import ApproachPlannerPolicy
from pushenv_planners.value_iteration import TabularMDP, solve

__all__ = [
    "MEMO_TABLES",
    "WorkspaceApproachPlanner",
    "WorkspaceApproachPolicy",
    "WorkspaceApproachProblem",
    "FreeSteps",
    "build_workspace_approach_mdp",
    "free_steps",
    "workspace_approach_grid",
]

# Solved target cells kept in memory per planner: 3 bytes a node (values as float16, below), 73 KB
# a table on Table 1's grid, 299 MB at most (498 MB if a table widens the store to float32),
# backed by the OS only as rows fill. Enough for every
# cell a worker meets in the comparison's six protocols (about 3,000), so that none is read from
# the disk cache twice; a lockstep batch of 500 episodes needs at most 500 at once.
MEMO_TABLES = 4096
# The store's values: the tables' values are whole steps or inf on the planners' costs (at most
# 413 on Table 1's grid), which float16 holds exactly (integers up to 2048). A table that float16
# does not hold exactly (other costs) widens the store to float32, so every lookup is exact.
STORE_VALUES = np.float16


def workspace_approach_grid(push_grid: Grid | None = None, workspace_size: float = 250.0) -> Grid:
    """The approach grid of Table 1: x, y over [0, ``workspace_size``] mm with the push grid's
    divisions, and the push grid's theta axis (for Table 1's push grid: its (x, y, theta) nodes)."""
    g = push_grid if push_grid is not None else table1_push_grid()
    if not isinstance(g, Grid) or g.names[:3] != ("x", "y", "theta"):
        raise ValueError("workspace_approach_grid needs a push grid with axes (x, y, theta, ...)")
    x, y, th = g.axes[:3]
    return Grid((Axis("x", 0.0, workspace_size, x.divisions), Axis("y", 0.0, workspace_size, y.divisions), th))


def _check_workspace_grid(grid: Any, params: PhysicsParams) -> None:
    if not isinstance(grid, Grid) or grid.names != ("x", "y", "theta"):
        raise ValueError("WorkspaceApproachProblem.grid must be a Grid with axes (x, y, theta)")
    x, y, th = grid.axes
    size = params.workspace_size
    for axis in (x, y):
        if axis.periodic or abs(axis.low) > 1e-9 or abs(axis.high - size) > 1e-9:
            raise ValueError(
                f"WorkspaceApproachProblem.grid: axis {axis.name!r} must span the workspace [0, {size:g}] mm "
                f"(an absolute grid, e.g. the push grid's axes), got [{axis.low:g}, {axis.high:g}]"
            )
    if not th.periodic:
        raise ValueError("WorkspaceApproachProblem.grid: the theta axis must be periodic")


@dataclass(frozen=True)
class WorkspaceApproachProblem:
    """The approach MDP of the workspace: grid (x, y, theta) [mm, mm, rad], physics and costs.

    A transition fails (cost ``costs.step + costs.failure``) when the robot centre leaves the
    workspace, and (cost ``costs.step + costs.shove``) when the step moves the object; the target
    node is terminal (value 0).
    """

    grid: Grid = field(default_factory=workspace_approach_grid)
    params: PhysicsParams = field(default_factory=PhysicsParams)
    costs: Costs = field(default_factory=Costs)
    standoff: float = 0.0  # gap [mm] between the bodies at the target pose (0: touching)

    def __post_init__(self) -> None:
        _check_workspace_grid(self.grid, self.params)
        if not (isinstance(self.standoff, (int, float)) and math.isfinite(self.standoff) and self.standoff >= 0):
            raise ValueError(f"WorkspaceApproachProblem.standoff must be a finite gap >= 0 mm, got {self.standoff!r}")

    def describe(self) -> dict[str, Any]:
        return {
            "kind": "workspace-approach",
            "grid": self.grid.describe(),
            "params": self.params.as_dict(),
            "costs": vars(self.costs),
            "standoff": float(self.standoff),
        }

    def target_cell(self, ox: Any, oy: Any, gx: Any, gy: Any) -> np.ndarray:
        """Flat node index (N,) of the pre-push pose behind each object (touching it, or ``standoff``
        short of it, facing the goal): the nearest node, clipped to the grid (a pose outside the
        workspace has no node: the wall's nearest one stands for it, and no approach reaches it)."""
        arrays = (np.atleast_1d(np.asarray(v, dtype=np.float64)) for v in (ox, oy, gx, gy))
        ox, oy, gx, gy = np.broadcast_arrays(*arrays)
        heading = np.arctan2(gy - oy, gx - ox)
        d = self.params.contact_distance + self.standoff
        pose = np.stack([ox - d * np.cos(heading), oy - d * np.sin(heading), np.mod(heading, 2 * math.pi)], axis=1)
        return self.grid.snap(pose.reshape(-1, 3))

    def modelled_object(self, cell: int) -> tuple[float, float]:
        """Where the model puts the object for target ``cell``: dead ahead of a robot on that node,
        touching it (or ``standoff`` beyond) [mm]."""
        x, y, th = _node(self.grid, cell)
        d = self.params.contact_distance + self.standoff
        return (x + d * math.cos(th), y + d * math.sin(th))


def _node(grid: Grid, cell: int) -> tuple[float, float, float]:
    idx = grid.unravel(np.array([cell]))[0]
    return tuple(float(a.nodes[i]) for a, i in zip(grid.axes, idx))  # type: ignore[return-value]


def _near(params: PhysicsParams, rx: np.ndarray, ry: np.ndarray, ox: float, oy: float) -> np.ndarray:
    """Robots that may touch the object within one step (a gap below any motion's travel)."""
    gap = np.hypot(rx - ox, ry - oy) - params.contact_distance
    return np.asarray(gap < 2.0 * STEP_LENGTH + params.contact_tolerance)


def step_near_object(
    params: PhysicsParams, rx: np.ndarray, ry: np.ndarray, th: np.ndarray, ox: float, oy: float, actions: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``step_bodies`` of robots (N,) around one object at (ox, oy): (x, y, theta in [0, 2 pi), moved (N,)).

    Far robots take one exact arc, near ones the contact substeps: split so that the far majority
    does not wait on the near ones' substeps (each element's result is what it gets alone)."""
    motions = make_motions(params)
    n = rx.shape[0]
    x1, y1, th1 = np.empty(n), np.empty(n), np.empty(n)
    moved = np.zeros(n, dtype=bool)
    near = _near(params, rx, ry, ox, oy)
    for mask in (near, ~near):
        if not mask.any():
            continue
        m = int(mask.sum())
        ox0, oy0 = np.full(m, ox), np.full(m, oy)
        wl, wr = motions[actions[mask], 0], motions[actions[mask], 1]
        r = step_bodies(rx[mask], ry[mask], th[mask], ox0, oy0, wl, wr, params)
        x1[mask], y1[mask], th1[mask] = r[0], r[1], np.mod(r[2], 2 * math.pi)
        moved[mask] = np.hypot(r[3] - ox0, r[4] - oy0) > SHOVE_TOLERANCE
    return x1, y1, th1, moved


def free_arcs(params: PhysicsParams, theta_nodes: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The robot's step from the origin at each heading node and motion with no object in reach:
    (dx, dy, new heading in [0, 2 pi)), each (n_theta, A). ``step_bodies`` of a robot out of the
    object's reach is one exact arc, x + chord cos(mid), so a robot at (x, y) lands at
    (x + dx, y + dy) to the last bit (translation invariance; ``tests/test_planners_workspace.py``)."""
    motions = make_motions(params)
    th, act = np.meshgrid(theta_nodes, np.arange(motions.shape[0]), indexing="ij")
    far = np.full(th.shape, 1e6)  # the object out of reach of every motion [mm]
    zero = np.zeros(th.shape)
    r = step_bodies(zero, zero, th, far, far, motions[act, 0], motions[act, 1], params)
    return r[0], r[1], np.mod(r[2], 2 * math.pi)


@dataclass(frozen=True, eq=False)
class FreeSteps:
    """Every node's step with the object out of reach, for one problem (the same for every
    target cell): snapped successor (S, A) int64 where the step stays inside, and whether it
    leaves the workspace (S, A) bool."""

    successors: np.ndarray
    outside: np.ndarray


def free_steps(problem: WorkspaceApproachProblem) -> FreeSteps:
    """``FreeSteps`` of ``problem``: each node's translated free arc (``free_arcs``), snapped."""
    g, params = problem.grid, problem.params
    nodes = g.node_coords()
    theta_index = g.unravel(np.arange(g.size))[:, 2]
    dx, dy, dth = free_arcs(params, g.axes[2].nodes)
    x1 = nodes[:, 0, None] + dx[theta_index]
    y1 = nodes[:, 1, None] + dy[theta_index]
    th1 = dth[theta_index]
    out = np.asarray(outside_workspace(x1.ravel(), y1.ravel(), params), dtype=bool).reshape(x1.shape)
    succ = np.full(x1.shape, g.size, dtype=np.int64)
    succ[~out] = g.snap(np.stack([x1[~out], y1[~out], th1[~out]], axis=1))
    return FreeSteps(succ, out)


def build_workspace_approach_mdp(
    problem: WorkspaceApproachProblem, cell: int, free: FreeSteps | None = None
) -> MDPBuild:
    """The snapped approach MDP towards target node ``cell`` (terminal, value 0), object modelled
    by ``problem.modelled_object(cell)``; states in flat-index order, actions the 20 motions.

    Out of the object's reach a step is a translated arc (``free``: ``free_steps(problem)``,
    computed here if not given: a planner computes it once for all its cells); the nodes near
    the object take the physics' contact steps."""
    g, params, costs = problem.grid, problem.params, problem.costs
    if not (0 <= int(cell) < g.size):
        raise ValueError(f"target cell {cell!r} outside the grid's {g.size} nodes")
    free = free if free is not None else free_steps(problem)
    n_actions = make_motions(params).shape[0]
    if free.successors.shape != (g.size, n_actions) or free.outside.shape != (g.size, n_actions):
        raise ValueError(f"free steps of shape {free.successors.shape} do not fit the problem's {(g.size, n_actions)}")
    ox, oy = problem.modelled_object(int(cell))
    nodes = g.node_coords()
    out = free.outside.copy()
    moved = np.zeros_like(out)
    succ = free.successors.copy()
    near = np.flatnonzero(_near(params, nodes[:, 0], nodes[:, 1], ox, oy))
    if near.size:  # every (near node, action) pair in one call of the physics
        rows = np.repeat(near, n_actions)
        acts = np.tile(np.arange(n_actions), near.size)
        xn, yn, thn, mn = step_near_object(params, nodes[rows, 0], nodes[rows, 1], nodes[rows, 2], ox, oy, acts)
        on = np.asarray(outside_workspace(xn, yn, params), dtype=bool).reshape(-1)
        out[rows, acts], moved[rows, acts] = on, mn
        ok = ~(on | mn)
        succ[rows, acts] = g.size
        succ[rows[ok], acts[ok]] = g.snap(np.stack([xn[ok], yn[ok], thn[ok]], axis=1))
    fail = out | moved
    succ[fail] = g.size
    status = np.where(fail, FAILURE, INTERIOR).astype(np.int8)
    cost = np.full(out.shape, costs.step)
    cost[out & ~moved] += costs.failure
    cost[moved] += costs.shove
    status[int(cell)], cost[int(cell)], succ[int(cell)] = SUCCESS, 0.0, g.size
    terminal = np.zeros(g.size, dtype=bool)
    terminal[int(cell)] = True
    mdp = TabularMDP(succ.astype(np.int32)[None], None, cost.astype(np.float32))
    return MDPBuild(mdp, status, terminal)


class WorkspaceApproachPlanner(ActingPlanner):
    """The paper-frame approach planner: one solved snapped DP per target cell, on demand.

    Answers for batches of world states (robot x, y, theta, object x, y, goal x, y) [mm, rad],
    each row towards its own target cell: ``value`` (the node's value: the snapped model's cost to
    go [steps], 0 at the target, ``costs.failure`` outside the grid), ``cell_action``,
    ``q_values`` / ``lookahead_action``, ``action(act, ...)``, ``at_target``. ``tables_solved``
    counts the DPs solved or loaded by this planner (a changed target cell is a new one).
    """

    scheme = "snap"
    interpolation = "snap"

    def __init__(
        self,
        problem: WorkspaceApproachProblem | None = None,
        tol: float = DEFAULT_TOL,
        cache_dir: Path | None = None,
        progress: bool = True,
    ) -> None:
        self.problem = problem or WorkspaceApproachProblem()
        self.grid = self.problem.grid
        self.motions = make_motions(self.problem.params)
        self.tol = tol
        self.cache_dir = cache_dir
        self.progress = progress
        # The solved tables in memory: row k of ``_values`` / ``_policy`` is the table of cell
        # ``_cell_in_slot[k]``, ``_slot_of[cell]`` its row (-1: not in memory), so a batch's
        # lookups are one gather over (row, node) pairs; MEMO_TABLES rows, the least recently used
        # one replaced (a batch needing more distinct cells than there are rows grows the store
        # by a quarter at a time; it never shrinks).
        size = self.grid.size
        self._slot_of = np.full(size, -1, dtype=np.int64)
        self._values: np.ndarray = np.empty((0, size), dtype=STORE_VALUES)
        self._policy = np.empty((0, size), dtype=np.int8)
        self._cell_in_slot = np.empty(0, dtype=np.int64)
        self._last_used = np.empty(0, dtype=np.int64)
        self._used = 0
        self._tick = 0
        self.tables_solved = 0
        self.build_seconds = 0.0  # build + solve time of the tables this planner built (not loaded) [s]
        self._free: FreeSteps | None = None  # free_steps(problem), made with the first table built

    def describe(self) -> dict[str, Any]:
        """What every table of this planner is made from (its cache key without the target cell)."""
        return {
            **self.problem.describe(),
            "scheme": self.scheme,
            "motions": self.motions,
            "tol": self.tol,
            "preference": action_preference(self.scheme),
        }

    def table(self, cell: int) -> tuple[np.ndarray, np.ndarray]:
        """(values (S,) float32 [steps], policy (S,) int8) of the DP towards target node ``cell``
        (the snapped values are whole steps or inf: float32 holds them exactly); copies."""
        (slot,) = self._slots(np.array([int(cell)], dtype=np.int64))
        return self._values[slot].astype(np.float32), self._policy[slot].copy()

    def _solved(self, cell: int) -> tuple[np.ndarray, np.ndarray]:
        """The table of ``cell`` from the disk cache, or built, solved and stored there."""

        def make() -> dict[str, np.ndarray]:
            t0 = time.perf_counter()
            if self._free is None:
                self._free = free_steps(self.problem)
            built = build_workspace_approach_mdp(self.problem, cell, self._free)
            sol = solve(built.mdp, tol=self.tol, action_order=action_preference(self.scheme))
            self.build_seconds += time.perf_counter() - t0
            return {"values": sol.values.astype(np.float32), "policy": sol.policy.astype(np.int8)}

        description = {**self.describe(), "target_cell": cell}  # deflated: about 10 KB, 127 KB uncompressed
        arrays, _ = cached_arrays("approach-ws", description, make, self.cache_dir, ("values", "policy"), compress=True)
        values, policy = arrays["values"], arrays["policy"]
        if values.shape != (self.grid.size,) or policy.shape != (self.grid.size,):
            raise ValueError(f"workspace approach table of cell {cell}: wrong shape {values.shape}, {policy.shape}")
        self.tables_solved += 1
        return np.asarray(values, dtype=np.float32), np.asarray(policy, dtype=np.int8)

    def _slots(self, cells: np.ndarray) -> np.ndarray:
        """The memory row (N,) of each target cell's table, loading or solving the missing ones."""
        self._tick += 1
        slots = self._slot_of[cells]
        self._last_used[slots[slots >= 0]] = self._tick  # this batch's rows are not replaced
        for cell in np.unique(cells[slots < 0]):
            values, policy = self._solved(int(cell))
            if self._values.dtype != np.float32:
                with np.errstate(over="ignore"):  # a value beyond float16's range is not exact: widen
                    exact = np.array_equal(values.astype(self._values.dtype), values)
                if not exact:
                    self._widen()
            slot = self._free_slot()
            self._values[slot], self._policy[slot] = values, policy
            old = self._cell_in_slot[slot]
            if old >= 0:
                self._slot_of[old] = -1
            self._cell_in_slot[slot], self._slot_of[cell], self._last_used[slot] = cell, slot, self._tick
        return self._slot_of[cells] if (slots < 0).any() else slots

    def _free_slot(self) -> int:
        """A row for one more table: an unused one, else the least recently used row of an earlier
        batch, else a new one (when this batch uses every row). The first table allocates
        MEMO_TABLES rows with ``np.empty``: the OS backs only the pages written, so the rows cost
        memory as they fill, and nothing is copied as they do."""
        rows = self._values.shape[0]
        if self._used == rows:
            lru = int(np.argmin(self._last_used)) if rows else -1
            if rows == 0 or self._last_used[lru] == self._tick:
                grow = MEMO_TABLES if rows == 0 else max(1, rows // 4)
                size = self.grid.size
                values = np.empty((rows + grow, size), self._values.dtype)
                policy = np.empty((rows + grow, size), np.int8)
                values[:rows], policy[:rows] = self._values, self._policy  # nothing to copy at the first
                self._values, self._policy = values, policy
                self._cell_in_slot = np.concatenate([self._cell_in_slot, np.full(grow, -1, np.int64)])
                self._last_used = np.concatenate([self._last_used, np.zeros(grow, np.int64)])
            else:
                return lru
        self._used += 1
        return self._used - 1

    def _widen(self) -> None:
        """The store's values as float32 from now on (the rows filled so far copied, exactly)."""
        values = np.empty(self._values.shape, np.float32)
        values[: self._used] = self._values[: self._used]
        self._values = values

    # -- states ------------------------------------------------------------------------------

    @staticmethod
    def _arrays(*values: Any) -> list[np.ndarray]:
        return list(np.broadcast_arrays(*(np.atleast_1d(np.asarray(v, dtype=np.float64)) for v in values)))

    def target_cells(self, rx: Any, ry: Any, th: Any, ox: Any, oy: Any, gx: Any, gy: Any) -> np.ndarray:
        """The target cell (N,) of each state: the node of the pre-push pose behind its object."""
        s = self._arrays(rx, ry, th, ox, oy, gx, gy)
        return self.problem.target_cell(s[3], s[4], s[5], s[6])

    def _robot_coords(self, rx: np.ndarray, ry: np.ndarray, th: np.ndarray) -> np.ndarray:
        return np.stack([rx, ry, np.mod(th, 2 * math.pi)], axis=1)

    def at_target(self, rx: Any, ry: Any, th: Any, ox: Any, oy: Any, gx: Any, gy: Any) -> np.ndarray:
        """True where the robot's node is its target cell (the approach's end)."""
        s = self._arrays(rx, ry, th, ox, oy, gx, gy)
        cells = self.problem.target_cell(s[3], s[4], s[5], s[6])
        coords = self._robot_coords(s[0], s[1], s[2])
        return np.asarray(self.grid.contains(coords) & (self.grid.snap(coords, CELL_TIE_TOLERANCE) == cells))

    def _values_at(self, coords: np.ndarray, cells: np.ndarray) -> np.ndarray:
        """The node value of each robot pose (N, 3) towards its target cell; failure cost off the grid."""
        nodes = self.grid.snap(coords, CELL_TIE_TOLERANCE)
        slots = self._slots(cells)  # first: it may replace the store
        out = self._values[slots, nodes].astype(np.float64)
        out[~self.grid.contains(coords)] = self.problem.costs.failure
        out[nodes == cells] = 0.0
        return out

    def value(self, rx: Any, ry: Any, th: Any, ox: Any, oy: Any, gx: Any, gy: Any) -> np.ndarray:
        """V_approach [steps] of the state's node towards its target cell (the snapped model's)."""
        s = self._arrays(rx, ry, th, ox, oy, gx, gy)
        cells = self.problem.target_cell(s[3], s[4], s[5], s[6])
        return self._values_at(self._robot_coords(s[0], s[1], s[2]), cells)

    def cell_action(self, rx: Any, ry: Any, th: Any, ox: Any, oy: Any, gx: Any, gy: Any) -> np.ndarray:
        """The action stored at each robot's node in the DP of its current target cell."""
        s = self._arrays(rx, ry, th, ox, oy, gx, gy)
        cells = self.problem.target_cell(s[3], s[4], s[5], s[6])
        nodes = self.grid.snap(self._robot_coords(s[0], s[1], s[2]), CELL_TIE_TOLERANCE)
        slots = self._slots(cells)  # first: it may replace the store
        return self._policy[slots, nodes].astype(np.int64)

    def q_values(self, rx: Any, ry: Any, th: Any, ox: Any, oy: Any, gx: Any, gy: Any) -> np.ndarray:
        """(N, A): each motion simulated exactly from the state (the real object), then step cost plus
        the failure or shove cost, or the node value of the successor towards the same target cell."""
        s = self._arrays(rx, ry, th, ox, oy, gx, gy)
        n, na = s[0].shape[0], self.motions.shape[0]
        cells = np.repeat(self.problem.target_cell(s[3], s[4], s[5], s[6]), na)
        rep = [np.repeat(v, na) for v in s[:5]]
        acts = np.tile(np.arange(na), n)
        params, costs = self.problem.params, self.problem.costs
        r = step_bodies(rep[0], rep[1], rep[2], rep[3], rep[4], self.motions[acts, 0], self.motions[acts, 1], params)
        moved = np.hypot(r[3] - rep[3], r[4] - rep[4]) > SHOVE_TOLERANCE
        out = np.asarray(outside_workspace(r[0], r[1], params), dtype=bool).reshape(-1)
        q = np.full(n * na, costs.step)
        q[moved] += costs.shove
        q[out & ~moved] += costs.failure
        ok = ~moved & ~out
        if ok.any():
            q[ok] += self._values_at(self._robot_coords(r[0][ok], r[1][ok], r[2][ok]), cells[ok])
        return q.reshape(n, na)


class WorkspaceApproachPolicy(ApproachPlannerPolicy):
    """The paper-frame approach planner as a policy (stateless; ``predict`` as every planner policy)."""

    def __init__(self, approach: WorkspaceApproachPlanner, act: str = "cell") -> None:
        super().__init__(act)
        self.approach = approach
