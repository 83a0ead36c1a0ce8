"""The re-push planner's settings (``RepushConfig``), its variants' defaults and its distance r.

Units: mm, rad; costs in steps.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from pushenv.motions import STEP_LENGTH
from pushenv.physics import PhysicsParams
from pushenv.scenarios import SCENARIOS, NoiseConfig
from pushenv_planners.mdp import PushProblem
from pushenv_planners.particles import ApproachError

__all__ = [
    "BEST_HORIZON",
    "REAPPROACH_MODELS",
    "RepushConfig",
    "default_config",
    "goal_distance",
    "robot_for_distance",
]

REAPPROACH_MODELS = ("values", "simulated")


@dataclass(frozen=True)
class RepushConfig:
    """Everything that shapes the re-push tables (a hash of it keys their cache).

    distance: "robot" (the paper: the robot's distance to the goal) or "object" (§5.2's
        suggestion: the object's distance to the goal) as the r of the state [-].
    r_step, r_max: the r grid [mm] (one step of travel per cell, as eq. 9's r_{i-1} assumes).
    spread_step, spread_max: the grid of spreads phi_j, 0 .. spread_max [rad].
    thresholds: candidate phi_a [rad]; ``inf`` (never re-push) is always added.
    n_particles: particles per state (stratified over [-phi_j, phi_j]).
    approach_error: where an approach really ends (half a cell of the approach grid).
    backoff_steps: straight-back steps before a re-approach.
    reapproach: where d(psi) comes from: "values" (the paper's model: the backing-off steps plus
        the approach planner's value V_approach at the backed-off state, as the planner believes
        it) or "simulated" (the steps the approach planner takes on the env's physics).
    reapproach_cap: cap on d [steps] (a re-approach that long counts as failed).
    horizon: push steps a particle set takes before it is summarised again (1: eq. 9 as printed).
    noise: the world's noise while the particles are pushed ("-best": the scenario's, or a noise
        sweep protocol's; the paper variant models none, as eq. 9 is printed).
    goal: goal of the particle states [mm]; r grows along the diagonal from it toward (0, 0), so
        r_max must keep the robot inside the workspace (the paper's absolute push planner only
        knows its own goal, (200, 200) mm: there r_max <= 250 mm).
    """

    distance: str = "robot"
    r_step: float = STEP_LENGTH
    r_max: float = 300.0
    spread_step: float = math.radians(2.5)
    spread_max: float = math.radians(30.0)
    thresholds: tuple[float, ...] = tuple(math.radians(d) for d in (2.5, 5, 7.5, 10, 12.5, 15, 20, 25, 30))
    n_particles: int = 41
    approach_error: ApproachError = field(default_factory=ApproachError)
    backoff_steps: int = 1
    reapproach: str = "values"
    reapproach_cap: int = 150
    max_value: float = 400.0
    goal: tuple[float, float] = (225.0, 225.0)
    horizon: int = 1
    noise: NoiseConfig = field(default_factory=NoiseConfig)

    def __post_init__(self) -> None:
        if self.distance not in ("robot", "object"):
            raise ValueError(f"RepushConfig.distance must be 'robot' or 'object', got {self.distance!r}")
        if self.reapproach not in REAPPROACH_MODELS:
            raise ValueError(f"RepushConfig.reapproach must be one of {REAPPROACH_MODELS}, got {self.reapproach!r}")
        for name in ("r_step", "r_max", "spread_step", "spread_max", "max_value"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"RepushConfig.{name} must be a finite positive number, got {value!r}")
        if not self.thresholds or any(not (t > 0) for t in self.thresholds):
            raise ValueError(f"RepushConfig.thresholds must be positive angles [rad], got {self.thresholds!r}")
        if not isinstance(self.horizon, int) or self.horizon < 1:
            raise ValueError(f"RepushConfig.horizon must be an int >= 1, got {self.horizon!r}")
        for name in ("n_particles", "reapproach_cap"):
            if not isinstance(getattr(self, name), int) or getattr(self, name) < 2:
                raise ValueError(f"RepushConfig.{name} must be an int >= 2, got {getattr(self, name)!r}")
        if not isinstance(self.backoff_steps, int) or self.backoff_steps < 0:
            raise ValueError(f"RepushConfig.backoff_steps must be an int >= 0, got {self.backoff_steps!r}")

    @property
    def r_grid(self) -> np.ndarray:
        return np.arange(0.0, self.r_max + 0.5 * self.r_step, self.r_step)

    @property
    def spread_grid(self) -> np.ndarray:
        return np.arange(0.0, self.spread_max + 0.5 * self.spread_step, self.spread_step)

    @property
    def threshold_grid(self) -> np.ndarray:
        return np.array(sorted(self.thresholds) + [math.inf])

    def describe(self) -> dict[str, Any]:
        d = asdict(self)
        d["thresholds"] = list(self.thresholds)
        return d


def robot_for_distance(r: float, config: RepushConfig, params: PhysicsParams) -> tuple[float, float]:
    """Robot position on the diagonal whose robot (or object, ahead of it) lies r from the goal."""
    back = r + (params.contact_distance if config.distance == "object" else 0.0)
    u = 1.0 / math.sqrt(2.0)
    return config.goal[0] - back * u, config.goal[1] - back * u


def goal_distance(config: RepushConfig, rx: Any, ry: Any, ox: Any, oy: Any, gx: Any, gy: Any) -> Any:
    """r [mm] of eq. 9's states: the robot's or the object's distance to the goal (``config.distance``)."""
    if config.distance == "object":
        return np.sqrt((np.asarray(gx) - ox) ** 2 + (np.asarray(gy) - oy) ** 2)
    return np.sqrt((np.asarray(gx) - rx) ** 2 + (np.asarray(gy) - ry) ** 2)


BEST_HORIZON = 5  # push steps per summary of a particle set in the -best variants


def default_config(
    best: bool, push_problem: PushProblem | None, scenario: str = "paper", noise: NoiseConfig | None = None
) -> RepushConfig:
    """The variant's re-push settings. With a push problem in the absolute frame the tables'
    goal is its goal, and r stops at the workspace's size (the robot stays inside it).

    Paper: r = the robot's distance, the approach error of Table 1's cells (+-5 mm, +-5 deg).
    Best: r = the object's distance (§5.2), the smaller error that an interpolated approach
    with lookahead leaves (half of it: +-2.5 mm, +-2.5 deg), and particle sets pushed
    ``BEST_HORIZON`` steps at a time under the world's noise (``noise``, default the scenario's:
    the particles then also express the slip and deflection of ``noisy``).
    """
    extra: dict[str, Any] = {}
    if push_problem is not None and push_problem.frame == "absolute":
        extra = {"goal": tuple(push_problem.goal), "r_max": float(push_problem.params.workspace_size)}
    if best:
        return RepushConfig(
            distance="object",
            approach_error=ApproachError(2.5, math.radians(2.5)),
            horizon=BEST_HORIZON,
            noise=SCENARIOS[scenario].noise if noise is None else noise,
            **extra,
        )
    return RepushConfig(**extra)
