"""A sweep's Markdown summary: per (algorithm, scenario), each trial's success rate per protocol."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from pushenv_agents.config import TrainConfig

from .sweep_grid import Grid

__all__ = ["summary_tables"]


def _cell(record: Mapping[str, Any], protocol: str) -> str:
    status = record.get("status", "pending")
    if status != "done":
        return status
    summary = record["eval"][protocol]["summary"]
    return f"{summary['successes']}/{summary['episodes']}, {100 * summary['success_rate']:.1f} %"


def summary_tables(grid: Grid, trials: Mapping[str, Mapping[str, Any]]) -> str:
    """One table per (algo, scenario): a row per trial (hyperparameters, seed), a column per protocol."""
    lines: list[str] = []
    for algo in grid.algos:
        for scenario in grid.scenarios:
            rows = [t for t in grid.trials() if t.algo == algo and t.scenario == scenario]
            steps = TrainConfig(algo=algo, scenario=scenario, total_timesteps=grid.total_timesteps).total_timesteps
            lines += [f"### {algo} trained on `{scenario}` ({steps} steps per trial)", ""]
            lines.append(
                "| hyperparameters | seed | " + " | ".join(f"`{p}`" for p in grid.protocols) + " | train [s] |"
            )
            lines.append("|---|---:|" + "---|" * len(grid.protocols) + "---:|")
            for trial in rows:
                record = trials.get(trial.id, {})
                hp = ", ".join(f"{k}={v}" for k, v in trial.hp) or "defaults"
                cells = " | ".join(_cell(record, p) for p in grid.protocols)
                seconds = record.get("train_seconds")
                lines.append(f"| {hp} | {trial.seed} | {cells} | {'-' if seconds is None else f'{seconds:.0f}'} |")
            lines.append("")
    return "\n".join(lines)
