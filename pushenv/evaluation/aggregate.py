"""Statistics across training seeds: the interquartile mean, stratified-bootstrap intervals and
the probability of improvement (Agarwal et al., "Deep Reinforcement Learning at the Edge of
the Statistical Precipice", NeurIPS 2021; the estimators of their ``rliable`` library).

Scores are arrays of shape (runs, tasks): one row per training seed, one column per task (a
protocol, or an episode). Numpy only, seeded: the same call gives the same interval. The
tests check them against hand-computed cases, against simulated data with a known mean, and
against ``rliable``'s values on a fixed sample.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any

import numpy as np

__all__ = ["BOOTSTRAP_REPS", "iqm", "probability_of_improvement", "stratified_bootstrap_ci"]

BOOTSTRAP_REPS = 5000  # bootstrap resamples: intervals reproducible to ~0.005 on success rates


def _scores(scores: Any, name: str = "scores") -> np.ndarray:
    array = np.asarray(scores, dtype=np.float64)
    if array.ndim == 1:
        array = array[:, None]
    if array.ndim != 2 or array.shape[0] < 1 or array.shape[1] < 1:
        raise ValueError(f"{name} must have shape (runs, tasks) with at least one of each, got {np.shape(scores)}")
    if not np.isfinite(array).all():
        raise ValueError(f"{name} must be finite")
    return array


def iqm(scores: Any) -> float:
    """Interquartile mean of every score pooled: ``int(0.25 n)`` scores cut off each end, the rest
    averaged, as ``scipy.stats.trim_mean(x, 0.25)`` (and rliable): the middle 3 of 5 seeds, robust
    to one outlying seed unlike the mean; with fewer than 4 scores, the mean."""
    flat = np.sort(_scores(scores).ravel())
    cut = int(0.25 * flat.size)
    return float(flat[cut : flat.size - cut].mean())


def _iqm_batched(samples: np.ndarray) -> np.ndarray:
    flat = np.sort(samples.reshape(samples.shape[0], -1), axis=1)
    cut = int(0.25 * flat.shape[1])
    return flat[:, cut : flat.shape[1] - cut].mean(axis=1)


def _mean_batched(samples: np.ndarray) -> np.ndarray:
    return samples.reshape(samples.shape[0], -1).mean(axis=1)


# The statistics evaluated on all resamples at once (the same values as one call per resample).
_BATCHED: dict[Callable[..., Any], Callable[[np.ndarray], np.ndarray]] = {iqm: _iqm_batched, np.mean: _mean_batched}


def stratified_bootstrap_ci(
    scores: Any,
    statistic: Callable[[np.ndarray], float] = iqm,
    reps: int = BOOTSTRAP_REPS,
    confidence: float = 0.95,
    seed: int = 0,
) -> tuple[float, float, float]:
    """(point estimate, low, high): percentile interval of ``statistic`` over bootstrap samples
    that resample the runs with replacement within each task (column) independently."""
    data = _scores(scores)
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence}")
    if reps < 1:
        raise ValueError(f"reps must be >= 1, got {reps}")
    runs, tasks = data.shape
    samples = data.ravel().take(_resample_index(seed, reps, runs, tasks))  # (reps, runs, tasks)
    batched = getattr(statistic, "batched", None) or _BATCHED.get(statistic)
    estimates = batched(samples) if batched is not None else np.array([statistic(sample) for sample in samples])
    tail = 100.0 * (1.0 - confidence) / 2.0
    low, high = np.percentile(estimates, [tail, 100.0 - tail])
    return float(statistic(data)), float(low), float(high)


@functools.lru_cache(maxsize=8)
def _resample_index(seed: int, reps: int, runs: int, tasks: int) -> np.ndarray:
    """Flat indices into a (runs, tasks) array of every resample's rows, (reps, runs, tasks): one
    draw ``default_rng(seed).integers(0, runs, (reps, runs, tasks))``, row r of column c at
    ``r * tasks + c``. The same for every call with these arguments (a learning curve's band
    asks for it at each of its points), so it is kept (read-only)."""
    rows = np.random.default_rng(seed).integers(0, runs, size=(reps, runs, tasks))
    index = rows * tasks + np.arange(tasks)
    index.flags.writeable = False
    return index


def probability_of_improvement(x: Any, y: Any) -> float:
    """P(X > Y) + P(X = Y) / 2 for a run of X and a run of Y on the same task, averaged over
    tasks: 0.5 for identical score sets, 1 when every X score beats every Y score.

    ``x`` (runs_x, tasks) and ``y`` (runs_y, tasks) share their tasks (e.g. the episodes of a
    protocol: an agent's seeds against a deterministic planner's single run).
    """
    a, b = _scores(x, "x"), _scores(y, "y")
    if a.shape[1] != b.shape[1]:
        raise ValueError(f"x and y must score the same tasks, got {a.shape[1]} and {b.shape[1]} columns")
    wins = (a[:, None, :] > b[None, :, :]).mean(axis=(0, 1))
    ties = (a[:, None, :] == b[None, :, :]).mean(axis=(0, 1))
    return float((wins + 0.5 * ties).mean())
