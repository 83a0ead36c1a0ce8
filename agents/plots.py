"""Learning curves across training seeds: one figure per training scenario.

The model cards (``<name>.json`` beside each shipped model, written by ``pushenv_agents.ship.ship``)
hold each run's learning curve: the evaluations made during training (deterministic policy on
the unshaped env, the run's evaluation seeds), one point per evaluation. Cards are grouped by
their ``algo``, ``scenario`` and ``config.seed`` fields, whatever their file names.

Across seeds, each figure draws the mean and a 95 % stratified-bootstrap interval of that mean
(``pushenv.evaluation.aggregate.stratified_bootstrap_ci`` with ``statistic=np.mean``, the seeds
as runs and one task column), at each evaluation step every seed has, and on a common grid of
wall-clock times (the seeds' evaluation times inside the range every seed covers), onto which
each seed's curve is linearly interpolated.
"""

from __future__ import annotations

import functools
import hashlib
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from pushenv.evaluation import aggregate
from pushenv.evaluation.aggregate import BOOTSTRAP_REPS, stratified_bootstrap_ci
from pushenv.io import atomic_write_bytes, complete_groups, load_json, read_bounded
from pushenv.scenarios import SCENARIOS
from pushenv_agents.config import ALGOS
from pushenv_agents.paths import MAX_MODEL_BYTES

__all__ = [
    "METRICS",
    "Band",
    "SeedCurve",
    "figure_path",
    "plot_learning_curves",
    "read_learning_curves",
    "step_band",
    "time_band",
    "time_grid",
]

METRICS = ("success_rate", "mean_reward")  # the two quantities of each evaluation point


@dataclass(frozen=True)
class SeedCurve:
    """One training seed's learning curve, read from its model card ``source``.

    ``wall_time_s`` is NaN where the point has no time. ``times`` / ``timed`` are the points of
    the wall-clock panels: the indices of the timed points and their times since the start of
    training, a clock that goes back (a resumed run restarts it) being continued from the time
    of the point before (so the time lost between that evaluation and the resumed checkpoint is
    not counted: a lower bound).
    """

    algo: str
    scenario: str
    seed: int
    source: Path
    timesteps: np.ndarray  # int64, strictly increasing
    success_rate: np.ndarray
    mean_reward: np.ndarray
    wall_time_s: np.ndarray
    selected_timesteps: int | None  # the evaluation whose model was shipped

    def values(self, metric: str) -> np.ndarray:
        if metric not in METRICS:
            raise ValueError(f"metric must be one of {METRICS}, got {metric!r}")
        return np.asarray(getattr(self, metric))

    @property
    def timed(self) -> np.ndarray:
        return np.flatnonzero(np.isfinite(self.wall_time_s))

    @property
    def times(self) -> np.ndarray:
        raw = self.wall_time_s[self.timed]
        out = np.empty_like(raw)
        offset = 0.0
        for i, t in enumerate(raw):
            if i > 0 and t < raw[i - 1]:
                offset = out[i - 1]
            out[i] = t + offset
        return out

    @property
    def selected_index(self) -> int | None:
        if self.selected_timesteps is None:
            return None
        hits = np.flatnonzero(self.timesteps == self.selected_timesteps)
        return int(hits[0]) if hits.size else None


@dataclass(frozen=True)
class Band:
    """The seeds' mean and its 95 % interval at each ``x`` (env steps, or seconds of training)."""

    x: np.ndarray
    mean: np.ndarray
    low: np.ndarray
    high: np.ndarray
    n_seeds: int


def _number(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ValueError(f"{where} must be a finite number, got {value!r}")
    return float(value)


def _check_card_describes_model(path: Path, card: dict[str, Any]) -> None:
    """ValueError naming both files if the card's ``model_sha256`` is not the digest of the model
    beside it (``NAME.zip`` for ``NAME.json``): a card of another model is never drawn as this one's."""
    recorded = card.get("model_sha256")
    model = path.with_suffix(".zip")
    if recorded is None or not model.is_file():
        return
    digest = hashlib.sha256(read_bounded(model, MAX_MODEL_BYTES, "model file")).hexdigest()
    if digest != recorded:
        raise ValueError(
            f"{path} describes another model than {model} (its model_sha256 is {str(recorded)[:16]}..., "
            f"the file's {digest[:16]}...); ship the pair again"
        )


def _read_card(path: Path) -> SeedCurve | None:
    """The card's curve; None for a card without a learning curve (or a JSON file that is no card)."""
    card = load_json(path)  # CorruptFileError naming the file
    if not isinstance(card, dict) or not card.get("learning_curve"):
        return None
    _check_card_describes_model(path, card)
    config = card.get("config")
    seed = config.get("seed") if isinstance(config, dict) else None
    algo, scenario, points = card.get("algo"), card.get("scenario"), card["learning_curve"]
    if not isinstance(algo, str) or not isinstance(scenario, str):
        raise ValueError(f"{path}: a model card needs string 'algo' and 'scenario' fields")
    if isinstance(seed, bool) or not isinstance(seed, int):
        raise ValueError(f"{path}: a model card needs an integer 'config.seed', got {seed!r}")
    if not isinstance(points, list) or not all(isinstance(p, dict) for p in points):
        raise ValueError(f"{path}: 'learning_curve' must be a list of points (objects)")
    steps, success, reward, wall = [], [], [], []
    for i, p in enumerate(points):
        where = f"{path}: learning_curve[{i}]"
        step = p.get("timesteps")
        if isinstance(step, bool) or not isinstance(step, int):
            raise ValueError(f"{where}.timesteps must be an integer, got {step!r}")
        steps.append(step)
        success.append(_number(p.get("success_rate"), f"{where}.success_rate"))
        reward.append(_number(p.get("mean_reward"), f"{where}.mean_reward"))
        t = p.get("wall_time_s")
        wall.append(float(t) if isinstance(t, int | float) and not isinstance(t, bool) else math.nan)
    timesteps = np.asarray(steps, dtype=np.int64)
    if np.any(np.diff(timesteps) <= 0):
        raise ValueError(f"{path}: learning_curve timesteps must increase, got {steps}")
    selected = card.get("selected_checkpoint")
    chosen = selected.get("timesteps") if isinstance(selected, dict) else None
    return SeedCurve(
        algo=algo,
        scenario=scenario,
        seed=seed,
        source=path,
        timesteps=timesteps,
        success_rate=np.asarray(success),
        mean_reward=np.asarray(reward),
        wall_time_s=np.asarray(wall),
        selected_timesteps=chosen if isinstance(chosen, int) and not isinstance(chosen, bool) else None,
    )


def _same_curve(a: SeedCurve, b: SeedCurve) -> bool:
    return (
        np.array_equal(a.timesteps, b.timesteps)
        and all(np.array_equal(a.values(m), b.values(m)) for m in METRICS)
        and np.array_equal(a.wall_time_s, b.wall_time_s, equal_nan=True)
        and a.selected_timesteps == b.selected_timesteps
    )


def _order(names: Sequence[str], known: Sequence[str]) -> list[str]:
    """``names`` in the order of ``known``, the others after them, sorted."""
    return sorted(set(names), key=lambda n: (known.index(n) if n in known else len(known), n))


def read_learning_curves(models_dir: str | os.PathLike[str]) -> dict[tuple[str, str], list[SeedCurve]]:
    """{(scenario, algo): its seeds' curves, by seed} from the JSON cards of ``models_dir``.

    Cards without a learning curve are skipped; an unreadable card is a ``CorruptFileError`` and
    a malformed one a ``ValueError``, each naming the file. Two cards of the same algorithm,
    scenario and seed count once if their curves are equal, and are a ``ValueError`` otherwise.
    Keys come in the order of the scenarios (``pushenv.scenarios.SCENARIOS``) and algorithms
    (``pushenv_agents.AGENT_NAMES``), unknown names after them.
    """
    found: dict[tuple[str, str, int], SeedCurve] = {}
    complete_groups(models_dir)  # a ship killed between its model and its card is finished first
    for path in sorted(Path(models_dir).glob("*.json")):
        curve = _read_card(path)
        if curve is None:
            continue
        key = (curve.scenario, curve.algo, curve.seed)
        if key in found:
            if not _same_curve(found[key], curve):
                raise ValueError(
                    f"{found[key].source} and {path}: two different learning curves of "
                    f"{curve.algo} on {curve.scenario}, seed {curve.seed}"
                )
            continue
        found[key] = curve
    scenarios = _order([k[0] for k in found], list(SCENARIOS))
    algos = _order([k[1] for k in found], list(ALGOS))
    grouped: dict[tuple[str, str], list[SeedCurve]] = {}
    for scenario in scenarios:
        for algo in algos:
            seeds = sorted((c for (s, a, _), c in found.items() if (s, a) == (scenario, algo)), key=lambda c: c.seed)
            if seeds:
                grouped[(scenario, algo)] = seeds
    return grouped


def _band(x: np.ndarray, values: np.ndarray, reps: int) -> Band:
    """Mean over the rows of ``values`` (seeds, points) and its bootstrap interval at each point;
    with one seed the interval is that seed's value (what the bootstrap gives), without resampling."""
    n_seeds = values.shape[0]
    if n_seeds == 1:
        row = values[0].astype(np.float64)
        return Band(x, row, row.copy(), row.copy(), 1)
    stats = np.array([stratified_bootstrap_ci(values[:, [j]], statistic=np.mean, reps=reps) for j in range(x.size)])
    stats = stats.reshape(x.size, 3)
    return Band(x, stats[:, 0], stats[:, 1], stats[:, 2], n_seeds)


def step_band(seeds: Sequence[SeedCurve], metric: str, reps: int = BOOTSTRAP_REPS) -> Band:
    """The band against env steps, at the evaluation steps every seed has."""
    if not seeds:
        raise ValueError("step_band needs at least one seed")
    common = seeds[0].timesteps
    for s in seeds[1:]:
        common = np.intersect1d(common, s.timesteps)
    values = np.array([s.values(metric)[np.searchsorted(s.timesteps, common)] for s in seeds]).reshape(len(seeds), -1)
    return _band(common, values, reps)


def time_grid(seeds: Sequence[SeedCurve]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(grid [s], success rates, mean rewards): the common wall-clock grid, every seed's timed point
    inside the range all the seeds cover (from the latest first time to the earliest last one),
    and each seed's curve linearly interpolated onto it (one row per seed). Since every seed's
    curve bends only at its own points, the mean over seeds is exact between grid points too.
    The grid is empty if the ranges do not overlap or a seed has no timed point."""
    if not seeds or any(s.timed.size == 0 for s in seeds):
        empty = np.empty((len(seeds), 0))
        return np.empty(0), empty, empty.copy()
    lo = max(float(s.times[0]) for s in seeds)
    hi = min(float(s.times[-1]) for s in seeds)
    knots = np.unique(np.concatenate([s.times for s in seeds]))
    grid = knots[(knots >= lo) & (knots <= hi)]
    success, reward = (
        np.array([np.interp(grid, s.times, s.values(m)[s.timed]) for s in seeds]).reshape(len(seeds), grid.size)
        for m in METRICS
    )
    return grid, success, reward


def time_band(seeds: Sequence[SeedCurve], metric: str, reps: int = BOOTSTRAP_REPS) -> Band | None:
    """The band against wall-clock time on ``time_grid`` of the seeds with a timed point (a seed
    without any is left out of the wall-clock panels); None if that grid is empty."""
    grid, success, reward = time_grid([s for s in seeds if s.timed.size])
    if grid.size == 0:
        return None
    return _band(grid, success if metric == "success_rate" else reward, reps)


def figure_path(out_dir: str | os.PathLike[str], scenario: str) -> Path:
    """``out_dir/learning_curves_<scenario>.png``."""
    return Path(out_dir) / f"learning_curves_{scenario}.png"


def _colour(algo: str, algos: Sequence[str]) -> str:
    known = list(ALGOS) + sorted(a for a in algos if a not in ALGOS)
    return f"C{known.index(algo) % 10}"


def _label(algo: str, seeds: Sequence[SeedCurve], row: int, band: Band | None) -> str:
    """The legend entry of an algorithm: its number of seeds, and what the panel lacks."""
    n = len(seeds)
    if row == 1:
        timed = sum(1 for s in seeds if s.timed.size)
        if timed == 0:
            return f"{algo} ({n} seed{'s' if n != 1 else ''}, none with wall times)"
        if band is None:
            return f"{algo} ({timed} seed{'s' if timed != 1 else ''}; their times do not overlap: no mean)"
        if timed < n:
            return f"{algo} ({timed} of {n} seeds with wall times{', no band' if timed == 1 else ''})"
    return f"{algo} ({n} seed{'s' if n != 1 else ''}{', no band' if n == 1 else ''})"


def plot_learning_curves(
    out_dir: str | os.PathLike[str], models_dir: str | os.PathLike[str], *, reps: int = BOOTSTRAP_REPS
) -> list[Path]:
    """One figure per training scenario with cards in ``models_dir``,
    ``out_dir/learning_curves_<scenario>.png`` (written atomically); returns the files in scenario
    order. ``FileNotFoundError`` if no card has a learning curve. ``reps``: bootstrap resamples.
    A figure whose curves, code and style are those of a figure drawn before comes from the
    pushenv cache (``pushenv.evaluation.figures.memo_png``)."""
    from pushenv.evaluation.figures import memo_png

    grouped = read_learning_curves(models_dir)
    if not grouped:
        raise FileNotFoundError(f"no learning curves (model JSON cards with 'learning_curve') in {models_dir}")
    algos = [a for _, a in grouped]
    written = []
    for scenario in dict.fromkeys(s for s, _ in grouped):
        curves = {algo: grouped[(s, algo)] for s, algo in grouped if s == scenario}
        shown = {a: [replace(seed, source=Path(seed.source.name)) for seed in seeds] for a, seeds in curves.items()}
        inputs = {"scenario": scenario, "curves": shown, "algos": algos, "reps": reps}  # not the cards' folder
        draw = functools.partial(_figure, scenario, curves, algos, reps)
        png = memo_png("learning-curves", inputs, draw, code=[__file__, aggregate.__file__])
        out = figure_path(out_dir, scenario)
        atomic_write_bytes(out, png)
        written.append(out)
    return written


def _figure(scenario: str, curves: dict[str, list[SeedCurve]], algos: list[str], reps: int) -> bytes:
    """One scenario's learning-curve figure (``plot_learning_curves``), as PNG bytes."""
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    fig, axes = plt.subplots(2, 2, figsize=(11.0, 7.6), sharex="row")
    for algo, seeds in curves.items():
        colour = _colour(algo, algos)
        timed = [s for s in seeds if s.timed.size]
        for col, metric in enumerate(METRICS):
            scale = 100.0 if metric == "success_rate" else 1.0
            for row, band in enumerate((step_band(seeds, metric, reps), time_band(seeds, metric, reps))):
                ax = axes[row, col]
                to_x = 1e-6 if row == 0 else 1 / 60
                for s in seeds if row == 0 else timed:
                    xs = s.timesteps if row == 0 else s.times
                    ys = s.values(metric) if row == 0 else s.values(metric)[s.timed]
                    ax.plot(xs * to_x, ys * scale, "-", color=colour, linewidth=0.7, alpha=0.45)
                    k = s.selected_index
                    if k is not None and (row == 0 or k in s.timed):
                        x_star = s.timesteps[k] if row == 0 else s.times[np.flatnonzero(s.timed == k)[0]]
                        ax.plot(x_star * to_x, s.values(metric)[k] * scale, "*", color=colour, markersize=10)
                ax.plot([], [], "-", color=colour, linewidth=2.0, label=_label(algo, seeds, row, band))
                if band is None:
                    continue
                ax.plot(band.x * to_x, band.mean * scale, "-", color=colour, linewidth=2.0)
                if band.n_seeds > 1:
                    ax.fill_between(band.x * to_x, band.low * scale, band.high * scale, color=colour, alpha=0.2)
    for row, xlabel in enumerate(("environment steps [millions]", "wall-clock training time [min]")):
        axes[row, 0].set_ylabel("success rate [%]")
        axes[row, 0].set_ylim(-3, 106)  # the best evaluation's star at 100 % clear of the frame
        axes[row, 1].set_ylabel("return [steps]\n(unshaped: -steps, -failure cost per failure)")
        for ax in axes[row]:
            ax.set_xlabel(xlabel)
            ax.grid(alpha=0.3)
        handles, _ = axes[row, 0].get_legend_handles_labels()
        handles += [
            Line2D([], [], color="grey", linewidth=0.7, alpha=0.6, label="one seed"),
            Line2D([], [], color="grey", marker="*", linestyle="", markersize=10, label="selected checkpoint"),
        ]
        axes[row, 0].legend(handles=handles, fontsize=8, loc="lower right")
    fig.suptitle(
        f"Learning curves, training scenario '{scenario}': deterministic policy on the unshaped env, "
        "training-side evaluation seeds\nthick line: mean over seeds; band: its 95 % stratified-bootstrap "
        "interval over seeds; thin lines: seeds; star: each seed's selected checkpoint",
        fontsize=9,
    )
    fig.tight_layout()
    buffer = io.BytesIO()
    try:
        fig.savefig(buffer, dpi=120, format="png")
    finally:
        plt.close(fig)
    return buffer.getvalue()
