"""The learning-curve figure: success rate against environment steps, one line per agent."""

from __future__ import annotations

import os
from pathlib import Path

from pushenv.io import atomic_path, load_json

Curve = tuple[list[int], list[float], int | None]  # env steps, success rates, shipped checkpoint's steps


def learning_curves(models_dir: Path) -> dict[str, Curve]:
    """{model name: (env steps, evaluation success rates, selected steps)} from ``models_dir``'s JSON cards."""
    curves: dict[str, Curve] = {}
    for card_path in sorted(models_dir.glob("*.json")):
        card = load_json(card_path)
        points = card.get("learning_curve") if isinstance(card, dict) else None
        if not points:
            continue
        selected = card.get("selected_checkpoint") or {}
        curves[card.get("name", card_path.stem)] = (
            [int(p["timesteps"]) for p in points],
            [float(p["success_rate"]) for p in points],
            int(selected["timesteps"]) if "timesteps" in selected else None,
        )
    return curves


def plot_learning_curves(out_path: str | os.PathLike[str], models_dir: Path) -> Path:
    """Write the figure to ``out_path`` (format by extension); FileNotFoundError if no curves."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    curves = learning_curves(models_dir)
    if not curves:
        raise FileNotFoundError(f"no learning curves (model JSON cards with 'learning_curve') in {models_dir}")
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    for name, (steps, rates, selected) in curves.items():
        style = "-" if name.startswith("ppo") else "--"
        (line,) = ax.plot(
            [s / 1e6 for s in steps], [100 * r for r in rates], style, marker="o", markersize=3, label=name
        )
        if selected in steps:
            rate = rates[steps.index(selected)]
            ax.plot(selected / 1e6, 100 * rate, "*", color=line.get_color(), markersize=12)
    ax.set_xlabel("environment steps [millions]")
    ax.set_ylabel("evaluation success rate [%]")
    ax.set_ylim(-3, 103)
    ax.grid(alpha=0.3)
    ax.legend(title="agent (algo-training scenario)")
    ax.set_title("Learning curves (deterministic policy, unshaped env; * = shipped checkpoint)", fontsize=9)
    fig.tight_layout()
    out = Path(out_path)
    with atomic_path(out) as tmp:
        fig.savefig(tmp, dpi=120)
    plt.close(fig)
    return out
