"""The reference solver: value iteration written with scipy.sparse products on the MDP-toolbox
convention (a list of A sparse S x S matrices P and costs R of shape S x A), and ``to_sparse``,
which exports any ``TabularMDP`` to it. For the tests and ``scripts/bench_dp.py``: scipy is the
dev extra's.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from pushenv_planners.value_iteration import TabularMDP

__all__ = ["baseline_value_iteration", "to_sparse"]


def to_sparse(mdp: TabularMDP) -> tuple[list[Any], np.ndarray]:
    """(P, R): a list of A scipy.sparse CSR matrices of shape (S, S) and R of shape (S, A).

    The sink is folded away: a terminal transition has no successor in P (its row sums to less
    than one by the terminal probability) and its cost is in R, the convention of MDP toolboxes
    for absorbing exits with value 0. R[s, a] is the expected cost of (s, a).
    """
    import scipy.sparse as sp

    s, a = mdp.n_states, mdp.n_actions
    k = mdp.n_corners
    weights = np.ones((k, s, a), dtype=np.float64) if mdp.weights is None else mdp.weights.astype(np.float64)
    if mdp.gamma != 1.0:
        weights = weights * mdp.gamma
    rows = np.broadcast_to(np.arange(s)[None, :], (k, s))
    matrices = []
    for act in range(a):
        cols = mdp.successors[:, :, act]
        w = weights[:, :, act]
        keep = cols != s
        m = sp.csr_matrix((w[keep], (rows[keep], cols[keep])), shape=(s, s))
        m.sum_duplicates()
        matrices.append(m)
    return matrices, mdp.costs.astype(np.float64)


def baseline_value_iteration(
    P: list[Any], R: np.ndarray, tol: float = 1e-3, max_sweeps: int = 100_000
) -> tuple[np.ndarray, np.ndarray, int, float]:
    """Reference Jacobi value iteration with scipy.sparse products (gamma folded into P).

    Returns (values (S,), policy (S,), sweeps, seconds), stopping when max |V' - V| < tol.
    """
    t0 = time.perf_counter()
    s, a = R.shape
    v = np.zeros(s)
    q = np.empty((s, a))
    for sweep in range(1, max_sweeps + 1):
        for act in range(a):
            q[:, act] = R[:, act] + P[act] @ v
        new = q.min(axis=1)
        change = float(np.max(np.abs(new - v)))
        v = new
        if change < tol:
            return v, np.argmin(q, axis=1), sweep, time.perf_counter() - t0
    raise RuntimeError(f"baseline value iteration did not converge to {tol} in {max_sweeps} sweeps")
