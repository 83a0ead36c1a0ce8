"""Summaries of a protocol's runs: per-policy statistics, paired tests, JSON and Markdown.

Mean steps are given two ways, since they answer different questions: over successful
episodes only (how fast a policy is when it works; the paper's "average of steps" is most
likely this) and over all episodes (failures count with the steps they took before leaving
the workspace or hitting the step limit).

An agent trained with several seeds runs as one policy per seed (``ppo@0``, ``ppo@1``, ...);
``results_document(..., aggregate=["ppo"])`` keeps every seed's summary and episodes and adds
its across-seed record (``pushenv.evaluation.seeds``) under ``aggregates``. The tables show
such an agent as one row of across-seed statistics, and ``markdown_table`` adds the table
"Across training seeds" with every seed's rate.
"""

from __future__ import annotations

import datetime as _dt
import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from pushenv.evaluation.aggregate import BOOTSTRAP_REPS
from pushenv.evaluation.protocols import Protocol
from pushenv.evaluation.runner import PolicyRun
from pushenv.evaluation.seeds import CONFIDENCE, MEANS, REFERENCE, aggregate_seeds, seed_groups
from pushenv.evaluation.stats import (
    PERMUTATIONS,
    discordant_pairs,
    mcnemar_exact,
    paired_permutation_test,
    permutation_floor,
    wilson_interval,
)
from pushenv.io import atomic_write_json, atomic_write_text

__all__ = [
    "PolicySummary",
    "summarize",
    "pairwise_mcnemar",
    "results_document",
    "rate_interval",
    "table_rows",
    "seed_aggregates",
    "seeds_table",
    "markdown_table",
    "noise_sweep",
    "noise_sweep_table",
    "row_label",
    "versus_reference",
    "threshold_sweep_table",
    "write_results",
]


@dataclass(frozen=True)
class PolicySummary:
    policy: str
    episodes: int
    successes: int
    failures: int  # left the workspace
    truncated: int  # hit the step limit
    success_rate: float
    wilson_low: float
    wilson_high: float
    mean_steps_success: float | None  # over successful episodes (None if there are none)
    mean_steps_all: float
    mean_bound_success: float | None  # straight-line bound over the same successful episodes [steps]
    steps_over_bound: float | None  # mean_steps_success / mean_bound_success
    mean_repush: float
    mean_return: float  # the env's return: -1 per step, a failure also pays the failure cost [steps]
    compute_seconds: float

    def as_dict(self) -> dict[str, Any]:
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


def _mean(values: list[float]) -> float | None:
    return sum(values) / len(values) if values else None


def summarize(run: PolicyRun) -> PolicySummary:
    results = run.results
    n = len(results)
    wins = [r for r in results if r.success]
    low, high = wilson_interval(len(wins), n)
    mean_success = _mean([float(r.steps) for r in wins])
    mean_bound = _mean([float(r.bound) for r in wins])
    return PolicySummary(
        policy=run.spec.label,
        episodes=n,
        successes=len(wins),
        failures=sum(r.failure for r in results),
        truncated=sum(r.truncated for r in results),
        success_rate=len(wins) / n if n else 0.0,
        wilson_low=low,
        wilson_high=high,
        mean_steps_success=mean_success,
        mean_steps_all=_mean([float(r.steps) for r in results]) or 0.0,
        mean_bound_success=mean_bound,
        steps_over_bound=mean_success / mean_bound if mean_success and mean_bound else None,
        mean_repush=_mean([float(r.n_repush) for r in results]) or 0.0,
        mean_return=_mean([r.episode_return for r in results]) or 0.0,
        compute_seconds=run.compute_seconds,
    )


def pairwise_mcnemar(runs: Mapping[str, PolicyRun]) -> dict[str, dict[str, dict[str, float]]]:
    """For every ordered pair (a, b): discordant counts and the exact McNemar p-value."""
    table: dict[str, dict[str, dict[str, float]]] = {}
    for a, run_a in runs.items():
        table[a] = {}
        for b, run_b in runs.items():
            if a == b:
                continue
            _check_paired(run_a, run_b)
            a_only, b_only = discordant_pairs([r.success for r in run_a.results], [r.success for r in run_b.results])
            table[a][b] = {"a_only": a_only, "b_only": b_only, "p": mcnemar_exact(a_only, b_only)}
    return table


def _check_paired(a: PolicyRun, b: PolicyRun) -> None:
    if [r.seed for r in a.results] != [r.seed for r in b.results]:
        raise ValueError(f"policies {a.spec.label!r} and {b.spec.label!r} did not run on the same seeds")


def seed_aggregates(runs: Mapping[str, PolicyRun], names: Sequence[str]) -> dict[str, dict[str, Any]]:
    """The across-seed record of each of ``names`` whose runs ``<name>@<seed>`` (at least two
    seeds) are among ``runs``; its probability of improvement is over ``REFERENCE`` if it ran."""
    reference = runs.get(REFERENCE)
    out = {}
    for name, pairs in seed_groups(runs, names).items():
        seed_runs = [runs[label] for _, label in pairs]
        for run in seed_runs:
            if reference is not None:
                _check_paired(run, reference)
            _check_paired(run, seed_runs[0])
        out[name] = aggregate_seeds(
            name,
            [k for k, _ in pairs],
            [summarize(run).as_dict() for run in seed_runs],
            [[r.episode_return for r in run.results] for run in seed_runs],
            None if reference is None else (REFERENCE, [r.episode_return for r in reference.results]),
        )
    return out


AGGREGATE_NOTE = (
    "an agent run with several training seeds (runs <name>@<seed>): success rate mean and IQM across the seeds' "
    f"rates with {100 * CONFIDENCE:g} % stratified-bootstrap intervals over seeds ({BOOTSTRAP_REPS} resamples); "
    "steps and counts: means of the seeds' values; probability_of_improvement: P(a seed's episode return > "
    "the reference's on the same episode) + P(tie) / 2, averaged over episodes and seeds, bootstrap over seeds"
)


def results_document(
    protocol: Protocol,
    runs: Mapping[str, PolicyRun],
    wall_seconds: float,
    workers: int,
    aggregate: Sequence[str] = (),
) -> dict[str, Any]:
    """The JSON-ready record of one protocol: summaries, paired tests, every episode; and, for
    each name of ``aggregate`` run with several training seeds (labels ``<name>@<seed>``), its
    across-seed record under ``aggregates`` (``seed_aggregates``; the key is there only then)."""
    aggregates = seed_aggregates(runs, aggregate)
    in_aggregates = {label for agg in aggregates.values() for label in agg["runs"]}
    notes = {
        "mean_steps_success": "mean steps over successful episodes only",
        "mean_steps_all": "mean steps over all episodes (failures count the steps they took)",
        "bound": "straight-line bound: ceil(object start to goal square distance / 10 mm) [steps]",
        "success_interval": "95 % Wilson score interval",
        "mcnemar": "two-sided exact McNemar test on paired episodes (same seeds); a_only = a succeeded, b failed",
    }
    if aggregates:
        notes["aggregates"] = AGGREGATE_NOTE
        notes["mcnemar"] += "; the runs of an across-seed aggregate are left out"
    document: dict[str, Any] = {
        "protocol": protocol.name,
        "scenario": protocol.scenario,
        "description": protocol.description,
        "noise": asdict(protocol.world_noise),  # wheel_slip_std [-], push_deflection_std [rad]
        "episodes": len(protocol),
        "created_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "wall_seconds": wall_seconds,
        "workers": workers,
        "notes": notes,
        "summary": [summarize(run).as_dict() for run in runs.values()],
        "mcnemar": pairwise_mcnemar({k: v for k, v in runs.items() if k not in in_aggregates}),
        "runs": {label: [r.as_dict() for r in run.results] for label, run in runs.items()},
    }
    if aggregates:
        document["aggregates"] = aggregates
    return document


def count(n: int, noun: str) -> str:
    """``"1 episode"``, ``"2 episodes"``: ``n`` and the noun, plural unless ``n`` is 1."""
    return f"{n} {noun}" if n == 1 else f"{n} {noun}s"


def _described(document: Mapping[str, Any]) -> str:
    """A protocol's description with its number of episodes, unless the description says it already."""
    count_text = count(document["episodes"], "episode")
    description = document["description"]
    return description if count_text in description else f"{description} ({count_text})"


def table_rows(document: Mapping[str, Any]) -> list[Mapping[str, Any]]:
    """The document's table rows in order: each summary of a single run, and in place of an
    agent's seed runs (at its first) its across-seed record (a dict with ``"runs"``)."""
    aggregates = document.get("aggregates", {})
    owner = {label: name for name, agg in aggregates.items() for label in agg["runs"]}
    out: list[Mapping[str, Any]] = []
    for s in document["summary"]:
        name = owner.get(s["policy"])
        if name is None:
            out.append(s)
        elif s["policy"] == aggregates[name]["runs"][0]:
            out.append(aggregates[name])
    return out


def _fmt(value: float | None, digits: int = 1) -> str:
    return "-" if value is None or (isinstance(value, float) and math.isnan(value)) else f"{value:.{digits}f}"


def _fmt_p(p: float) -> str:
    return f"{p:.2g}" if p < 0.001 else f"{p:.3f}"


def markdown_table(document: Mapping[str, Any], pairwise: bool = True) -> str:
    """The Markdown report of one protocol (``scripts.compare`` writes it whole and prints it
    without the ``pairwise`` McNemar matrix)."""
    lines = [
        f"### `{document['protocol']}`: {_described(document)}",
        "",
        "| policy | episodes | successes | success rate [95 % Wilson] | mean steps, successes | "
        "steps / bound, successes | mean steps, all episodes | mean re-pushes | left workspace | step limit |",
        "|---|---:|---:|---|---:|---:|---:|---:|---:|---:|",
    ]
    for s in table_rows(document):
        if "runs" in s:
            lines.append(_aggregate_row(s))
            continue
        lines.append(
            f"| {s['policy']} | {s['episodes']} | {s['successes']} | "
            f"{100 * s['success_rate']:.1f} % [{100 * s['wilson_low']:.1f}, {100 * s['wilson_high']:.1f}] | "
            f"{_fmt(s['mean_steps_success'])} | {_fmt(s['steps_over_bound'], 3)} | {_fmt(s['mean_steps_all'])} | "
            f"{_fmt(s['mean_repush'], 2)} | {s['failures']} | {s['truncated']} |"
        )
    lines += [
        "",
        "Mean steps over successes count only the episodes that reached the goal; over all episodes, "
        "failures count the steps they took. Bound: ceil(object-to-goal-square distance / 10 mm), "
        "the fewest steps any policy could need.",
    ]
    aggregates = document.get("aggregates", {})
    if aggregates:
        lines += ["", _AGGREGATE_ROWS_NOTE, "", *seeds_table(document)]
    labels = [s["policy"] for s in table_rows(document) if "runs" not in s]
    if pairwise and len(labels) > 1:
        lines += [
            "",
            "Exact McNemar p-values on the paired episodes (row vs column; in brackets: episodes only the row "
            "policy solved / only the column policy solved):",
            "",
            "| | " + " | ".join(labels) + " |",
            "|---|" + "---|" * len(labels),
        ]
        for a in labels:
            cells = []
            for b in labels:
                if a == b:
                    cells.append("")
                else:
                    t = document["mcnemar"][a][b]
                    cells.append(f"{_fmt_p(t['p'])} ({t['a_only']}/{t['b_only']})")
            lines.append(f"| {a} | " + " | ".join(cells) + " |")
        if aggregates:
            lines += ["", "(An agent run with several training seeds is compared across seeds above, not here.)"]
    return "\n".join(lines) + "\n"


_AGGREGATE_ROWS_NOTE = (
    "A row `<agent> (k seeds)` is an agent trained with k seeds, every seed run on the same episodes: its "
    f"success rate is the mean of the seeds' rates [{100 * CONFIDENCE:g} % stratified-bootstrap interval over "
    "seeds], marked *across seeds*; episodes are k x the protocol's, and the other columns are the means of "
    "the seeds' values."
)


def _pct_interval(interval: Mapping[str, float]) -> str:
    return f"{100 * interval['estimate']:.1f} % [{100 * interval['low']:.1f}, {100 * interval['high']:.1f}]"


def _aggregate_row(agg: Mapping[str, Any]) -> str:
    mean = {field: agg[field]["mean"] for field in MEANS}  # the seeds' means (pushenv.evaluation.seeds)
    return (
        f"| {agg['label']} | {len(agg['seeds'])} x {agg['episodes']} | {_fmt(mean['successes'])} | "
        f"{_pct_interval(agg['success_rate']['mean'])} *across seeds* | "
        f"{_fmt(mean['mean_steps_success'])} | {_fmt(mean['steps_over_bound'], 3)} | {_fmt(mean['mean_steps_all'])} | "
        f"{_fmt(mean['mean_repush'], 2)} | {_fmt(mean['failures'])} | {_fmt(mean['truncated'])} |"
    )


def seeds_table(document: Mapping[str, Any]) -> list[str]:
    """The lines of the table "Across training seeds": per agent run with several seeds, every
    seed's success rate, the mean and IQM across seeds with their intervals, the mean steps and
    the probability of improvement over ``REFERENCE``."""
    aggregates = document.get("aggregates", {})
    ref = next(
        (a["probability_of_improvement"]["reference"] for a in aggregates.values() if a["probability_of_improvement"]),
        REFERENCE,
    )
    lines = [
        f"Across training seeds ({100 * CONFIDENCE:g} % stratified-bootstrap intervals over seeds, "
        f"{BOOTSTRAP_REPS} resamples):",
        "",
        "| agent | seeds | success rate per seed | mean [95 % CI] | IQM [95 % CI] | mean steps, successes | "
        f"P(better than `{ref}`) [95 % CI] |",
        "|---|---|---|---|---|---:|---|",
    ]
    for name, agg in aggregates.items():
        per_seed = ", ".join(f"{100 * r:.1f} %" for r in agg["success_rate"]["per_seed"])
        poi = agg["probability_of_improvement"]
        poi_text = "-" if poi is None else f"{poi['estimate']:.2f} [{poi['low']:.2f}, {poi['high']:.2f}]"
        rate = agg["success_rate"]
        lines.append(
            f"| {name} | {', '.join(map(str, agg['seeds']))} | {per_seed} | {_pct_interval(rate['mean'])} | "
            f"{_pct_interval(rate['iqm'])} | {_fmt(agg['mean_steps_success']['mean'])} | {poi_text} |"
        )
    lines += [
        "",
        f"P(better than `{ref}`): the probability that a seed's episode return (-1 per step, a failure also "
        f"paying its cost) beats `{ref}`'s on the same episode, ties counting half, averaged over episodes and "
        f"seeds, its interval over whole seeds ('-': `{ref}` was not run). IQM: the mean of the seeds' rates "
        "with 25 % of them, rounded down, cut from each end (the mean below 4 seeds).",
    ]
    return lines


def rate_interval(row: Mapping[str, Any]) -> tuple[float, float, float]:
    """(success rate, low, high) of a table row (``table_rows``): a run's rate with its Wilson
    interval, or an across-seed record's mean rate with its bootstrap interval."""
    if "runs" in row:
        mean = row["success_rate"]["mean"]
        return mean["estimate"], mean["low"], mean["high"]
    return row["success_rate"], row["wilson_low"], row["wilson_high"]


def row_label(row: Mapping[str, Any]) -> str:
    """A table row's label: the run's policy label, or the across-seed record's (``ppo (5 seeds)``)."""
    return str(row["label"] if "runs" in row else row["policy"])


def noise_sweep(
    documents: Sequence[Mapping[str, Any]],
) -> tuple[list[Mapping[str, Any]], dict[str, list[Mapping[str, Any]]]]:
    """The documents of a noise sweep in order of noise, and per row label present in all of them
    its rows (``table_rows``: a run's summary, or an agent's across-seed record) in that order
    (for ``noise_sweep_table`` and ``figures.noise_sweep_figure``)."""
    docs = sorted(documents, key=lambda d: d["noise"]["push_deflection_std"])
    by_doc = [{row_label(r): r for r in table_rows(d)} for d in docs]
    rows = {label: [b[label] for b in by_doc] for label in by_doc[0] if all(label in b for b in by_doc)}
    return docs, rows


def noise_sweep_table(documents: Sequence[Mapping[str, Any]]) -> str:
    """Markdown: successes per policy (rows) at each noise level (columns); an agent run with
    several training seeds is one row, its mean rate across seeds with a bootstrap interval."""
    docs, rows = noise_sweep(documents)
    head = [
        f"`{d['protocol']}` ({100 * d['noise']['wheel_slip_std']:g} %, "
        f"{math.degrees(d['noise']['push_deflection_std']):g} deg)"
        for d in docs
    ]
    lines = [
        "Success against noise (same starts; wheel slip std, push deflection std per step), "
        "successes / episodes and rate [95 % Wilson]:",
        "",
        "| policy | " + " | ".join(head) + " |",
        "|---|" + "---|" * len(docs),
    ]
    across = False
    for label, summaries in rows.items():
        cells = []
        for s in summaries:
            if "runs" in s:
                across = True
                cells.append(f"mean {_pct_interval(s['success_rate']['mean'])} *across seeds*")
            else:
                cells.append(
                    f"{s['successes']}/{s['episodes']}, {100 * s['success_rate']:.1f} % "
                    f"[{100 * s['wilson_low']:.1f}, {100 * s['wilson_high']:.1f}]"
                )
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    if across:
        lines += [
            "",
            "A row `<agent> (k seeds)`: the mean of the k training seeds' success rates "
            f"[{100 * CONFIDENCE:g} % stratified-bootstrap interval over seeds].",
        ]
    return "\n".join(lines) + "\n"


def versus_reference(runs: Mapping[str, PolicyRun], reference: str) -> dict[str, dict[str, float]]:
    """Every policy against ``reference`` on the paired episodes: McNemar on success (``only`` /
    ``reference_only``: episodes solved by one of them only) and the paired permutation test on
    the return (``return_difference``: mean of the policy's return minus the reference's, i.e.
    the reference's time minus the policy's, a failure paying its cost) [steps]."""
    if reference not in runs:
        raise ValueError(f"reference policy {reference!r} is not among the runs {list(runs)}")
    ref = runs[reference]
    out = {}
    for label, run in runs.items():
        _check_paired(run, ref)
        only, ref_only = discordant_pairs([r.success for r in run.results], [r.success for r in ref.results])
        difference, p_return = paired_permutation_test(
            [r.episode_return for r in run.results], [r.episode_return for r in ref.results]
        )
        out[label] = {
            "only": only,
            "reference_only": ref_only,
            "p_success": mcnemar_exact(only, ref_only),
            "return_difference": difference,
            "p_return": p_return,
        }
    return out


def threshold_sweep_table(documents: Sequence[Mapping[str, Any]]) -> str:
    """Markdown: per protocol, every threshold's success, steps and return against the reference.

    A document is ``results_document``'s plus ``reference`` (its label), ``versus``
    (``versus_reference``), ``phi_a`` (fixed label -> threshold [rad]) and ``never`` (the
    push-only label or None); ``scripts.threshold_sweep`` writes them."""
    lines: list[str] = []
    for d in documents:
        ref = d["reference"]
        lines += [
            f"### `{d['protocol']}`: {_described(d)}, against `{ref}`",
            "",
            "| policy | phi_a [deg] | successes | success rate [95 % Wilson] | mean steps, successes | "
            f"mean return | solved only by it / only by `{ref}`, McNemar p | "
            f"mean return minus `{ref}`'s, permutation p |",
            "|---|---:|---:|---|---:|---:|---|---|",
        ]
        for s in d["summary"]:
            v = d["versus"][s["policy"]]
            phi = d["phi_a"].get(s["policy"])
            phi_text = "-" if phi is None else f"{math.degrees(phi):g}"  # "-": a policy of no threshold rule
            phi_text = "never" if s["policy"] == d.get("never") else phi_text
            phi_text = "value (eq. 9)" if s["policy"] == ref else phi_text
            paired = "-" if s["policy"] == ref else f"{v['only']} / {v['reference_only']}, {_fmt_p(v['p_success'])}"
            p_return = v["p_return"]
            p_text = f"<= {_fmt_p(p_return)}" if p_return <= permutation_floor() * (1 + 1e-9) else _fmt_p(p_return)
            returns = "-" if s["policy"] == ref else f"{v['return_difference']:+.1f}, {p_text}"
            lines.append(
                f"| {s['policy']} | {phi_text} | {s['successes']}/{s['episodes']} | "
                f"{100 * s['success_rate']:.1f} % [{100 * s['wilson_low']:.1f}, {100 * s['wilson_high']:.1f}] | "
                f"{_fmt(s['mean_steps_success'])} | {_fmt(s['mean_return'])} | {paired} | {returns} |"
            )
        lines.append("")
    lines.append(
        "Return: the env's, -1 per step and, for leaving the workspace, minus the failure cost too "
        "(the paper's objective, time, with a failure as a retry); a positive difference is time saved "
        "against the reference. Both tests are two-sided on the same seeds: McNemar exact, the paired "
        f"permutation test with {PERMUTATIONS:,} seeded sign flips (its smallest p: {permutation_floor():.0e})."
    )
    return "\n".join(lines) + "\n"


def write_results(out_dir: Path, document: Mapping[str, Any]) -> tuple[Path, Path]:
    """Write ``<out>/<protocol>.json`` and ``<out>/<protocol>.md`` atomically."""
    out_dir = Path(out_dir)
    json_path = out_dir / f"{document['protocol']}.json"
    md_path = out_dir / f"{document['protocol']}.md"
    atomic_write_json(json_path, document)
    atomic_write_text(md_path, markdown_table(document))
    return json_path, md_path
