"""``Grid.snap`` compiled (numba): one pass over the points instead of a dozen numpy calls per
axis, which dominate at the planners' batch sizes (a few hundred points per call).

The same IEEE operations as the numpy code they replaced, in the same order (no fastmath):
position ``(c - low) / step``, the periodic wrap with numpy's (Python's) float modulo, the tie
rule, ``rint`` (round half to even), the periodic index's floor modulo or the clip to the box.
A position beyond int64 (NaN, inf, at least 2**63 in size) gives int64's minimum before the wrap
or clip: what numpy's conversion gives on x86-64. C leaves that conversion undefined, and on
other processors numpy gives other values (arm64: 0 for NaN, the maximum for +inf); these
kernels keep x86-64's everywhere. Finite positions within int64 are the same everywhere.
"""

from __future__ import annotations

import numpy as np
from numba import types as nt

from pushenv._kernels import jit  # the decorator only: no kernel of that file is called here

_INT64_MIN = np.int64(-(2**63))
# The inputs as read-only arrays: a signature of read-only arrays takes writeable ones too (a
# grid's arrays unpickled by Ray, or a caller's points, may be read-only).
_POINTS = nt.Array(nt.float64, 2, "A", readonly=True)
_AXES = (
    nt.Array(nt.float64, 1, "C", readonly=True),  # low
    nt.Array(nt.float64, 1, "C", readonly=True),  # step
    nt.Array(nt.int64, 1, "C", readonly=True),  # divisions
    nt.Array(nt.boolean, 1, "C", readonly=True),  # periodic
    nt.Array(nt.int64, 1, "C", readonly=True),  # strides
)


@jit("float64(float64, float64, float64, int64, boolean)")
def _position(c: float, low: float, step: float, divisions: int, periodic: bool) -> float:  # pragma: no cover
    """A coordinate in node units (``Axis.position``): node i at i, periodic axes wrapped into
    [0, divisions) by numpy's (Python's) float modulo."""
    pos = (c - low) / step
    if periodic:
        period = np.float64(divisions)
        pos = pos % period
        if pos >= period:  # the modulo can round up to the period itself
            pos = 0.0
    return pos


@jit("int64(float64)")
def _as_int64(x: float) -> np.int64:  # pragma: no cover - compiled
    """``np.asarray(x).astype(np.int64)`` of a float already rounded (``floor``, ``rint``)."""
    return np.int64(x) if -9.223372036854775808e18 <= x < 9.223372036854775808e18 else _INT64_MIN


@jit(nt.int64[::1](_POINTS, *_AXES, nt.float64))
def snap_points(
    pts: np.ndarray,
    low: np.ndarray,
    step: np.ndarray,
    divisions: np.ndarray,
    periodic: np.ndarray,
    strides: np.ndarray,
    tie_tolerance: float,
) -> np.ndarray:  # pragma: no cover - compiled
    """Flat index (N,) of each point's nearest node (``Grid.snap``; axes' lows, steps, divisions,
    periodicity and strides as arrays)."""
    n, d = pts.shape
    flat = np.zeros(n, dtype=np.int64)
    for k in range(n):
        total = np.int64(0)
        for i in range(d):
            pos = _position(pts[k, i], low[i], step[i], divisions[i], periodic[i])
            if tie_tolerance > 0.0:
                half = np.floor(pos) + 0.5
                if np.abs(pos - half) <= tie_tolerance:
                    pos = half
            idx = _as_int64(np.rint(pos))
            if periodic[i]:
                idx = idx % divisions[i]
            elif idx < 0:
                idx = np.int64(0)
            elif idx > divisions[i] - 1:
                idx = divisions[i] - 1
            total += idx * strides[i]
        flat[k] = total
    return flat


@jit("boolean(float64, float64)")
def _sorts_before(a: float, b: float) -> bool:  # pragma: no cover - compiled
    """numpy's sort order: ``a < b``, NaN after every number."""
    return a < b or (b != b and a == a)


@jit(nt.Tuple((nt.int64[:, ::1], nt.float64[:, ::1]))(_POINTS, *_AXES, nt.boolean))
def interpolation_weights(
    pts: np.ndarray,
    low: np.ndarray,
    step: np.ndarray,
    divisions: np.ndarray,
    periodic: np.ndarray,
    strides: np.ndarray,
    kuhn: bool,
) -> tuple[np.ndarray, np.ndarray]:  # pragma: no cover - compiled
    """Corner nodes (N, K) and weights (N, K) of each point (``Grid.interpolation``): the d + 1
    corners of its Kuhn simplex if ``kuhn``, else the 2^d of its cell (multilinear)."""
    n, d = pts.shape
    k = d + 1 if kuhn else 1 << d
    corners = np.zeros((n, k), dtype=np.int64)
    weights = np.ones((n, k), dtype=np.float64)
    lo = np.empty(d, dtype=np.int64)
    hi = np.empty(d, dtype=np.int64)
    frac = np.empty(d, dtype=np.float64)
    order = np.empty(d, dtype=np.int64)
    for p in range(n):
        for i in range(d):  # the point's cell: lower and upper node and fraction on each axis
            pos = _position(pts[p, i], low[i], step[i], divisions[i], periodic[i])
            if periodic[i]:
                base = _as_int64(np.floor(pos))
                f = pos - np.float64(base)
                base = base % divisions[i]
                lo[i], hi[i] = base, (base + 1) % divisions[i]
            else:
                top = np.float64(divisions[i]) - 1.0
                if pos < 0.0:
                    pos = 0.0
                elif pos > top:
                    pos = top
                base = min(_as_int64(np.floor(pos)), divisions[i] - 2)
                f = pos - np.float64(base)
                lo[i], hi[i] = base, base + 1
            if f < 0.0:
                f = 0.0
            elif f > 1.0:
                f = 1.0
            frac[i] = f
        if not kuhn:
            for c in range(k):
                for i in range(d):
                    if (c >> (d - 1 - i)) & 1:
                        corners[p, c] += hi[i] * strides[i]
                        weights[p, c] *= frac[i]
                    else:
                        corners[p, c] += lo[i] * strides[i]
                        weights[p, c] *= 1.0 - frac[i]
            continue
        # Kuhn: the axes by decreasing fraction (a stable sort of -frac, NaN last, as argsort);
        # from the lower corner raise one coordinate at a time; weights the successive differences.
        for i in range(d):
            j = i
            while j > 0 and _sorts_before(-frac[i], -frac[order[j - 1]]):
                order[j] = order[j - 1]
                j -= 1
            order[j] = i
        current = np.int64(0)
        for i in range(d):
            current += lo[i] * strides[i]
        corners[p, 0] = current
        weights[p, 0] = 1.0 - frac[order[0]]
        for j in range(d):
            a = order[j]
            current += (hi[a] - lo[a]) * strides[a]
            corners[p, j + 1] = current
            weights[p, j + 1] = frac[a] - (frac[order[j + 1]] if j + 1 < d else 0.0)
    return corners, weights
