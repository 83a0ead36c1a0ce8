"""Grids as data: axes with bounds, divisions and periodicity; snapping and interpolation weights.

A ``Grid`` is a frozen tuple of ``Axis``; its nodes are numbered in C order (the last axis
fastest). Everything is vectorized over many points: coordinates come as an ``(N, d)`` array.

- ``snap(points)``: the nearest node of each point (the paper's discretization).
- ``interpolation(points, method)``: corner nodes and weights, either ``"multilinear"``
  (the 2^d corners of the point's cell) or ``"kuhn"`` (the d + 1 corners of the simplex of the
  Kuhn triangulation that contains the point: 5 instead of 16 in 4-D). Both are exact on affine
  functions, non-negative and sum to one, so value iteration on them is a contraction-like
  averaging (semi-Lagrangian).

Units are those of the axes (mm and rad for the planners). Periodic axes (theta) have
``divisions`` nodes over [low, high) and wrap; the others have ``divisions`` nodes over
[low, high] with both ends included (Table 1: 26 nodes over [0, 250] mm = 10 mm spacing).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np

from pushenv_planners._grid_kernels import interpolation_weights, snap_points

__all__ = [
    "Axis",
    "Grid",
    "INTERPOLATIONS",
    "PAPER_THETA_OFFSET",
    "table1_push_grid",
    "table1_approach_grid",
]

INTERPOLATIONS = ("multilinear", "kuhn")
PAPER_THETA_OFFSET = math.radians(5.0)  # Table 1's theta nodes at 5, 15, ..., 355 deg: 45 deg is a node
_EDGE_TOL = 1e-9  # points this many steps beyond a non-periodic end still count as inside


@dataclass(frozen=True)
class Axis:
    """One grid axis: ``divisions`` nodes from ``low`` to ``high`` (units of the coordinate)."""

    name: str
    low: float
    high: float
    divisions: int
    periodic: bool = False

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"Axis.name must be a non-empty string, got {self.name!r}")
        if isinstance(self.divisions, bool) or not isinstance(self.divisions, (int, np.integer)):
            raise TypeError(f"Axis {self.name!r}: divisions must be an int, got {self.divisions!r}")
        if self.divisions < 2:
            raise ValueError(f"Axis {self.name!r}: divisions must be >= 2, got {self.divisions}")
        for end in ("low", "high"):
            value = getattr(self, end)
            if not (isinstance(value, (int, float)) and math.isfinite(value)):
                raise ValueError(f"Axis {self.name!r}: {end} must be a finite number, got {value!r}")
        if not self.high > self.low:
            raise ValueError(f"Axis {self.name!r}: high ({self.high}) must exceed low ({self.low})")

    @property
    def step(self) -> float:
        """Node spacing."""
        gaps = self.divisions if self.periodic else self.divisions - 1
        return (self.high - self.low) / gaps

    @property
    def nodes(self) -> np.ndarray:
        """Node coordinates, shape (divisions,)."""
        return self.low + self.step * np.arange(self.divisions, dtype=np.float64)

    def position(self, coord: np.ndarray) -> np.ndarray:
        """Coordinate in units of nodes (node i at i); periodic axes wrapped into [0, divisions)."""
        pos = (np.asarray(coord, dtype=np.float64) - self.low) / self.step
        if self.periodic:
            pos = np.mod(pos, self.divisions)
            pos[pos >= self.divisions] = 0.0  # mod can round up to the period itself
        return pos

    def contains(self, coord: np.ndarray) -> np.ndarray:
        """True where a coordinate lies within the axis (always for periodic axes)."""
        c = np.asarray(coord, dtype=np.float64)
        if self.periodic:
            return np.isfinite(c)
        tol = _EDGE_TOL * self.step
        return (c >= self.low - tol) & (c <= self.high + tol)


MAX_NODES = 2**62  # a grid's flat node indices are int64


@dataclass(frozen=True)
class Grid:
    """A regular grid over a box of axes; nodes numbered in C order."""

    axes: tuple[Axis, ...]

    def __post_init__(self) -> None:
        if not isinstance(self.axes, tuple) or not self.axes or not all(isinstance(a, Axis) for a in self.axes):
            raise TypeError("Grid.axes must be a non-empty tuple of Axis")
        names = [a.name for a in self.axes]
        if len(set(names)) != len(names):
            raise ValueError(f"Grid axis names must be distinct, got {names}")
        if self.size > MAX_NODES:
            raise ValueError(
                f"Grid of shape {self.shape} has {self.size} nodes, more than {MAX_NODES} (flat node indices are int64)"
            )

    # -- shape ---------------------------------------------------------------------------------

    @property
    def ndim(self) -> int:
        return len(self.axes)

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(int(a.divisions) for a in self.axes)

    @property
    def size(self) -> int:
        """The number of nodes, in Python integers (never wrapped around as int64 would)."""
        return math.prod(self.shape)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(a.name for a in self.axes)

    @cached_property
    def strides(self) -> np.ndarray:
        """Flat-index stride of each axis (C order), int64."""
        s = np.ones(self.ndim, dtype=np.int64)
        for i in range(self.ndim - 2, -1, -1):
            s[i] = s[i + 1] * self.shape[i + 1]
        return s

    def describe(self) -> dict[str, Any]:
        """Plain-data description (for cache keys and reports)."""
        return {
            "axes": [
                {
                    "name": a.name,
                    "low": float(a.low),
                    "high": float(a.high),
                    "divisions": int(a.divisions),
                    "periodic": bool(a.periodic),
                }
                for a in self.axes
            ]
        }

    def with_divisions(self, **divisions: int) -> Grid:
        """The same box with other numbers of divisions on the named axes."""
        unknown = set(divisions) - set(self.names)
        if unknown:
            raise ValueError(f"unknown axis name(s) {sorted(unknown)}; this grid has {list(self.names)}")
        return Grid(
            tuple(Axis(a.name, a.low, a.high, divisions.get(a.name, a.divisions), a.periodic) for a in self.axes)
        )

    # -- nodes ---------------------------------------------------------------------------------

    def node_coords(self) -> np.ndarray:
        """Coordinates of every node, shape (size, ndim), in flat-index order."""
        mesh = np.meshgrid(*(a.nodes for a in self.axes), indexing="ij")
        return np.stack([m.reshape(-1) for m in mesh], axis=1)

    def unravel(self, flat: np.ndarray) -> np.ndarray:
        """Multi-indices (N, ndim) of flat node indices."""
        return np.stack(np.unravel_index(np.asarray(flat, dtype=np.int64), self.shape), axis=1)

    def _points(self, points: Any) -> np.ndarray:
        pts = np.asarray(points, dtype=np.float64)
        if pts.ndim == 1 and self.ndim > 1 and pts.shape[0] == self.ndim:
            pts = pts[None, :]
        if pts.ndim == 1 and self.ndim == 1:
            pts = pts[:, None]
        if pts.ndim != 2 or pts.shape[1] != self.ndim:
            raise ValueError(f"points must have shape (N, {self.ndim}) for axes {self.names}, got {pts.shape}")
        return pts

    def contains(self, points: Any) -> np.ndarray:
        """True where a point lies inside the grid's box (periodic axes always inside)."""
        pts = self._points(points)
        inside = np.isfinite(pts).all(axis=1)
        for i, axis in enumerate(self.axes):
            inside &= axis.contains(pts[:, i])
        return inside

    # -- snapping ------------------------------------------------------------------------------

    def snap(self, points: Any, tie_tolerance: float = 0.0) -> np.ndarray:
        """Flat index (N,) int64 of each point's nearest node; points outside are clipped to the box.

        A point midway between two nodes goes to the even one (``np.rint``); ``tie_tolerance``
        [node units] >= 0 also reads positions that close to a midpoint as the midpoint, so that
        a tie is decided by that rule and not by the last bits of the coordinates (a policy's cell
        actions on float32 observations: ``pushenv_planners.planner.CELL_TIE_TOLERANCE``).
        """
        if not (math.isfinite(tie_tolerance) and 0.0 <= tie_tolerance < 0.5):
            raise ValueError(f"tie_tolerance must be in [0, 0.5) node units, got {tie_tolerance!r}")
        return snap_points(self._points(points), *self._snap_axes, float(tie_tolerance))

    @cached_property
    def _snap_axes(self) -> tuple[np.ndarray, ...]:
        """The axes as the compiled kernels read them: lows, steps, divisions, periodicity, strides."""
        return (
            np.array([float(a.low) for a in self.axes]),
            np.array([a.step for a in self.axes]),
            np.array([a.divisions for a in self.axes], dtype=np.int64),
            np.array([a.periodic for a in self.axes], dtype=np.bool_),
            self.strides,
        )

    # -- interpolation -------------------------------------------------------------------------

    def interpolation(self, points: Any, method: str = "multilinear") -> tuple[np.ndarray, np.ndarray]:
        """Corner nodes (N, K) int64 and weights (N, K) float64 of each point.

        ``method`` is ``"multilinear"`` (K = 2^d: the corners of the point's cell, each weight the
        product of the fractions or their complements) or ``"kuhn"`` (K = d + 1: sort the
        fractions in decreasing order, walk from the lower corner raising one coordinate at a
        time in that order; the weights are the successive differences). Points outside the box
        are clipped to it (test ``contains`` first where that matters). One compiled pass over the
        points (``pushenv_planners._grid_kernels``).
        """
        if method not in INTERPOLATIONS:
            raise ValueError(f"interpolation method must be one of {INTERPOLATIONS}, got {method!r}")
        return interpolation_weights(self._points(points), *self._snap_axes, method == "kuhn")

    def interpolate(self, values: np.ndarray, points: Any, method: str = "multilinear") -> np.ndarray:
        """Values at points (N,) from node values (size,) by ``method`` interpolation."""
        values = np.asarray(values)
        if values.shape != (self.size,):
            raise ValueError(f"values must have shape ({self.size},), got {values.shape}")
        corners, weights = self.interpolation(points, method)
        return (values[corners] * weights).sum(axis=1)


def table1_push_grid(
    x: tuple[float, float] = (0.0, 250.0),
    y: tuple[float, float] = (0.0, 250.0),
    xy_divisions: int = 26,
    theta_divisions: int = 36,
    phi_divisions: int = 13,
    phi_limit: float = math.radians(30.0),
    theta_offset: float = PAPER_THETA_OFFSET,
) -> Grid:
    """The push grid of Table 1: x, y [mm], theta [rad, periodic], phi in [-phi_limit, phi_limit] [rad].

    Defaults are the paper's: 26 x 26 x 36 x 13 = 316,368 nodes (10 mm, 10 deg, 5 deg). The theta
    nodes sit at ``theta_offset + k * 360 deg / theta_divisions``: by default 5, 15, ..., 355 deg,
    so that the paper's start heading of 45 deg is a node (Table 1 gives only the number of
    divisions; with nodes at 0, 10, ... deg the start heading is a rounding tie between 40 and 50).
    """
    if not (isinstance(theta_offset, (int, float)) and math.isfinite(theta_offset)):
        raise ValueError(f"theta_offset must be a finite angle [rad], got {theta_offset!r}")
    return Grid(
        (
            Axis("x", x[0], x[1], xy_divisions),
            Axis("y", y[0], y[1], xy_divisions),
            Axis("theta", theta_offset, theta_offset + 2.0 * math.pi, theta_divisions, periodic=True),
            Axis("phi", -phi_limit, phi_limit, phi_divisions),
        )
    )


def table1_approach_grid(
    x: tuple[float, float] = (0.0, 250.0),
    y: tuple[float, float] = (0.0, 250.0),
    xy_divisions: int = 26,
    theta_divisions: int = 36,
) -> Grid:
    """The approach grid of Table 1: x, y [mm], theta [rad, periodic]; 26 x 26 x 36 by default."""
    return Grid(
        (
            Axis("x", x[0], x[1], xy_divisions),
            Axis("y", y[0], y[1], xy_divisions),
            Axis("theta", 0.0, 2.0 * math.pi, theta_divisions, periodic=True),
        )
    )
