"""Value iteration: hand-derived answers, and agreement with independent scipy solvers."""

import numpy as np
import pytest

from pushenv_planners.baseline import baseline_value_iteration, to_sparse
from pushenv_planners.grid import table1_push_grid
from pushenv_planners.mdp import PushProblem, build_push_mdp
from pushenv_planners.value_iteration import TabularMDP, bellman_backup, greedy_policy, solve

METHODS = ("auto", "dial", "compiled", "ordered", "jacobi")


def _chain() -> TabularMDP:
    """s0 -> s1 -> s2 -> exit (cost 1 each) or exit at once from s0 at cost 5; sink index 3.

    Hand-derived: V = (3, 2, 1), policy of s0 is action 0 (walk), of s1 and s2 either.
    """
    succ = np.array([[[1, 3], [2, 2], [3, 3]]], dtype=np.int32)  # (K=1, S=3, A=2)
    costs = np.array([[1, 5], [1, 1], [1, 1]], dtype=np.float32)
    return TabularMDP(succ, None, costs)


@pytest.mark.parametrize("method", METHODS)
def test_chain_has_the_hand_derived_values(method):
    sol = solve(_chain(), tol=1e-9, method=method)
    np.testing.assert_allclose(sol.values, [3.0, 2.0, 1.0])
    assert sol.policy[0] == 0
    assert sol.residual < 1e-9


@pytest.mark.parametrize("method", ("auto", "compiled", "ordered", "jacobi"))
def test_stochastic_self_loop_has_value_one_over_one_minus_p(method):
    # One state, action 0: cost 1, stays with probability 0.75 or exits: V = 1 / (1 - 0.75) = 4.
    # Action 1: exit at cost 5. So V = 4 with action 0.
    succ = np.array([[[0, 1]], [[1, 1]]], dtype=np.int32)  # (K=2, S=1, A=2)
    weights = np.array([[[0.75, 1.0]], [[0.25, 0.0]]], dtype=np.float32)
    costs = np.array([[1.0, 5.0]], dtype=np.float32)
    sol = solve(TabularMDP(succ, weights, costs), tol=1e-10, method=method)
    assert sol.values[0] == pytest.approx(4.0, abs=1e-8)
    assert sol.policy[0] == 0


def test_bad_arguments_are_refused():
    with pytest.raises(ValueError, match="method"):
        solve(_chain(), method="magic")
    with pytest.raises(ValueError, match="tol"):
        solve(_chain(), tol=0.0)
    with pytest.raises(ValueError, match="costs"):
        TabularMDP(np.zeros((1, 3, 2), np.int32), None, np.zeros((3, 3), np.float32))


SMALL = table1_push_grid(xy_divisions=11, theta_divisions=12, phi_divisions=5)


@pytest.fixture(scope="module", params=["snap", "interp"])
def small_push(request):
    return request.param, build_push_mdp(PushProblem(grid=SMALL), request.param, progress=False).mdp


def test_fast_solver_agrees_with_the_scipy_baseline(small_push):
    scheme, mdp = small_push
    tol = 1e-6
    ours = solve(mdp, tol=tol)
    P, R = to_sparse(mdp)
    ref, ref_policy, sweeps, _ = baseline_value_iteration(P, R, tol=tol)
    assert ours.method == ("dial" if scheme == "snap" else "compiled")
    assert ours.sweeps < sweeps
    np.testing.assert_allclose(ours.values, ref, atol=1e-3)
    # Both are fixed points of the same backup.
    assert np.max(np.abs(bellman_backup(mdp, ours.values) - ours.values)) < 1e-4


def test_deterministic_values_equal_scipy_shortest_paths():
    mdp = build_push_mdp(PushProblem(grid=SMALL), "snap", progress=False).mdp
    import scipy.sparse as sp
    from scipy.sparse.csgraph import dijkstra

    s, a = mdp.n_states, mdp.n_actions
    src = np.repeat(np.arange(s), a)
    dst = mdp.successors[0].reshape(-1).astype(np.int64)
    cost = mdp.costs.reshape(-1).astype(np.float64)
    # Keep the cheapest of parallel edges; drop self-loops (never useful with positive costs).
    keep = src != dst
    order = np.lexsort((cost[keep], dst[keep], src[keep]))
    e_src, e_dst, e_cost = src[keep][order], dst[keep][order], cost[keep][order]
    first = np.ones(e_src.size, dtype=bool)
    first[1:] = (e_src[1:] != e_src[:-1]) | (e_dst[1:] != e_dst[:-1])
    graph = sp.csr_matrix((e_cost[first], (e_dst[first], e_src[first])), shape=(s + 1, s + 1))  # reversed
    dist = dijkstra(graph, directed=True, indices=s)[:s]
    np.testing.assert_allclose(solve(mdp).values, dist, rtol=0, atol=1e-9)


def test_sparse_export_rows_sum_to_the_probability_of_not_terminating(small_push):
    _, mdp = small_push
    P, R = to_sparse(mdp)
    assert len(P) == mdp.n_actions and R.shape == (mdp.n_states, mdp.n_actions)
    for act in (0, 6, 15):
        rows = np.asarray(P[act].sum(axis=1)).ravel()
        if mdp.weights is None:
            expected = (mdp.successors[0, :, act] != mdp.n_states).astype(float)
        else:
            live = mdp.successors[:, :, act] != mdp.n_states
            expected = (mdp.weights[:, :, act] * live).sum(axis=0)
        np.testing.assert_allclose(rows, expected, atol=1e-6)


def test_float32_sweeps_at_the_default_tolerance_still_agree_with_the_baseline(small_push):
    scheme, mdp = small_push
    ours = solve(mdp, tol=1e-3)  # the ordered solver sweeps in float32 at this tolerance
    P, R = to_sparse(mdp)
    ref, _, _, _ = baseline_value_iteration(P, R, tol=1e-8)
    base, _, _, _ = baseline_value_iteration(P, R, tol=1e-3)
    assert ours.residual < 1e-3
    # Undiscounted, a residual r leaves an error of up to r times the expected path length
    # (tens of steps), for the baseline stopped at the same tolerance as for us.
    err_ours, err_base = np.max(np.abs(ours.values - ref)), np.max(np.abs(base - ref))
    assert err_ours <= 100 * 1e-3 and err_ours <= err_base + 1e-3  # no worse than the baseline
    print(f"error at tol 1e-3: ours {err_ours:.2e}, baseline {err_base:.2e}")


@pytest.mark.parametrize("tol", (1e-3, 1e-6))
def test_compiled_solver_agrees_with_the_numpy_solver_and_the_baseline(small_push, tol):
    from pushenv_planners.planner import ACTION_PREFERENCE

    _, mdp = small_push
    fast = solve(mdp, tol=tol, method="compiled", action_order=ACTION_PREFERENCE)
    numpy_ref = solve(mdp, tol=tol, method="ordered", action_order=ACTION_PREFERENCE)
    P, R = to_sparse(mdp)
    exact, _, _, _ = baseline_value_iteration(P, R, tol=1e-9)
    assert fast.method == "compiled" and fast.residual < tol
    # Undiscounted, a residual r leaves an error of up to r times the expected path length.
    np.testing.assert_allclose(fast.values, exact, atol=100 * tol)
    np.testing.assert_allclose(fast.values, numpy_ref.values, atol=100 * tol)
    # Its policy and residual are those of the numpy greedy backup of its values (same ties).
    policy, backed = greedy_policy(mdp, fast.values, ACTION_PREFERENCE)
    np.testing.assert_array_equal(fast.policy, policy)
    assert fast.residual == pytest.approx(float(np.max(np.abs(backed - fast.values))), rel=1e-12, abs=1e-15)
