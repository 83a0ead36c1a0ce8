"""An agent trained with several seeds, as one entry of a comparison: its across-seed aggregate.

A comparison runs every training seed of an agent as a policy of its own, labelled
``<name>@<seed>`` (``ppo@0`` .. ``ppo@4``), on the same episodes as every other policy. This
module knows nothing of agents: it groups run labels of that form and summarizes a group.

Estimators (``pushenv.evaluation.aggregate``; Agarwal et al. 2021):

- **success rate**: the mean and the interquartile mean (IQM) of the seeds' success rates,
  each with a 95 % stratified-bootstrap interval. The scores are one column of per-seed rates,
  shape (seeds, 1), so the bootstrap resamples whole seeds: the interval says how much the
  result depends on the training seed, which is what several seeds are for. (One column per
  episode of 0/1 successes would resample the seeds independently per episode, breaking each
  seed's run into pieces and narrowing the interval below the seeds' real spread; and the IQM
  of 0/1 scores is 0 or 1 whenever the pooled rate is below 25 % or above 75 %.) The IQM cuts
  25 % of the seeds, rounded down, from each end (``scipy.stats.trim_mean``'s rule, as rliable):
  with fewer than 4 seeds it is the mean, with 5 the mean of the middle 3. The protocol's
  episodes are fixed and shared by every policy, so the interval is over training seeds on this
  set of episodes, not over episodes.
- **steps and counts**: the mean over seeds of each seed's value (mean steps over successes:
  over the seeds with a success).
- **probability of improvement** over a reference run (``REFERENCE``, the best planner, when
  it ran): P(a seed's episode score > the reference's on the same episode) + P(tie) / 2,
  averaged over episodes and seeds; the score is the episode's return (the env's, unshaped:
  -1 per step, a failure also paying the failure cost), so it weighs success and speed as the
  task's objective does. Each seed's value is its own average over the episodes, and the
  interval resamples whole seeds, as for the success rate (rliable resamples each task's runs
  apart, which with the episodes as tasks would break each seed's run into pieces and leave out
  the seeds' spread).
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np

from pushenv.evaluation.aggregate import BOOTSTRAP_REPS, iqm, probability_of_improvement, stratified_bootstrap_ci

__all__ = [
    "CONFIDENCE",
    "MIN_SEEDS",
    "REFERENCE",
    "SEED_LABEL",
    "aggregate_seeds",
    "aggregated_labels",
    "seed_groups",
    "seed_label",
    "split_seed_label",
]

SEED_LABEL = re.compile(r"(?P<name>.+)@(?P<seed>0|[1-9][0-9]*)")  # a run of one training seed: ``ppo@3``
REFERENCE = "repush-best"  # the run the probability of improvement compares with (the best planner)
CONFIDENCE = 0.95
MIN_SEEDS = 2  # fewer seeds make no aggregate: the one run is an ordinary policy row

# Per-seed summary fields averaged over the seeds (``report.PolicySummary``'s names).
MEANS = (
    "successes",
    "mean_steps_success",
    "steps_over_bound",
    "mean_steps_all",
    "mean_repush",
    "failures",
    "truncated",
    "mean_return",
)


def seed_label(name: str, seed: int) -> str:
    """The run label of ``name``'s training seed ``seed``: ``ppo@3``."""
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
    if not isinstance(name, str) or not name or "@" in name:
        raise ValueError(f"name must be a non-empty string without '@', got {name!r}")
    return f"{name}@{seed}"


def split_seed_label(label: str) -> tuple[str, int] | None:
    """``(name, seed)`` of a label ``name@seed``, else None."""
    match = SEED_LABEL.fullmatch(label)
    return (match.group("name"), int(match.group("seed"))) if match else None


def seed_groups(labels: Iterable[str], names: Iterable[str]) -> dict[str, list[tuple[int, str]]]:
    """For each of ``names`` with runs of at least ``MIN_SEEDS`` seeds among ``labels``: its
    ``(seed, label)`` pairs in ascending seed order."""
    wanted = list(dict.fromkeys(names))
    found: dict[str, list[tuple[int, str]]] = {name: [] for name in wanted}
    for label in labels:
        parsed = split_seed_label(label)
        if parsed is not None and parsed[0] in found:
            found[parsed[0]].append((parsed[1], label))
    return {name: sorted(pairs) for name, pairs in found.items() if len(pairs) >= MIN_SEEDS}


def _interval(scores: np.ndarray, statistic: Any, seed: int) -> dict[str, float]:
    estimate, low, high = stratified_bootstrap_ci(scores, statistic, BOOTSTRAP_REPS, CONFIDENCE, seed)
    return {"estimate": estimate, "low": low, "high": high}


def _mean_of(values: Sequence[float | None]) -> float | None:
    present = [float(v) for v in values if v is not None]
    return sum(present) / len(present) if present else None


def aggregate_seeds(
    name: str,
    seeds: Sequence[int],
    summaries: Sequence[Mapping[str, Any]],
    returns: Sequence[Sequence[float]],
    reference: tuple[str, Sequence[float]] | None = None,
) -> dict[str, Any]:
    """The across-seed record of ``name`` from its seeds' summaries (``report.summarize``'s
    fields, one per seed, in ``seeds`` order) and per-episode returns (one list per seed, in
    protocol order); ``reference``: (label, per-episode returns on the same episodes) for the
    probability of improvement, or None. ValueError for seeds, summaries and returns that do
    not match."""
    if len(seeds) < 1 or not (len(seeds) == len(summaries) == len(returns)):
        raise ValueError(
            f"{name}: need one summary and one list of returns per seed, got {len(seeds)} seeds, "
            f"{len(summaries)} summaries and {len(returns)} return lists"
        )
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"{name}: a seed is repeated: {list(seeds)}")
    episodes = {int(s["episodes"]) for s in summaries}
    lengths = {len(r) for r in returns}
    if len(episodes) != 1 or lengths != episodes:
        raise ValueError(f"{name}: the seeds did not run the same episodes ({sorted(episodes)} / {sorted(lengths)})")
    rates = np.array([[float(s["success_rate"])] for s in summaries])  # (seeds, 1 task)
    record: dict[str, Any] = {
        "label": f"{name} ({len(seeds)} seed{'s' if len(seeds) != 1 else ''})",
        "runs": [str(s["policy"]) for s in summaries],
        "seeds": [int(k) for k in seeds],
        "episodes": episodes.pop(),
        "success_rate": {
            "per_seed": [float(r) for r in rates[:, 0]],
            "mean": _interval(rates, np.mean, 0),
            "iqm": _interval(rates, iqm, 0),
        },
    }
    for field in MEANS:
        per_seed = [s[field] for s in summaries]
        record[field] = {"per_seed": per_seed, "mean": _mean_of(per_seed)}
    record["probability_of_improvement"] = None
    if reference is not None:
        ref_label, ref_returns = reference
        scores = np.asarray(returns, dtype=np.float64)  # (seeds, episodes)
        ref = np.asarray(ref_returns, dtype=np.float64)[None, :]
        if ref.shape[1] != scores.shape[1]:
            raise ValueError(
                f"{name}: reference {ref_label!r} ran {ref.shape[1]} episodes, the seeds {scores.shape[1]}"
            )
        # each seed's own P(improvement) over the episodes, then the interval over whole seeds, as
        # for the success rate: it then holds the seeds' spread, not only the episodes'
        improvement = np.array([[probability_of_improvement(row[None, :], ref)] for row in scores])
        record["probability_of_improvement"] = {
            "reference": ref_label,
            "score": "episode return",
            "per_seed": [float(v) for v in improvement[:, 0]],
            **_interval(improvement, np.mean, 0),
        }
    return record


def aggregated_labels(document: Mapping[str, Any]) -> set[str]:
    """The run labels of a results document that belong to an across-seed aggregate."""
    return {label for agg in document.get("aggregates", {}).values() for label in agg["runs"]}
