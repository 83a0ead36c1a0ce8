"""Value iteration on tabulated MDPs (the paper's Algorithm 1 with its errata fixed), made fast.

Costs are minimized (the paper's "cost" is its reward times -1) with the optimal Bellman
backup (docs/planners.md, "Value iteration, fast")::

    V(s) <- min_a [ C(s, a) + gamma * sum_k w(s, a, k) V(c(s, a, k)) ]

using V(s') (not V(s)) and no policy sum. A ``TabularMDP`` stores, for every state and action, K
successor nodes with weights (K = 1 for the paper's snapped, deterministic scheme; the corners of
an interpolation for the semi-Lagrangian scheme). Index ``S`` (one past the last state) is an
absorbing sink of value 0: terminal transitions (success, failure, contact loss) go there and carry
their whole cost in ``C``.

Solvers, all stopping on the max-norm change of V (``tol``) and returning a ``Solution``:

- ``solve(mdp, method="auto")``: ``"dial"`` for deterministic MDPs whose non-terminal steps all
  cost the same (an exact label-correcting shortest-path solve in increasing value order: every
  state is settled once), ``"compiled"`` otherwise.
- ``"ordered"``: Gauss-Seidel in place, from an upper bound, states renumbered in increasing
  order of the ``"dial"`` solution of the MDP's most likely successors (so that values propagate
  through the whole grid within one sweep), each full sweep followed by a few sweeps of the
  greedy policy alone; numpy over blocks of states, the readable reference.
- ``"compiled"``: the same algorithm with each sweep one numba-compiled loop over the states
  (fresh values used at once, the min over actions fused in the loop), about 3x faster.
- ``"jacobi"``: plain vectorized synchronous sweeps from V = 0 (for tests and comparison).
- ``pushenv_planners.baseline.baseline_value_iteration(P, R)``: the reference, Jacobi sweeps written with
  scipy.sparse on the MDP-toolbox convention (``pushenv_planners.baseline.to_sparse`` exports any
  ``TabularMDP`` to it).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from pushenv_planners.sweeps import full_sweep, greedy, policy_sweep, renumber, shortest_values

__all__ = [
    "TabularMDP",
    "Solution",
    "solve",
    "bellman_backup",
    "greedy_policy",
    "argmin_preferring",
    "SOLVERS",
]

SOLVERS = ("auto", "dial", "compiled", "ordered", "jacobi")
FLOAT32_MIN_TOL = 1e-4  # [steps] the ordered solver sweeps in float32 at tolerances from here up


@dataclass(frozen=True, eq=False)
class TabularMDP:
    """A finite MDP with K successor nodes per (state, action); index ``n_states`` is the sink.

    successors: int32 (K, S, A), values in [0, S]; weights: float32 (K, S, A) summing to 1 over K,
    or None when K = 1 (deterministic); costs: float32 (S, A) [steps].
    """

    successors: np.ndarray
    weights: np.ndarray | None
    costs: np.ndarray
    gamma: float = 1.0

    def __post_init__(self) -> None:
        succ, costs = self.successors, self.costs
        if succ.ndim != 3:
            raise ValueError(f"successors must have shape (K, S, A), got {succ.shape}")
        k, s, a = succ.shape
        if costs.shape != (s, a):
            raise ValueError(f"costs must have shape (S, A) = {(s, a)}, got {costs.shape}")
        if self.weights is None and k != 1:
            raise ValueError("weights are required when there is more than one successor per action")
        if self.weights is not None and self.weights.shape != succ.shape:
            raise ValueError(f"weights must have the shape of successors {succ.shape}, got {self.weights.shape}")
        if not (0.0 < self.gamma <= 1.0):
            raise ValueError(f"gamma must be in (0, 1], got {self.gamma!r}")

    @property
    def n_states(self) -> int:
        return int(self.successors.shape[1])

    @property
    def n_actions(self) -> int:
        return int(self.successors.shape[2])

    @property
    def n_corners(self) -> int:
        return int(self.successors.shape[0])

    @property
    def deterministic(self) -> bool:
        return self.weights is None

    def nbytes(self) -> int:
        w = 0 if self.weights is None else self.weights.nbytes
        return int(self.successors.nbytes + w + self.costs.nbytes)


@dataclass(frozen=True, eq=False)
class Solution:
    """Result of a solve: values (S,) float64 [steps], greedy policy (S,) int16, and how it went."""

    values: np.ndarray
    policy: np.ndarray
    sweeps: int  # full Bellman sweeps over all states (including the final check)
    residual: float  # max |T V - V| of the last sweep
    seconds: float
    method: str


def _padded(values: np.ndarray) -> np.ndarray:
    v = np.empty(values.shape[0] + 1, dtype=np.float64)
    v[:-1] = values
    v[-1] = 0.0
    return v


def _q_rows(mdp: TabularMDP, v_ext: np.ndarray, rows: Any = slice(None)) -> np.ndarray:
    """Q-values (n, A) of the given state rows against the padded value vector ``v_ext``."""
    succ = mdp.successors
    q = np.zeros(mdp.costs[rows].shape, dtype=np.float64)
    if mdp.weights is None:
        q += v_ext[succ[0][rows]]
    else:
        for k in range(mdp.n_corners):
            q += v_ext[succ[k][rows]] * mdp.weights[k][rows]
    if mdp.gamma != 1.0:
        q *= mdp.gamma
    q += mdp.costs[rows]
    return q


def bellman_backup(mdp: TabularMDP, values: np.ndarray) -> np.ndarray:
    """One synchronous backup T V (S,)."""
    return _q_rows(mdp, _padded(values)).min(axis=1)


def argmin_preferring(q: np.ndarray, order: np.ndarray | None = None) -> np.ndarray:
    """Row-wise argmin of q (N, A); ties go to the action that comes first in ``order``."""
    if order is None:
        return np.argmin(q, axis=1)
    order = np.asarray(order, dtype=np.int64)
    return order[np.argmin(q[:, order], axis=1)]


def greedy_policy(
    mdp: TabularMDP, values: np.ndarray, order: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """(policy (S,) int16, T V (S,)): the greedy action of every state; ties broken by ``order``
    (a preference list of the actions; lowest index first if None)."""
    q = _q_rows(mdp, _padded(values))
    policy = argmin_preferring(q, order).astype(np.int16)
    return policy, np.take_along_axis(q, policy[:, None].astype(np.int64), axis=1)[:, 0]


def _finish(
    mdp: TabularMDP, values: np.ndarray, sweeps: int, t0: float, method: str, order: np.ndarray | None = None
) -> Solution:
    policy, backed = greedy_policy(mdp, values, order)
    finite = np.isfinite(values)
    residual = float(np.max(np.abs(backed[finite] - values[finite]), initial=0.0))
    return Solution(values, policy, sweeps + 1, residual, time.perf_counter() - t0, method)


# -- solvers -------------------------------------------------------------------------------------


def _jacobi(mdp: TabularMDP, tol: float, max_sweeps: int, init: np.ndarray | None) -> tuple[np.ndarray, int]:
    v = np.zeros(mdp.n_states) if init is None else init.astype(np.float64).copy()
    for sweep in range(1, max_sweeps + 1):
        new = bellman_backup(mdp, v)
        change = float(np.max(np.abs(new - v)))
        v = new
        if change < tol:
            return v, sweep
    raise RuntimeError(f"Jacobi value iteration did not converge to {tol} in {max_sweeps} sweeps")


def _unit_step_cost(mdp: TabularMDP, successors: np.ndarray) -> float | None:
    """The common cost of every non-terminal transition, or None if they differ (or gamma < 1)."""
    if mdp.gamma != 1.0:
        return None
    internal = successors != mdp.n_states
    if not internal.any():
        return 1.0
    c = mdp.costs[internal]
    lo, hi = float(c.min()), float(c.max())
    if lo <= 0 or hi != lo:
        return None
    return lo


def _dial(successors: np.ndarray, costs: np.ndarray, step: float) -> tuple[np.ndarray, int]:
    """Exact values of a deterministic MDP whose non-terminal transitions all cost ``step`` > 0.

    Dijkstra from every state's cheapest exit on the reversed graph (``sweeps.shortest_values``,
    compiled): a label is final when it is the least open one, any improvement adding at least
    ``step``. Terminal transitions (to the sink) may cost anything >= 0. Returns (values, states
    settled).
    """
    successors = np.ascontiguousarray(successors, dtype=np.int32)
    if successors.size and (successors.min() < 0 or successors.max() > successors.shape[0]):
        raise ValueError(f"successors must lie in [0, {successors.shape[0]}] (the last: the sink)")
    values, settled = shortest_values(successors, costs, float(step))
    return values, int(settled)


def _most_likely(mdp: TabularMDP) -> np.ndarray:
    """Deterministic (S, A) successors: each action's heaviest corner (the snapped successor)."""
    if mdp.weights is None:
        return mdp.successors[0]
    # A loop over the K corners, not np.argmax(axis=0) (a strided reduction, ~10x slower); ties
    # go to the first corner like argmax.
    best = mdp.weights[0].copy()
    succ = mdp.successors[0].copy()
    for k in range(1, mdp.n_corners):
        heavier = mdp.weights[k] > best
        best[heavier] = mdp.weights[k][heavier]
        succ[heavier] = mdp.successors[k][heavier]
    return succ


def _exit_bound(mdp: TabularMDP) -> np.ndarray:
    """An upper bound on V: the cheapest immediate exit of each state (a large number if none)."""
    terminal = (mdp.successors == mdp.n_states).all(axis=0)
    bound = np.where(terminal, mdp.costs, np.inf).min(axis=1).astype(np.float64)
    big = float(np.max(mdp.costs)) * (mdp.n_states + 1)
    bound[~np.isfinite(bound)] = big
    return bound


def _value_order(mdp: TabularMDP) -> np.ndarray:
    """The states (S,) in increasing order of the exact solution of the most-likely-successor
    graph (the snapped model: a good guess of the order in which values settle); the identity if
    that graph's steps do not all cost the same."""
    succ1 = _most_likely(mdp)
    step = _unit_step_cost(mdp, succ1)
    if step is None:
        return np.arange(mdp.n_states)
    hint, _ = _dial(succ1, mdp.costs, step)
    return np.argsort(hint, kind="stable")


def _ordered(
    mdp: TabularMDP, tol: float, max_sweeps: int, init: np.ndarray | None, blocks: int, eval_sweeps: int = 10
) -> tuple[np.ndarray, int]:
    """Gauss-Seidel in place in a good order, with optimistic policy evaluation between sweeps.

    States are renumbered once in increasing order of the exact solution of the MDP's
    most-likely-successor graph (``_dial``: the snapped model, a good guess of the order in which
    values settle), so that an in-place sweep over contiguous blocks uses values updated earlier
    in the same sweep: information crosses the grid in one sweep instead of one cell per sweep.
    Started from an upper bound (the cheapest immediate exit), each full sweep (min over actions)
    is followed by up to ``eval_sweeps`` cheap in-place sweeps of the current greedy policy alone
    (one action per state: 1/A of the reads). Stops when a full sweep changes no value by ``tol``
    or more. Returns (values, full sweeps).
    """
    n, k = mdp.n_states, mdp.n_corners
    order = _value_order(mdp)
    inverse = np.empty(n + 1, dtype=np.int32)
    inverse[order] = np.arange(n, dtype=np.int32)
    inverse[n] = n
    # (K, S, A) in the new numbering; C-contiguous (fancy indexing after a slice may not be).
    succ = np.ascontiguousarray(inverse[mdp.successors[:, order, :]])
    weights = None if mdp.weights is None else np.ascontiguousarray(mdp.weights[:, order, :])
    costs = np.ascontiguousarray(mdp.costs[order])
    start = _exit_bound(mdp) if init is None else np.asarray(init, dtype=np.float64)
    # Sweeps in float32 like the tables (a third of the time of float64 gathers) when the
    # tolerance allows it: float32 rounding of values below ~1e4 steps stays under 1e-4 * tol
    # scale; the residual of the result is computed in float64 by ``_finish``.
    dtype = np.float32 if tol >= FLOAT32_MIN_TOL else np.float64
    v = _padded(start[order]).astype(dtype)
    gamma = dtype(mdp.gamma)
    costs = costs.astype(dtype)
    bounds = np.linspace(0, n, min(blocks, n) + 1).astype(np.int64)
    slices = [slice(int(lo), int(hi)) for lo, hi in zip(bounds[:-1], bounds[1:]) if hi > lo]
    width = max(sl.stop - sl.start for sl in slices)
    q_buf = np.empty((width, mdp.n_actions), dtype=dtype)
    g_buf = np.empty((width, mdp.n_actions), dtype=dtype)
    policy = np.zeros(n, dtype=np.int64)
    for sweep in range(1, max_sweeps + 1):
        change = 0.0
        for sl in slices:
            rows = sl.stop - sl.start
            q, g = q_buf[:rows], g_buf[:rows]
            np.take(v, succ[0, sl], out=q)
            if weights is not None:
                q *= weights[0, sl]
                for j in range(1, k):
                    np.take(v, succ[j, sl], out=g)
                    g *= weights[j, sl]
                    q += g
            if mdp.gamma != 1.0:
                q *= gamma
            q += costs[sl]
            policy[sl] = np.argmin(q, axis=1)
            new = q.min(axis=1)
            change = max(change, float(np.max(np.abs(new - v[sl]))))
            v[sl] = new
        if change < tol:
            values = np.empty(n)
            values[order] = v[:-1]
            return values, sweep
        # Optimistic evaluation of the greedy policy, in place, same order.
        flat = np.arange(n, dtype=np.int64) * mdp.n_actions + policy  # (state, policy action) in S x A
        cols = np.take(succ.reshape(k, -1), flat, axis=1)
        w = None if weights is None else np.take(weights.reshape(k, -1), flat, axis=1)
        cost = np.take(costs.reshape(-1), flat)
        p_buf = np.empty((k, width), dtype=dtype)
        for _ in range(eval_sweeps):
            worst = 0.0
            for sl in slices:
                rows = sl.stop - sl.start
                gp = p_buf[:, :rows]
                np.take(v, cols[:, sl], out=gp)
                if w is None:
                    val = gp[0] * gamma
                else:
                    gp *= w[:, sl]
                    val = gp.sum(axis=0)
                    if mdp.gamma != 1.0:
                        val *= gamma
                val += cost[sl]
                worst = max(worst, float(np.max(np.abs(val - v[sl]))))
                v[sl] = val
            if worst < 0.25 * tol:
                break
    raise RuntimeError(f"ordered value iteration did not converge to {tol} in {max_sweeps} sweeps")


def _compiled(
    mdp: TabularMDP,
    tol: float,
    max_sweeps: int,
    init: np.ndarray | None,
    action_order: np.ndarray | None,
    eval_sweeps: int = 10,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """``_ordered``'s algorithm as compiled (numba) in-place loops; the default solver.

    The same renumbering (``_value_order``), start (the cheapest-exit upper bound) and stopping
    rule (a full sweep changes no value by ``tol`` or more) as ``_ordered``; each full sweep
    (``full_sweep``: every state reads the values updated earlier in the same sweep, the min over
    the actions fused in the loop) is followed by up to ``eval_sweeps`` in-place sweeps of its
    greedy policy alone (``policy_sweep``). Tables are renumbered into a state-major (S, A, K)
    layout so that a state's reads are contiguous; values are float64. Returns (values, greedy
    policy, T V of a final synchronous backup, full sweeps).
    """
    n, k = mdp.n_states, mdp.n_corners
    order = _value_order(mdp).astype(np.int64)
    inverse = np.empty(n + 1, dtype=np.int32)
    inverse[order] = np.arange(n, dtype=np.int32)
    inverse[n] = n
    weights = np.ones((1, n, mdp.n_actions), dtype=np.float32) if mdp.weights is None else mdp.weights
    succ, w, costs = renumber(
        np.ascontiguousarray(mdp.successors, dtype=np.int32),
        np.ascontiguousarray(weights, dtype=np.float32),
        np.ascontiguousarray(mdp.costs, dtype=np.float32),
        order,
        inverse,
    )
    start = _exit_bound(mdp) if init is None else np.asarray(init, dtype=np.float64)
    v = _padded(start[order])
    gamma = float(mdp.gamma)
    p_succ = np.empty((n, k), dtype=np.int32)
    p_w = np.empty((n, k), dtype=np.float32)
    p_cost = np.empty(n, dtype=np.float32)
    preference = np.arange(mdp.n_actions) if action_order is None else np.asarray(action_order, dtype=np.int64)
    for sweep in range(1, max_sweeps + 1):
        if full_sweep(v, succ, w, costs, gamma, p_succ, p_w, p_cost) < tol:
            policy, backed = greedy(v, succ, w, costs, gamma, preference)
            values, out_policy, out_backed = np.empty(n), np.empty(n, dtype=np.int16), np.empty(n)
            values[order], out_policy[order], out_backed[order] = v[:-1], policy, backed
            return values, out_policy, out_backed, sweep
        for _ in range(eval_sweeps):
            if policy_sweep(v, p_succ, p_w, p_cost, gamma) < 0.25 * tol:
                break
    raise RuntimeError(f"compiled value iteration did not converge to {tol} in {max_sweeps} sweeps")


def solve(
    mdp: TabularMDP,
    tol: float = 1e-3,
    method: str = "auto",
    max_sweeps: int = 100_000,
    init: np.ndarray | None = None,
    blocks: int = 128,
    action_order: np.ndarray | None = None,
) -> Solution:
    """Solve ``mdp`` to a max-norm change below ``tol`` [steps]; see the module docstring.

    ``action_order``: the preference among actions for the greedy policy's ties (which the
    snapped scheme's integer values have many of); lowest index first if None.
    """
    if method not in SOLVERS:
        raise ValueError(f"method must be one of {SOLVERS}, got {method!r}")
    if not (tol > 0 and math.isfinite(tol)):
        raise ValueError(f"tol must be a finite positive number, got {tol!r}")
    t0 = time.perf_counter()
    if method == "auto":
        method = "dial" if mdp.deterministic and _unit_step_cost(mdp, mdp.successors[0]) is not None else "compiled"
    if method == "dial":
        if not mdp.deterministic:
            raise ValueError("method 'dial' needs a deterministic MDP (one successor per action)")
        step = _unit_step_cost(mdp, mdp.successors[0])
        if step is None:
            raise ValueError("method 'dial' needs gamma = 1 and one positive cost for every non-terminal step")
        values, _ = _dial(mdp.successors[0], mdp.costs, step)
        return _finish(mdp, values, 0, t0, "dial", action_order)
    if method == "jacobi":
        values, sweeps = _jacobi(mdp, tol, max_sweeps, init)
    elif method == "compiled":
        values, policy, backed, sweeps = _compiled(mdp, tol, max_sweeps, init, action_order)
        finite = np.isfinite(values)
        residual = float(np.max(np.abs(backed[finite] - values[finite]), initial=0.0))
        return Solution(values, policy, sweeps + 1, residual, time.perf_counter() - t0, "compiled")
    else:
        values, sweeps = _ordered(mdp, tol, max_sweeps, init, blocks)
    return _finish(mdp, values, sweeps, t0, method, action_order)
