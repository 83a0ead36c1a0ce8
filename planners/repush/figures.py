"""The re-push planner's figures: Fig. 8 (particles after an approach, pushed) and Fig. 9 (the
eq. 9 value map and threshold policy). ``particles_data`` and ``value_map_data`` compute what
they show; ``write_figures`` draws them with ``pushenv.evaluation.figures``."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from pushenv_planners.particles import particles_after_approach, push_particles
from pushenv_planners.repush.config import RepushConfig
from pushenv_planners.repush.policy import RepushPolicy
from pushenv_planners.repush.rules import ValueThreshold

__all__ = ["particles_data", "value_map_data", "write_figures"]

FIGURE_PARTICLES = 100
FIGURE_PUSH_STEPS = 16
FIGURE_OBJECT = (98.3, 98.3)  # [mm]: where the approach ends, on the diagonal towards the goal
FIGURE_GOAL = (200.0, 200.0)  # [mm]: the paper's goal


def _config(policy: RepushPolicy) -> RepushConfig:
    return policy.rule.config if isinstance(policy.rule, ValueThreshold) else RepushConfig()


def value_map_data(policy: RepushPolicy) -> dict[str, np.ndarray] | None:
    """Fig. 9's data: r grid [mm], spread grid [rad], value (K, M) [steps], threshold (K, M)
    [rad]; None for a fixed-threshold rule (it has no tables)."""
    if not isinstance(policy.rule, ValueThreshold):
        return None
    t = policy.rule.tables
    return {"r": t.r_grid, "spread": t.spread_grid, "value": t.value, "threshold": t.threshold_grid[t.best]}


def particles_data(policy: RepushPolicy) -> dict[str, Any]:
    """Fig. 8's data: ``FIGURE_PARTICLES`` outcomes of an approach (the rule's approach error)
    pushed ``FIGURE_PUSH_STEPS`` steps by the policy's push planner under the rule's noise: robot
    and object paths (T + 1, N, 2) [mm], and the goal."""
    config, params = _config(policy), policy.params
    start = particles_after_approach(
        FIGURE_PARTICLES, FIGURE_OBJECT, FIGURE_GOAL, config.approach_error, np.random.default_rng(0), params
    )
    pushed = push_particles(policy.push, start, FIGURE_PUSH_STEPS, params, config.noise, np.random.default_rng(0))
    return {
        "robot": np.stack([pushed.robot_x, pushed.robot_y], axis=-1),
        "object": np.stack([pushed.object_x, pushed.object_y], axis=-1),
        "goal": FIGURE_GOAL,
    }


def write_figures(out: Path, policy: RepushPolicy, label: str | None = None, stem: str | None = None) -> list[Path]:
    """Fig. 8 and, for the value-based rule, Fig. 9; PNGs in ``out`` named
    ``<stem>_particles.png`` and ``<stem>_value_map.png`` (stem: the label, file-safe)."""
    from pushenv.evaluation import figures  # matplotlib: loaded only when drawing

    label = label or policy.name
    safe = "".join(c if c.isalnum() or c in "-_" else "_" for c in (stem or label))
    config = _config(policy)
    paths = []
    values = value_map_data(policy)
    if values is not None:
        paths.append(
            figures.value_map_figure(
                values["r"],
                values["spread"],
                values["value"],
                values["threshold"],
                Path(out) / f"{safe}_value_map.png",
                f"{label}: eq. 9 value and threshold (r = {config.distance}'s distance to the goal)",
            )
        )
    data = particles_data(policy)
    paths.append(
        figures.particles_figure(
            data["robot"],
            data["object"],
            data["goal"],
            Path(out) / f"{safe}_particles.png",
            f"{label}: {FIGURE_PARTICLES} particles after an approach (+-{config.approach_error.position:g} mm), "
            f"pushed {FIGURE_PUSH_STEPS} steps",
        )
    )
    return paths
