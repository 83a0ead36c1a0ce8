"""The compiled (numba) loops of value iteration's ``"compiled"`` solver: the tables renumbered
state-major, one in-place Gauss-Seidel sweep with the min over actions fused, a sweep of a fixed
policy, and the greedy policy of the final values; and the exact shortest-path values of the
``"dial"`` solver. Arrays only (float32 tables, float64 values [steps]);
``pushenv_planners.value_iteration`` drives them.
"""

from __future__ import annotations

import heapq

import numba
import numpy as np


@numba.njit(cache=True, nogil=True)
def renumber(
    successors: np.ndarray, weights: np.ndarray, costs: np.ndarray, order: np.ndarray, inverse: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The tables in the new numbering (new state i is old state order[i]), state-major:
    successors int32 (S, A, K), weights float32 (S, A, K), costs float32 (S, A)."""
    k, n, n_actions = successors.shape
    succ = np.empty((n, n_actions, k), dtype=np.int32)
    w = np.empty((n, n_actions, k), dtype=np.float32)
    c = np.empty((n, n_actions), dtype=np.float32)
    for i in range(n):
        old = order[i]
        for a in range(n_actions):
            c[i, a] = costs[old, a]
            for j in range(k):
                succ[i, a, j] = inverse[successors[j, old, a]]
                w[i, a, j] = weights[j, old, a]
    return succ, w, c


@numba.njit(cache=True, nogil=True)
def full_sweep(
    v: np.ndarray,
    succ: np.ndarray,
    weights: np.ndarray,
    costs: np.ndarray,
    gamma: float,
    policy_succ: np.ndarray,
    policy_weights: np.ndarray,
    policy_costs: np.ndarray,
) -> float:
    """One in-place Gauss-Seidel sweep over states 0..S-1 (min over actions); returns max |change|.

    v: float64 (S + 1,), the sink last (0); succ, weights: (S, A, K); costs: (S, A) [steps]. Each
    state's new value is stored at once, so later states in the sweep read it. The greedy
    action's row is copied to ``policy_*`` ((S, K), (S, K), (S,)) for ``_policy_sweep``.
    """
    n, n_actions, k = succ.shape
    change = 0.0
    for s in range(n):
        best = np.inf
        arg = 0
        for a in range(n_actions):
            acc = 0.0
            for j in range(k):
                acc += weights[s, a, j] * v[succ[s, a, j]]
            q = costs[s, a] + gamma * acc
            if q < best:
                best = q
                arg = a
        for j in range(k):
            policy_succ[s, j] = succ[s, arg, j]
            policy_weights[s, j] = weights[s, arg, j]
        policy_costs[s] = costs[s, arg]
        diff = abs(best - v[s])
        if diff > change:
            change = diff
        v[s] = best
    return change


@numba.njit(cache=True, nogil=True)
def policy_sweep(v: np.ndarray, succ: np.ndarray, weights: np.ndarray, costs: np.ndarray, gamma: float) -> float:
    """One in-place Gauss-Seidel sweep of a fixed policy (its rows: succ, weights (S, K), costs
    (S,)); returns max |change|."""
    n, k = succ.shape
    change = 0.0
    for s in range(n):
        acc = 0.0
        for j in range(k):
            acc += weights[s, j] * v[succ[s, j]]
        q = costs[s] + gamma * acc
        diff = abs(q - v[s])
        if diff > change:
            change = diff
        v[s] = q
    return change


@numba.njit(cache=True, nogil=True)
def greedy(
    v: np.ndarray, succ: np.ndarray, weights: np.ndarray, costs: np.ndarray, gamma: float, preference: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(policy (S,) int16, T V (S,)) of a synchronous backup; ties go to the action first in
    ``preference``. The same float64 arithmetic, in the same order, as ``greedy_policy``."""
    n, n_actions, k = succ.shape
    policy = np.empty(n, dtype=np.int16)
    backed = np.empty(n, dtype=np.float64)
    for s in range(n):
        best = np.inf
        arg = preference[0]
        for i in range(n_actions):
            a = preference[i]
            acc = 0.0
            for j in range(k):
                acc += weights[s, a, j] * v[succ[s, a, j]]
            q = costs[s, a] + gamma * acc
            if q < best:
                best = q
                arg = a
        policy[s] = arg
        backed[s] = best
    return policy, backed


@numba.njit(cache=True, nogil=True)
def shortest_values(successors: np.ndarray, costs: np.ndarray, step: float) -> tuple[np.ndarray, int]:
    """Exact values (S,) of a deterministic MDP, successors int32 (S, A) (S: the sink), whose
    non-terminal transitions all cost ``step`` > 0 and whose terminal ones (to the sink) cost
    anything >= 0: Dijkstra on the reversed graph from every state's cheapest exit. A value is
    an exit cost plus ``step`` added once per step, in path order, as value iteration's backups
    add it. Returns (values, states settled)."""
    n_states, n_actions = successors.shape
    values = np.full(n_states, np.inf)
    count = np.zeros(n_states + 1, dtype=np.int64)
    for s in range(n_states):
        for a in range(n_actions):
            t = successors[s, a]
            if t == n_states:
                c = np.float64(costs[s, a])
                if c < values[s]:
                    values[s] = c
            else:
                count[t + 1] += 1
    indptr = np.cumsum(count)
    fill = indptr[:-1].copy()
    preds = np.empty(indptr[-1], dtype=np.int32)
    for s in range(n_states):
        for a in range(n_actions):
            t = successors[s, a]
            if t != n_states:
                preds[fill[t]] = s
                fill[t] += 1
    heap = [(0.0, np.int64(0)) for _ in range(0)]
    for s in range(n_states):
        if np.isfinite(values[s]):
            heap.append((values[s], np.int64(s)))
    heapq.heapify(heap)
    settled = np.zeros(n_states, dtype=np.bool_)
    n_settled = 0
    while len(heap) > 0:
        v, u = heapq.heappop(heap)
        if settled[u] or v > values[u]:
            continue
        settled[u] = True
        n_settled += 1
        label = v + step
        for k in range(indptr[u], indptr[u + 1]):
            p = preds[k]
            if not settled[p] and label < values[p]:
                values[p] = label
                heapq.heappush(heap, (label, np.int64(p)))
    return values, n_settled
