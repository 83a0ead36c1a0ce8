"""Summaries of a protocol's runs: per-policy statistics, paired tests, JSON and Markdown.

Mean steps are given two ways, since they answer different questions: over successful
episodes only (how fast a policy is when it works; the paper's "average of steps" is most
likely this) and over all episodes (failures count with the steps they took before leaving
the workspace or hitting the step limit).
"""

from __future__ import annotations

import datetime as _dt
import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from pushenv.evaluation.protocols import Protocol
from pushenv.evaluation.runner import PolicyRun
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
    "markdown_table",
    "noise_sweep",
    "noise_sweep_table",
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


def results_document(
    protocol: Protocol, runs: Mapping[str, PolicyRun], wall_seconds: float, workers: int
) -> dict[str, Any]:
    """The JSON-ready record of one protocol: summaries, paired tests, every episode."""
    return {
        "protocol": protocol.name,
        "scenario": protocol.scenario,
        "description": protocol.description,
        "noise": asdict(protocol.world_noise),  # wheel_slip_std [-], push_deflection_std [rad]
        "episodes": len(protocol),
        "created_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "wall_seconds": wall_seconds,
        "workers": workers,
        "notes": {
            "mean_steps_success": "mean steps over successful episodes only",
            "mean_steps_all": "mean steps over all episodes (failures count the steps they took)",
            "bound": "straight-line bound: ceil(object start to goal square distance / 10 mm) [steps]",
            "success_interval": "95 % Wilson score interval",
            "mcnemar": "two-sided exact McNemar test on paired episodes (same seeds); a_only = a succeeded, b failed",
        },
        "summary": [summarize(run).as_dict() for run in runs.values()],
        "mcnemar": pairwise_mcnemar(runs),
        "runs": {label: [r.as_dict() for r in run.results] for label, run in runs.items()},
    }


def _fmt(value: float | None, digits: int = 1) -> str:
    return "-" if value is None or (isinstance(value, float) and math.isnan(value)) else f"{value:.{digits}f}"


def _fmt_p(p: float) -> str:
    return f"{p:.2g}" if p < 0.001 else f"{p:.3f}"


def markdown_table(document: Mapping[str, Any], pairwise: bool = True) -> str:
    """The Markdown report of one protocol (``scripts.compare`` writes it whole and prints it
    without the ``pairwise`` McNemar matrix)."""
    lines = [
        f"### `{document['protocol']}`: {document['description']} ({document['episodes']} episodes)",
        "",
        "| policy | episodes | successes | success rate [95 % Wilson] | mean steps, successes | "
        "steps / bound, successes | mean steps, all episodes | mean re-pushes | left workspace | step limit |",
        "|---|---:|---:|---|---:|---:|---:|---:|---:|---:|",
    ]
    for s in document["summary"]:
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
    labels = [s["policy"] for s in document["summary"]]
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
    return "\n".join(lines) + "\n"


def noise_sweep(
    documents: Sequence[Mapping[str, Any]],
) -> tuple[list[Mapping[str, Any]], dict[str, list[Mapping[str, Any]]]]:
    """The documents of a noise sweep in order of noise, and per policy present in all of them its
    summaries in that order (for ``noise_sweep_table`` and ``figures.noise_sweep_figure``)."""
    docs = sorted(documents, key=lambda d: d["noise"]["push_deflection_std"])
    by_doc = [{s["policy"]: s for s in d["summary"]} for d in docs]
    rows = {label: [b[label] for b in by_doc] for label in by_doc[0] if all(label in b for b in by_doc)}
    return docs, rows


def noise_sweep_table(documents: Sequence[Mapping[str, Any]]) -> str:
    """Markdown: successes per policy (rows) at each noise level (columns)."""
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
    for label, summaries in rows.items():
        cells = [
            f"{s['successes']}/{s['episodes']}, {100 * s['success_rate']:.1f} % "
            f"[{100 * s['wilson_low']:.1f}, {100 * s['wilson_high']:.1f}]"
            for s in summaries
        ]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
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
            f"### `{d['protocol']}`: {d['description']} ({d['episodes']} episodes), against `{ref}`",
            "",
            "| policy | phi_a [deg] | successes | success rate [95 % Wilson] | mean steps, successes | "
            f"mean return | solved only by it / only by `{ref}`, McNemar p | "
            f"mean return minus `{ref}`'s, permutation p |",
            "|---|---:|---:|---|---:|---:|---|---|",
        ]
        for s in d["summary"]:
            v = d["versus"][s["policy"]]
            phi = d["phi_a"].get(s["policy"])
            phi_text = "value (eq. 9)" if phi is None else f"{math.degrees(phi):g}"
            phi_text = "never" if s["policy"] == d.get("never") else phi_text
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
