"""Grids: Table 1's size, nearest-node snapping, multilinear and Kuhn weights, periodic wrap."""

import math
import platform

import numpy as np
import pytest

from pushenv_planners.grid import INTERPOLATIONS, Axis, Grid, table1_approach_grid, table1_push_grid

SMALL = Grid(
    (
        Axis("x", 0.0, 30.0, 4),
        Axis("y", -10.0, 10.0, 3),
        Axis("theta", 0.0, 2 * math.pi, 6, periodic=True),
        Axis("phi", -0.5, 0.5, 3),
    )
)


def _points(rng, n):
    return np.stack(
        [rng.uniform(0, 30, n), rng.uniform(-10, 10, n), rng.uniform(-7, 7, n), rng.uniform(-0.5, 0.5, n)], axis=1
    )


def test_table1_grids_have_the_papers_sizes():
    push = table1_push_grid()
    assert push.shape == (26, 26, 36, 13) and push.size == 316_368
    assert push.axes[0].step == 10.0 and push.axes[2].step == pytest.approx(math.radians(10))
    assert push.axes[3].step == pytest.approx(math.radians(5))
    assert table1_approach_grid().size == 26 * 26 * 36
    assert push.with_divisions(x=51, y=51).shape == (51, 51, 36, 13)


@pytest.mark.parametrize("method", INTERPOLATIONS)
def test_interpolation_is_exact_on_affine_functions_with_convex_weights(method):
    rng = np.random.default_rng(0)
    pts = _points(rng, 500)
    pts[:, 2] = rng.uniform(0, 2 * math.pi * 5 / 6, 500)  # theta away from the wrap (not affine across it)
    coef = np.array([0.3, -1.2, 0.0, 4.0])
    nodes = SMALL.node_coords()
    corners, weights = SMALL.interpolation(pts, method)
    assert corners.shape[1] == (16 if method == "multilinear" else 5)
    assert weights.min() >= 0 and np.allclose(weights.sum(axis=1), 1.0)
    np.testing.assert_allclose((nodes[corners] @ coef * weights).sum(axis=1), pts @ coef, atol=1e-10)
    theta_only = np.array([0.0, 0.0, 1.0, 0.0])
    np.testing.assert_allclose((nodes[corners] @ theta_only * weights).sum(axis=1), pts[:, 2], atol=1e-10)


@pytest.mark.parametrize("method", INTERPOLATIONS)
def test_interpolation_reproduces_node_values_and_wraps_theta(method):
    rng = np.random.default_rng(1)
    values = rng.normal(size=SMALL.size)
    nodes = SMALL.node_coords()
    np.testing.assert_allclose(SMALL.interpolate(values, nodes, method), values, atol=1e-12)
    # Just below 2 pi: between the last theta node and node 0 (the wrap), close to node 0.
    p = nodes[:1].copy()
    p[0, 2] = 2 * math.pi - 1e-9
    np.testing.assert_allclose(SMALL.interpolate(values, p, method), values[:1], atol=1e-6)


def test_snap_is_the_nearest_node_by_brute_force():
    rng = np.random.default_rng(2)
    pts = _points(rng, 300)
    nodes = SMALL.node_coords()
    steps = np.array([a.step for a in SMALL.axes])
    diff = (pts[:, None, :] - nodes[None, :, :]) / steps
    diff[:, :, 2] = (diff[:, :, 2] + 3) % 6 - 3  # periodic theta in units of nodes
    brute = np.argmin((diff**2).sum(axis=2), axis=1)
    np.testing.assert_array_equal(SMALL.snap(pts), brute)


def test_snap_reads_near_ties_as_ties_within_its_tolerance():
    """Midway between nodes goes to the even node; with a tie tolerance, so do points within it of
    the midpoint (a float32-rounded tie), while points beyond it still go to their nearest node."""
    grid = Grid((Axis("x", 0.0, 10.0, 11),))  # nodes every 1.0
    exact, below, above = 3.5, 3.5 - 3e-6, 3.5 + 3e-6
    assert grid.snap(np.array([[exact], [below], [above]])).tolist() == [4, 3, 4]
    assert grid.snap(np.array([[exact], [below], [above]]), tie_tolerance=1e-5).tolist() == [4, 4, 4]
    assert grid.snap(np.array([[2.5], [2.5 - 3e-6], [2.5 - 1e-4]]), tie_tolerance=1e-5).tolist() == [2, 2, 2]
    assert grid.snap(np.array([[2.5 + 1e-4]]), tie_tolerance=1e-5).tolist() == [3]
    rng = np.random.default_rng(3)
    pts = _points(rng, 300)
    np.testing.assert_array_equal(SMALL.snap(pts, tie_tolerance=1e-5), SMALL.snap(pts))  # no ties among them
    for bad in (-1e-3, 0.5, math.nan):
        with pytest.raises(ValueError, match="tie_tolerance"):
            grid.snap(np.array([[1.0]]), tie_tolerance=bad)


def test_contains_and_bad_input():
    assert SMALL.contains(np.array([[0.0, 0.0, 9.0, 0.0], [31.0, 0.0, 0.0, 0.0]])).tolist() == [True, False]
    with pytest.raises(ValueError, match="divisions"):
        Axis("x", 0.0, 1.0, 1)
    with pytest.raises(ValueError, match="high"):
        Axis("x", 1.0, 1.0, 3)
    with pytest.raises(TypeError, match="int"):
        Axis("x", 0.0, 1.0, 2.5)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="shape"):
        SMALL.snap(np.zeros((3, 2)))
    with pytest.raises(ValueError, match="method"):
        SMALL.interpolation(np.zeros((1, 4)), "cubic")


# -- the compiled kernels against numpy, operation for operation --------------------------------


def _numpy_positions(grid, pts):
    """Each axis' position in node units, as numpy computes it (``Axis.position``)."""
    return [axis.position(pts[:, i]) for i, axis in enumerate(grid.axes)]


def _numpy_snap(grid, pts, tie):
    flat = np.zeros(pts.shape[0], dtype=np.int64)
    for i, (axis, pos) in enumerate(zip(grid.axes, _numpy_positions(grid, pts))):
        if tie > 0.0:
            half = np.floor(pos) + 0.5
            pos = np.where(np.abs(pos - half) <= tie, half, pos)
        idx = np.rint(pos).astype(np.int64)
        idx = idx % axis.divisions if axis.periodic else np.clip(idx, 0, axis.divisions - 1)
        flat += idx * grid.strides[i]
    return flat


def _numpy_interpolation(grid, pts, method):
    n, d = pts.shape
    lo, hi, frac = (np.empty((n, d), dtype=t) for t in (np.int64, np.int64, np.float64))
    for i, (axis, pos) in enumerate(zip(grid.axes, _numpy_positions(grid, pts))):
        if axis.periodic:
            base = np.floor(pos).astype(np.int64)
            f = pos - base
            base %= axis.divisions
            lo[:, i], hi[:, i] = base, (base + 1) % axis.divisions
        else:
            pos = np.clip(pos, 0.0, axis.divisions - 1.0)
            base = np.minimum(np.floor(pos).astype(np.int64), axis.divisions - 2)
            f = pos - base
            lo[:, i], hi[:, i] = base, base + 1
        frac[:, i] = np.clip(f, 0.0, 1.0)
    s = grid.strides
    if method == "multilinear":
        corners, weights = np.zeros((n, 1 << d), dtype=np.int64), np.ones((n, 1 << d))
        for c in range(1 << d):
            for i in range(d):
                up = (c >> (d - 1 - i)) & 1
                corners[:, c] += (hi if up else lo)[:, i] * s[i]
                weights[:, c] *= frac[:, i] if up else 1.0 - frac[:, i]
        return corners, weights
    order = np.argsort(-frac, axis=1, kind="stable")
    sf = np.take_along_axis(frac, order, axis=1)
    corners, weights = np.empty((n, d + 1), dtype=np.int64), np.empty((n, d + 1))
    current = (lo * s).sum(axis=1)
    corners[:, 0], weights[:, 0] = current, 1.0 - sf[:, 0]
    step = (hi - lo) * s
    for j in range(d):
        current = current + step[np.arange(n), order[:, j]]
        corners[:, j + 1] = current
        weights[:, j + 1] = sf[:, j] - (sf[:, j + 1] if j + 1 < d else 0.0)
    return corners, weights


def _hard_points(grid, rng, n=4000):
    """Points in and around the box: uniform ones, nodes and midpoints give or take a few ulps,
    equal fractions on every axis (Kuhn's ties), and on x86-64 NaN and inf (elsewhere numpy's
    conversion of those to int64 differs: ``pushenv_planners._grid_kernels``)."""
    low = np.array([a.low for a in grid.axes])
    span = np.array([a.high for a in grid.axes]) - low
    steps = np.array([a.step for a in grid.axes])
    uniform = low + (rng.random((n, grid.ndim)) * 1.4 - 0.2) * span
    near = low + (rng.integers(-2, 40, (n, grid.ndim)) + 0.5 * rng.integers(0, 3, (n, grid.ndim))) * steps
    near += rng.choice([0.0, 1e-12, -1e-12, 1e-7], (n, grid.ndim))
    pts = np.where(rng.random((n, grid.ndim)) < 0.5, uniform, near)
    pts[:200] = low + (rng.integers(0, 5, (200, 1)) + 0.25) * steps
    if platform.machine().lower() in ("x86_64", "amd64"):  # numpy's float -> int64 of NaN and inf is x86-64's
        pts[200:210], pts[210:220, 0], pts[220:230] = np.nan, np.inf, -np.inf
    return pts


@pytest.mark.parametrize(
    "grid",
    [
        table1_push_grid(),
        table1_approach_grid(),
        Grid((Axis("a", -3.0, 7.0, 11), Axis("t", 0.0, 2 * math.pi, 36, periodic=True))),
    ],
)
def test_the_compiled_snap_and_interpolation_equal_numpys_operations_bit_for_bit(grid):
    rng = np.random.default_rng(7)
    pts = _hard_points(grid, rng)
    with np.errstate(invalid="ignore"):
        for tie in (0.0, 1e-6, 0.25):
            assert np.array_equal(grid.snap(pts, tie), _numpy_snap(grid, pts, tie))
        for method in INTERPOLATIONS:
            corners, weights = grid.interpolation(pts, method)
            want_corners, want_weights = _numpy_interpolation(grid, pts, method)
            assert np.array_equal(corners, want_corners)
            assert np.array_equal(weights, want_weights, equal_nan=True)


def test_read_only_points_and_a_grid_unpickled_read_only_are_taken():
    """The compiled kernels read their inputs only: a read-only array (Ray's unpickled ones, a
    caller's) gives what a writeable copy gives."""
    import pickle

    grid = table1_push_grid()
    pts = np.random.default_rng(2).random((50, grid.ndim)) * 200
    want = grid.snap(pts), grid.interpolation(pts, "kuhn")
    frozen = pickle.loads(pickle.dumps(grid))
    for array in frozen._snap_axes:
        array.flags.writeable = False
    pts.flags.writeable = False
    assert np.array_equal(frozen.snap(pts), want[0])
    assert all(np.array_equal(a, b) for a, b in zip(frozen.interpolation(pts, "kuhn"), want[1]))
