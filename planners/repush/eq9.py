"""Eq. 9 of the paper's §4.2 on arrays: value iteration over states (r_i, phi_j) and thresholds.

    V(r_i, phi_j) = min_{phi_a} 1/N [ N1 (dt + V(r_i', phi_j'))
                                      + N2 ( 1/N2 sum_k d(phi_k) + V(r_i, phi_0) ) ]

N1 particles within the threshold continue one push step (cost dt = 1 step) and land at the
spread phi_j' and distance r_i'; the N2 outside it are re-approached at cost d(phi_k) and start
again at the spread phi_0 that an approach leaves. Beyond the paper, continuing particles may end
the episode (success) or lose the push (then they pay a re-approach from where they are).
Hand-checked in ``tests/test_repush.py``.
"""

from __future__ import annotations

import numpy as np

__all__ = ["solve_eq9"]


def _check_shapes(
    shape: tuple[int, int, int],
    tables: dict[str, np.ndarray],
    outside_cost: np.ndarray,
    lost_cost: np.ndarray,
    steps: np.ndarray,
    terminal: np.ndarray,
    phi0_index: int,
) -> None:
    """ValueError unless every (K, M, A) table has ``shape``, ``terminal`` (K,) and phi0 is in range."""
    k, m, _ = shape
    for name, arr in tables.items():
        if arr.shape != shape:
            raise ValueError(f"solve_eq9: {name} has shape {arr.shape}, expected {shape}")
    if outside_cost.shape != shape or lost_cost.shape != shape:
        raise ValueError("solve_eq9: outside_cost and lost_cost must have the shape of inside")
    if terminal.shape != (k,):
        raise ValueError(f"solve_eq9: terminal has shape {terminal.shape}, expected {(k,)}")
    if not 0 <= phi0_index < m:
        raise ValueError(f"solve_eq9: phi0_index {phi0_index} outside [0, {m})")
    if steps.shape != shape:
        raise ValueError(f"solve_eq9: steps has shape {steps.shape}, expected {shape}")


def solve_eq9(
    inside: np.ndarray,
    cont: np.ndarray,
    next_r: np.ndarray,
    next_spread: np.ndarray,
    outside_cost: np.ndarray,
    lost: np.ndarray,
    lost_cost: np.ndarray,
    phi0_index: int,
    terminal: np.ndarray,
    steps: np.ndarray | None = None,
    allowed: np.ndarray | None = None,
    step_cost: float = 1.0,
    max_value: float = 400.0,
    tol: float = 1e-9,
    max_sweeps: int = 10_000,
) -> tuple[np.ndarray, np.ndarray, int]:
    """Value iteration of eq. 9 over states (r_i, phi_j) and thresholds a.

    Arrays of shape (K, M, A) for K distances, M spreads, A thresholds, each a fraction of the
    N particles of state (i, j) or a cost [steps]:

    - ``inside``: N1 / N, particles within threshold a (they take one push step, cost
      ``step_cost``);
    - ``cont``: those of them still pushing afterwards and not yet in the goal; they continue in
      state (``next_r``, ``next_spread``) (int indices);
    - ``lost``: those of them that lost push contact in the step; they pay ``lost_cost`` (the mean
      re-approach cost d over them) and restart at (i, phi0);
    - ``outside_cost``: (1 / N) sum over the N2 particles outside the threshold of d(phi_k),
      i.e. N2 / N times their mean re-approach cost; they restart at (i, phi0) too.

    (In the paper's eq. 9 ``cont`` = ``inside`` and ``lost`` = 0.) ``steps``: (1 / N) times the
    push steps the inside particles take before they continue, stop or are lost (default:
    ``inside``, one step each; longer with ``RepushConfig.horizon``), times ``step_cost``.
    ``allowed`` (A,) bool: the thresholds that may be chosen (``build_tables`` allows none below
    phi_0: re-approaching what lies within an approach's own error cannot help). ``terminal`` (K,) bool marks
    distances inside the goal (V = 0). V is capped at ``max_value`` (the cost of a failure).
    Returns (V (K, M), best threshold index (K, M), sweeps); among equally good thresholds the
    largest is chosen (thresholds above the spread all mean "continue every particle").
    """
    k, m, a = inside.shape
    push_steps = inside if steps is None else steps
    _check_shapes(
        (k, m, a),
        {"cont": cont, "next_r": next_r, "next_spread": next_spread, "lost": lost},
        outside_cost,
        lost_cost,
        push_steps,
        terminal,
        phi0_index,
    )
    outside = 1.0 - inside
    value = np.zeros((k, m))
    best = np.zeros((k, m), dtype=np.int64)
    for sweep in range(1, max_sweeps + 1):
        restart = value[:, phi0_index][:, None, None]  # V(r_i, phi_0)
        q = (
            push_steps * step_cost
            + cont * value[next_r, next_spread]
            + lost * (lost_cost + restart)
            + outside_cost
            + outside * restart
        )
        if allowed is not None:
            q = np.where(allowed[None, None, :], q, np.inf)
        new = np.minimum(q.min(axis=2), max_value)
        new[terminal] = 0.0
        best = a - 1 - q[:, :, ::-1].argmin(axis=2)  # ties: the largest threshold (keep pushing)
        delta = float(np.max(np.abs(new - value)))
        value = new
        if delta < tol:
            return value, best, sweep
    return value, best, max_sweeps
