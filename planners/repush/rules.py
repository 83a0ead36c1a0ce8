"""The threshold rules of the re-push policy: when |psi| is too large to push on.

``FixedThreshold``: one phi_a everywhere (``inf``: never, the push-only ablation).
``ValueThreshold``: eq. 9's phi_a(r, spread) from the solved tables, with the belief's spread
tracked by the policy. Both answer the same questions, on index arrays of the tables' grid.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from pushenv_planners.repush.config import RepushConfig, goal_distance
from pushenv_planners.repush.tables import ANGLE_EPS, RepushTables

__all__ = ["FixedThreshold", "ValueThreshold"]


@dataclass(frozen=True)
class FixedThreshold:
    """Re-push when |psi| exceeds ``phi_a`` [rad] (``inf``: never, the push-only ablation)."""

    phi_a: float
    phi0_index: int = 0  # no spread is tracked

    def threshold(self, r: np.ndarray, spread: np.ndarray) -> np.ndarray:
        return np.full(r.shape, self.phi_a)

    def spread_after(self, r: np.ndarray, spread: np.ndarray) -> np.ndarray:
        return spread

    def r_index(self, rx: Any, ry: Any, ox: Any, oy: Any, gx: Any, gy: Any) -> np.ndarray:
        return np.zeros(np.shape(rx), dtype=np.int64)

    def spread_index(self, psi: np.ndarray) -> np.ndarray:
        return np.zeros(np.shape(psi), dtype=np.int64)


class ValueThreshold:
    """Eq. 9's threshold rule: phi_a(r, spread) from the solved tables; the spread is tracked."""

    def __init__(self, tables: RepushTables, config: RepushConfig) -> None:
        self.tables = tables
        self.config = config
        self.phi0_index = tables.phi0_index

    def r_index(self, rx: Any, ry: Any, ox: Any, oy: Any, gx: Any, gy: Any) -> np.ndarray:
        r = goal_distance(self.config, rx, ry, ox, oy, gx, gy)
        return np.clip(np.rint(r / self.config.r_step), 0, len(self.tables.r_grid) - 1).astype(np.int64)

    def spread_index(self, psi: np.ndarray) -> np.ndarray:
        """The smallest spread of the grid that contains |psi| (clipped to the grid)."""
        index = np.ceil(np.abs(psi) / self.config.spread_step - ANGLE_EPS)
        return np.clip(index, 0, len(self.tables.spread_grid) - 1).astype(np.int64)

    def threshold(self, r: np.ndarray, spread: np.ndarray) -> np.ndarray:
        return self.tables.threshold(r, spread)

    def spread_after(self, r: np.ndarray, spread: np.ndarray) -> np.ndarray:
        """The belief's spread after a push step: eq. 9's table (horizon 1); with a longer horizon
        the table speaks of sets several steps on, so the belief is the observed deviation (0 here,
        widened to the observation by the policy)."""
        if self.config.horizon > 1:
            return np.zeros(np.shape(r), dtype=np.int64)
        return self.tables.spread_after(r, spread)
