"""The discretized approach and push MDPs, built by pushenv's own physics on whole grid arrays.

Two problems (paper §3.2-3.3), each a frozen dataclass of everything that shapes its table:

- ``PushProblem``: robot in push contact, state (x_r, y_r, theta, phi) with the object touching
  at bearing phi. ``frame="absolute"``: Table 1's grid in workspace coordinates with a fixed goal
  (the paper's problem; leaving the workspace is a failure). ``frame="goal"``: coordinates
  relative to the goal centre, folded by the reflections of the square goal into the quadrant
  x, y <= 0 (any goal: translation invariance, plus the square's mirror symmetries; the walls are
  not modelled, leaving the grid's 250 mm box around the goal is the failure).
- ``ApproachProblem``: robot pose (x, y, theta) in the object's frame, rotated so that the goal
  lies along +x (any object and goal: translation and rotation invariance; walls not modelled).
  Target: the pre-push pose (-(contact distance + standoff), 0, 0), within a box: behind the
  object (x < 0) with a surface gap from ``standoff`` to ``standoff + depth`` (one 10 mm step by
  default, so that a robot moving 10 mm per step can always enter it without driving into the
  object), |y| and |theta| within half a cell. Moving the object during an approach step (shoving it) is a failure.

Transitions (``classify_push`` / ``classify_approach``, shared with the policies' lookahead) call
``pushenv.physics.step_bodies`` and ``contact_state``. Outcomes, in priority order: success (object
centre in the goal / robot in the target box), failure (leaving the workspace or grid, shoving),
contact loss (push only: not in push contact after the step, the end of contact mode), else an
interior successor. Costs (``Costs``): ``step`` per motion (time, the paper's objective) plus the
exit cost of the outcome; terminal transitions go to the sink of the ``TabularMDP``.

Schemes: ``"snap"`` (the paper's: the successor's nearest node, deterministic int32 table) and
``"interp"`` (semi-Lagrangian: the successor's interpolation corners and weights, Kuhn simplices
by default: d + 1 corners).

The push dynamics are translation invariant, so the build steps one representative per
(theta, phi, motion) with ``step_bodies`` and translates it to every (x, y) node (the success and
failure tests run on the translated absolute states). ``tests/test_planners_mdp.py`` checks that the
table equals a direct ``step_bodies`` call on grid states.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from tqdm.auto import tqdm

from pushenv.motions import STEP_LENGTH, make_motions
from pushenv.physics import (
    PhysicsParams,
    contact_state,
    object_in_goal,
    outside_workspace,
    relative_angle,
    step_bodies,
    wrap_angle,
)
from pushenv.scenarios import PAPER_GOAL
from pushenv_planners.grid import INTERPOLATIONS, Axis, Grid, table1_push_grid
from pushenv_planners.value_iteration import TabularMDP

__all__ = [
    "Costs",
    "PushProblem",
    "ApproachProblem",
    "SCHEMES",
    "PUSH_FRAMES",
    "INTERIOR",
    "SUCCESS",
    "FAILURE",
    "CONTACT_LOST",
    "goal_push_grid",
    "approach_grid",
    "push_coords",
    "approach_coords",
    "classify_push",
    "classify_approach",
    "build_push_mdp",
    "build_approach_mdp",
    "MDPBuild",
]

SCHEMES = ("snap", "interp")
PUSH_FRAMES = ("absolute", "goal")
INTERIOR, SUCCESS, FAILURE, CONTACT_LOST = 0, 1, 2, 3
SHOVE_TOLERANCE = 1e-6  # object displacement [mm] above which an approach step counts as shoving


@dataclass(frozen=True)
class Costs:
    """Costs [steps] of the planners' MDPs (the paper minimizes time: one per motion).

    - ``failure``: extra cost of leaving the workspace (absolute frame) or the grid, the env's
      failure cost (its 400-step limit), so that no failure looks better than a success.
    - ``contact_loss``: extra cost of leaving push mode (contact lost or ``|phi|`` beyond the
      grid's phi range); about what a re-approach and the start of a new push cost (100 steps).
    - ``shove``: extra cost of moving the object during an approach step (treated as a failure).
    """

    step: float = 1.0
    failure: float = 400.0
    contact_loss: float = 100.0
    shove: float = 400.0

    def __post_init__(self) -> None:
        for name in ("step", "failure", "contact_loss", "shove"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise ValueError(f"Costs.{name} must be a finite number >= 0, got {value!r}")
        if self.step <= 0:
            raise ValueError(f"Costs.step must be positive, got {self.step!r}")


def goal_push_grid(
    extent: float = 250.0, xy_divisions: int = 26, theta_divisions: int = 36, phi_divisions: int = 13
) -> Grid:
    """Push grid of the goal frame: robot offset from the goal in [-extent, 0]^2 mm (folded quadrant)."""
    # Theta nodes at 0, 10, ... deg: any goal direction is as likely, no start heading is special.
    return table1_push_grid(
        (-extent, 0.0), (-extent, 0.0), xy_divisions, theta_divisions, phi_divisions, theta_offset=0.0
    )


def approach_grid(extent: float = 360.0, xy_divisions: int = 73, theta_divisions: int = 36) -> Grid:
    """Approach grid in the object's frame: x, y in [-extent, extent] mm (10 mm by default), theta periodic.

    360 mm covers every robot-object offset inside the 250 mm workspace (its diagonal is 354 mm).
    """
    return Grid(
        (
            Axis("x", -extent, extent, xy_divisions),
            Axis("y", -extent, extent, xy_divisions),
            Axis("theta", 0.0, 2.0 * math.pi, theta_divisions, periodic=True),
        )
    )


def _describe_params(params: PhysicsParams) -> dict[str, float]:
    return params.as_dict()


@dataclass(frozen=True)
class PushProblem:
    """The push MDP's definition: grid, frame, goal (absolute frame), physics and costs."""

    grid: Grid = field(default_factory=table1_push_grid)
    frame: str = "absolute"
    goal: tuple[float, float] = PAPER_GOAL  # [mm], absolute frame only
    params: PhysicsParams = field(default_factory=PhysicsParams)
    costs: Costs = field(default_factory=Costs)

    def __post_init__(self) -> None:
        if not isinstance(self.grid, Grid) or self.grid.names != ("x", "y", "theta", "phi"):
            raise ValueError("PushProblem.grid must be a Grid with axes (x, y, theta, phi)")
        if self.frame not in PUSH_FRAMES:
            raise ValueError(f"PushProblem.frame must be one of {PUSH_FRAMES}, got {self.frame!r}")
        goal = tuple(float(v) for v in self.goal)
        if len(goal) != 2 or not all(math.isfinite(v) for v in goal):
            raise ValueError(f"PushProblem.goal must be two finite numbers [mm], got {self.goal!r}")
        object.__setattr__(self, "goal", goal)
        if self.frame == "goal" and (self.grid.axes[0].high > 0 or self.grid.axes[1].high > 0):
            raise ValueError("PushProblem with frame='goal' needs x, y axes within [-extent, 0] (see goal_push_grid)")

    def describe(self) -> dict[str, Any]:
        return {
            "kind": "push",
            "grid": self.grid.describe(),
            "frame": self.frame,
            "goal": list(self.goal) if self.frame == "absolute" else None,
            "params": _describe_params(self.params),
            "costs": vars(self.costs),
        }


@dataclass(frozen=True)
class ApproachProblem:
    """The approach MDP's definition, in the object's frame rotated so that the goal lies along +x."""

    grid: Grid = field(default_factory=approach_grid)
    standoff: float = 0.0  # smallest gap [mm] between the bodies at the pre-push pose
    depth: float | None = None  # the target box spans gaps [standoff, standoff + depth] [mm]; None: one x step
    tolerance_y: float | None = None  # half-width of the target box across the line [mm]; None: half a y step
    tolerance_theta: float | None = None  # half-width of the target heading range [rad]; None: half a step
    params: PhysicsParams = field(default_factory=PhysicsParams)
    costs: Costs = field(default_factory=Costs)

    def __post_init__(self) -> None:
        if not isinstance(self.grid, Grid) or self.grid.names != ("x", "y", "theta"):
            raise ValueError("ApproachProblem.grid must be a Grid with axes (x, y, theta)")
        if not (math.isfinite(self.standoff) and self.standoff >= 0):
            raise ValueError(f"ApproachProblem.standoff must be >= 0 mm, got {self.standoff!r}")
        if self.depth is None:
            object.__setattr__(self, "depth", self.grid.axes[0].step)
        if self.tolerance_y is None:
            object.__setattr__(self, "tolerance_y", 0.5 * self.grid.axes[1].step)
        if self.tolerance_theta is None:
            object.__setattr__(self, "tolerance_theta", 0.5 * self.grid.axes[2].step)
        for name in ("depth", "tolerance_y", "tolerance_theta"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"ApproachProblem.{name} must be positive, got {value!r}")

    @property
    def target(self) -> tuple[float, float, float]:
        """The pre-push pose in the frame: behind the object, facing the goal (+x) [mm, mm, rad]."""
        return (-(self.params.contact_distance + self.standoff), 0.0, 0.0)

    def describe(self) -> dict[str, Any]:
        return {
            "kind": "approach",
            "grid": self.grid.describe(),
            "standoff": self.standoff,
            "depth": self.depth,
            "tolerance_y": self.tolerance_y,
            "tolerance_theta": self.tolerance_theta,
            "params": _describe_params(self.params),
            "costs": vars(self.costs),
        }


# -- frames -------------------------------------------------------------------------------------


def push_coords(
    problem: PushProblem, rx: Any, ry: Any, th: Any, ox: Any, oy: Any, gx: Any, gy: Any
) -> tuple[np.ndarray, np.ndarray]:
    """Grid coordinates (N, 4) of world states and their mirror parity (N,) bool.

    phi is the object's bearing from the robot relative to its heading. In the goal frame a
    state with x > 0 (or y > 0) relative to the goal is reflected across the goal's axis; an odd
    number of reflections mirrors the motions (``pushenv.motions.MIRROR``).
    """
    rx, ry, th, ox, oy = (np.asarray(v, dtype=np.float64) for v in (rx, ry, th, ox, oy))
    phi = relative_angle(rx, ry, th, ox, oy)
    if problem.frame == "absolute":
        x, y, theta = rx, ry, th
        parity = np.zeros(rx.shape, dtype=bool)
    else:
        x = rx - gx
        y = ry - gy
        theta = np.asarray(th, dtype=np.float64)
        flip_x = x > 0
        x = np.where(flip_x, -x, x)
        theta = np.where(flip_x, math.pi - theta, theta)
        phi = np.where(flip_x, -phi, phi)
        flip_y = y > 0
        y = np.where(flip_y, -y, y)
        theta = np.where(flip_y, -theta, theta)
        phi = np.where(flip_y, -phi, phi)
        parity = flip_x ^ flip_y
    coords = np.stack(np.broadcast_arrays(x, y, np.mod(theta, 2.0 * math.pi), phi), axis=-1).reshape(-1, 4)
    return coords, np.broadcast_to(parity, coords.shape[:1]).copy()


def approach_coords(rx: Any, ry: Any, th: Any, ox: Any, oy: Any, gx: Any, gy: Any) -> np.ndarray:
    """Robot pose (N, 3) in the object's frame rotated so that the goal lies along +x."""
    rx, ry, th, ox, oy, gx, gy = (np.asarray(v, dtype=np.float64) for v in (rx, ry, th, ox, oy, gx, gy))
    alpha = np.arctan2(gy - oy, gx - ox)
    c, s = np.cos(alpha), np.sin(alpha)
    dx, dy = rx - ox, ry - oy
    coords = np.stack(np.broadcast_arrays(c * dx + s * dy, -s * dx + c * dy, np.mod(th - alpha, 2 * math.pi)), -1)
    return coords.reshape(-1, 3)


# -- outcomes -----------------------------------------------------------------------------------


def classify_push(
    problem: PushProblem, rx: Any, ry: Any, th: Any, ox: Any, oy: Any, gx: Any, gy: Any, pushing: Any
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Outcome of arriving at a world state in push mode: (status, cost, coords (N, 4), parity).

    ``pushing`` is ``contact_state(...)[1]`` of the state; the cost is the step's plus the exit cost.
    """
    coords, parity = push_coords(problem, rx, ry, th, ox, oy, gx, gy)
    params, costs = problem.params, problem.costs
    success = np.asarray(object_in_goal(ox, oy, gx, gy, params)).reshape(-1)
    inside = problem.grid.contains(coords)
    if problem.frame == "absolute":
        out = np.asarray(outside_workspace(rx, ry, params) | outside_workspace(ox, oy, params)).reshape(-1)
        failure = out | ~problem.grid.axes[0].contains(coords[:, 0]) | ~problem.grid.axes[1].contains(coords[:, 1])
    else:
        failure = ~problem.grid.axes[0].contains(coords[:, 0]) | ~problem.grid.axes[1].contains(coords[:, 1])
    lost = ~np.asarray(pushing, dtype=bool).reshape(-1) | ~inside
    status = np.full(coords.shape[0], INTERIOR, dtype=np.int8)
    status[lost] = CONTACT_LOST
    status[failure] = FAILURE
    status[success] = SUCCESS
    cost = np.full(coords.shape[0], costs.step, dtype=np.float64)
    cost[status == FAILURE] += costs.failure
    cost[status == CONTACT_LOST] += costs.contact_loss
    return status, cost, coords, parity


def classify_approach(problem: ApproachProblem, coords: np.ndarray, object_moved: Any) -> tuple[np.ndarray, np.ndarray]:
    """Outcome of an approach step ending at frame ``coords`` (N, 3): (status, cost)."""
    costs = problem.costs
    _, ty, tth = problem.target
    assert problem.depth is not None and problem.tolerance_y is not None and problem.tolerance_theta is not None
    gap = np.hypot(coords[:, 0], coords[:, 1]) - problem.params.contact_distance  # surface gap [mm]
    at_target = (
        (coords[:, 0] < 0.0)
        & (gap >= problem.standoff - 1e-6)
        & (gap <= problem.standoff + problem.depth + 1e-9)
        & (np.abs(coords[:, 1] - ty) <= problem.tolerance_y + 1e-9)
        & (np.abs(wrap_angle(coords[:, 2] - tth)) <= problem.tolerance_theta + 1e-9)
    )
    shove = np.asarray(object_moved, dtype=bool).reshape(-1)
    outside = ~problem.grid.contains(coords)
    status = np.full(coords.shape[0], INTERIOR, dtype=np.int8)
    status[outside] = FAILURE
    status[at_target] = SUCCESS
    status[shove] = FAILURE
    cost = np.full(coords.shape[0], costs.step, dtype=np.float64)
    cost[outside & ~at_target & ~shove] += costs.failure
    cost[shove] += costs.shove
    return status, cost


def in_approach_target(problem: ApproachProblem, coords: np.ndarray) -> np.ndarray:
    """True where frame coordinates (N, 3) lie in the target box around the pre-push pose."""
    status, _ = classify_approach(problem, coords, np.zeros(coords.shape[0], dtype=bool))
    return np.asarray(status == SUCCESS)


# -- tables -------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class MDPBuild:
    """A built MDP with the grid-node status of its successors (for reports and tests)."""

    mdp: TabularMDP
    status: np.ndarray  # int8 (S, A): outcome of each (state, action)
    terminal_states: np.ndarray  # bool (S,): states that are targets themselves (value 0)


def _encode(
    grid: Grid, scheme: str, interpolation: str, status: np.ndarray, coords: np.ndarray
) -> tuple[np.ndarray, np.ndarray | None]:
    """(K, N) int32 successors and (K, N) float32 weights (or None) for one batch of transitions."""
    sink = grid.size
    interior = status == INTERIOR
    if scheme == "snap":
        succ = np.full((1, status.shape[0]), sink, dtype=np.int32)
        succ[0, interior] = grid.snap(coords[interior])
        return succ, None
    corners, weights = grid.interpolation(coords[interior], interpolation)
    k = corners.shape[1]
    succ = np.full((k, status.shape[0]), sink, dtype=np.int32)
    w = np.zeros((k, status.shape[0]), dtype=np.float32)
    succ[:, interior] = corners.T
    w[:, interior] = weights.T
    w[0, ~interior] = 1.0
    return succ, w


def _check_scheme(scheme: str, interpolation: str) -> None:
    if scheme not in SCHEMES:
        raise ValueError(f"scheme must be one of {SCHEMES}, got {scheme!r}")
    if interpolation not in INTERPOLATIONS:
        raise ValueError(f"interpolation must be one of {INTERPOLATIONS}, got {interpolation!r}")


def _assemble(
    parts: list[tuple[np.ndarray, np.ndarray | None, np.ndarray, np.ndarray]], n_states: int
) -> tuple[np.ndarray, np.ndarray | None, np.ndarray, np.ndarray]:
    succ = np.stack([p[0] for p in parts], axis=2)  # (K, S, A)
    weights = None if parts[0][1] is None else np.stack([p[1] for p in parts], axis=2)  # type: ignore[misc]
    costs = np.stack([p[2] for p in parts], axis=1).astype(np.float32)
    status = np.stack([p[3] for p in parts], axis=1)
    assert succ.shape[1] == n_states
    return succ, weights, costs, status


def push_representatives(problem: PushProblem) -> dict[str, np.ndarray]:
    """One ``step_bodies`` call per (theta node, phi node, motion), robot starting at the origin.

    Returns arrays of shape (n_theta, n_phi, A): robot displacement (drx, dry), new heading,
    object position relative to the start (dox, doy) and the push-contact flag after the step.
    """
    g, params = problem.grid, problem.params
    motions = make_motions(params)
    th, ph, act = np.meshgrid(g.axes[2].nodes, g.axes[3].nodes, np.arange(len(motions)), indexing="ij")
    d = params.contact_distance
    ox, oy = d * np.cos(th + ph), d * np.sin(th + ph)
    zero = np.zeros_like(th)
    rx1, ry1, th1, ox1, oy1 = step_bodies(zero, zero, th, ox, oy, motions[act, 0], motions[act, 1], params)
    _, pushing = contact_state(rx1, ry1, th1, ox1, oy1, params)
    return {"drx": rx1, "dry": ry1, "theta": th1, "dox": ox1, "doy": oy1, "pushing": pushing}


def build_push_mdp(
    problem: PushProblem, scheme: str = "interp", interpolation: str = "kuhn", progress: bool = True
) -> MDPBuild:
    """The push MDP on ``problem.grid`` (states in flat-index order, actions = the 20 motions)."""
    _check_scheme(scheme, interpolation)
    g = problem.grid
    rep = push_representatives(problem)
    n_actions = rep["drx"].shape[-1]
    nodes = g.node_coords()
    it, ip = (g.unravel(np.arange(g.size))[:, i] for i in (2, 3))
    gx, gy = problem.goal if problem.frame == "absolute" else (0.0, 0.0)
    parts = []
    for a in tqdm(range(n_actions), desc=f"push MDP ({scheme})", disable=not progress, leave=False):
        x0, y0 = nodes[:, 0], nodes[:, 1]
        rx = x0 + rep["drx"][it, ip, a]
        ry = y0 + rep["dry"][it, ip, a]
        ox = x0 + rep["dox"][it, ip, a]
        oy = y0 + rep["doy"][it, ip, a]
        status, cost, coords, _ = classify_push(
            problem, rx, ry, rep["theta"][it, ip, a], ox, oy, gx, gy, rep["pushing"][it, ip, a]
        )
        succ, w = _encode(g, scheme, interpolation, status, coords)
        parts.append((succ, w, cost, status))
    succ, weights, costs, status = _assemble(parts, g.size)
    mdp = TabularMDP(succ, weights, costs)
    return MDPBuild(mdp, status, np.zeros(g.size, dtype=bool))


def approach_step(problem: ApproachProblem, coords: np.ndarray, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``step_bodies`` from frame poses (N, 3) with the object at the origin: (new coords (N, 3), moved (N,))."""
    params = problem.params
    motions = make_motions(params)
    n = coords.shape[0]
    out = np.empty((n, 3))
    moved = np.zeros(n, dtype=bool)
    x, y, th = coords[:, 0], coords[:, 1], coords[:, 2]
    gap = np.sqrt(x * x + y * y) - params.contact_distance
    # Far states take one exact arc; near ones the contact substeps. Split so that the far
    # majority does not loop over the near ones' substeps (step_bodies is per-element exact).
    near = gap < 2.0 * STEP_LENGTH + params.contact_tolerance  # > any motion's travel [mm]
    for mask in (near, ~near):
        if not mask.any():
            continue
        zero = np.zeros(int(mask.sum()))
        wl, wr = motions[actions[mask], 0], motions[actions[mask], 1]
        rx1, ry1, th1, ox1, oy1 = step_bodies(x[mask], y[mask], th[mask], zero, zero, wl, wr, params)
        out[mask, 0], out[mask, 1], out[mask, 2] = rx1, ry1, np.mod(th1, 2 * math.pi)
        moved[mask] = np.sqrt(ox1 * ox1 + oy1 * oy1) > SHOVE_TOLERANCE
    return out, moved


def build_approach_mdp(
    problem: ApproachProblem, scheme: str = "interp", interpolation: str = "multilinear", progress: bool = True
) -> MDPBuild:
    """The approach MDP on ``problem.grid``; nodes inside the target box are terminal (value 0)."""
    _check_scheme(scheme, interpolation)
    g = problem.grid
    nodes = g.node_coords()
    n_actions = len(make_motions(problem.params))
    terminal = in_approach_target(problem, nodes)
    parts = []
    for a in tqdm(range(n_actions), desc=f"approach MDP ({scheme})", disable=not progress, leave=False):
        coords, moved = approach_step(problem, nodes, np.full(g.size, a))
        status, cost = classify_approach(problem, coords, moved)
        status[terminal] = SUCCESS
        cost[terminal] = 0.0
        succ, w = _encode(g, scheme, interpolation, status, coords)
        parts.append((succ, w, cost, status))
    succ, weights, costs, status = _assemble(parts, g.size)
    return MDPBuild(TabularMDP(succ, weights, costs), status, terminal)
