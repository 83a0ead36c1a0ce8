"""The paper's Table 2 in the paper's frame, beside the paper's numbers, and what each stated choice moves.

    python -m scripts.paper_table2 [--out docs/results] [--skip-ablations]

Runs the paper's rows (``repush``, ``fixed-20``, ``fixed-10``, ``push-only``: the paper-frame
planners, docs/planners.md "The paper's frame") on the ``paper`` protocol (Table 2's 21 starts)
and on ``paper-offgrid`` (50 starts of the same phi_0 range that are not whole degrees), then on
``paper`` once per ablation, each changing one stated choice of that section. Writes
``paper-table2.md`` and ``paper-table2.json`` (rates, 95 % Wilson intervals, mean steps over
successes as Table 2 counts them). Episodes are seeded and the planners deterministic: a second
run gives the same numbers (the planners' disk cache only saves time).
"""

from __future__ import annotations

import argparse
import contextlib
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from pushenv.evaluation.protocols import get_protocol
from pushenv.evaluation.runner import run_episodes
from pushenv.evaluation.stats import discordant_pairs, mcnemar_exact, wilson_interval
from pushenv.io import atomic_write_json, atomic_write_text
from pushenv_planners import loading, planner
from pushenv_planners.grid import table1_push_grid
from pushenv_planners.loading import make_planner_policy
from pushenv_planners.mdp import Costs
from pushenv_planners.repush import RepushConfig, make_repush_policy
from pushenv_planners.workspace import WorkspaceApproachPlanner, WorkspaceApproachPolicy, WorkspaceApproachProblem

from .cli import output_dir, run_main

ROWS = ("repush", "fixed-20", "fixed-10", "push-only")  # Table 2's order, push-only added
OBJECT_FRAME_ROWS = tuple(f"{name}-object-frame" for name in ROWS)  # for reference: the approach in the object's frame
PAPER = {  # Table 2: successes of 21, printed rate, mean steps
    "repush": (15, "71.4 % (15/21)", 50.4),
    "fixed-20": (11, "52.4 % (11/21)", 74.3),
    "fixed-10": (10, "57.1 % (10/21)", 52.2),
}
TARGETS = {"repush": (11, 18), "fixed-20": (7, 15), "fixed-10": (6, 15)}  # the paper's 95 % Wilson intervals, of 21
COMMAND = "python -m scripts.paper_table2"


def _paper_config(**changes: Any) -> RepushConfig:
    """The paper variant's eq. 9 settings for the paper scenario (``default_config``) with ``changes``."""
    return RepushConfig(goal=(200.0, 200.0), r_max=250.0, **changes)


def _standoff_planners(kind: str, scenario: str, **kwargs: Any) -> Any:
    """The paper's planners with the approach's target one step (10 mm) short of contact."""
    if kind != "workspace-approach":
        return make_planner_policy(kind, scenario, **kwargs)
    problem = WorkspaceApproachProblem(standoff=10.0)
    return WorkspaceApproachPolicy(WorkspaceApproachPlanner(problem, cache_dir=kwargs.get("cache_dir")), kwargs["act"])


@contextlib.contextmanager
def _plain_tie_order() -> Iterator[None]:
    """Both snapped DPs and their cell actions with the interpolated scheme's tie order
    (``ACTION_PREFERENCE``: straight, then the gentler arcs, so +-5 deg before +-10 deg) instead of
    ``SNAP_ACTION_PREFERENCE``; the solved planners of the process are forgotten before and after
    (the disk cache keys every table by its order)."""
    stated = planner.SNAP_ACTION_PREFERENCE
    loading._MEMO.clear()
    planner.SNAP_ACTION_PREFERENCE = planner.ACTION_PREFERENCE
    try:
        yield
    finally:
        planner.SNAP_ACTION_PREFERENCE = stated
        loading._MEMO.clear()


# One stated choice changed at a time: (name, what changes, keyword arguments of the policies).
ABLATIONS: tuple[tuple[str, str, Callable[[], dict[str, Any]]], ...] = (
    (
        "theta-nodes-0",
        "grid node placement: theta nodes at 0, 10, ..., 350 deg (the start heading a rounding tie)",
        lambda: {"push_grid": table1_push_grid(theta_offset=0.0)},
    ),
    (
        "failure-100",
        "value of a failure: 1 + 100 steps (leaving the workspace, shoving) instead of 1 + 400",
        lambda: {"costs": Costs(failure=100.0, shove=100.0)},
    ),
    (
        "target-10mm-short",
        "pre-push target: the node of the pose 10 mm short of contact (then the closing step) instead of at contact",
        lambda: {"make_planner": _standoff_planners},
    ),
    (
        "ties-gentle-first",
        "tie-breaking: straight, then the gentler arcs (+-5 before +-10 deg), turns, backward, in both DPs",
        lambda: {"tie_order": _plain_tie_order},
    ),
    (
        "eq9-horizon-5",
        "eq. 9: particle sets pushed 5 steps per backup instead of 1 (repush only)",
        lambda: {"config": _paper_config(horizon=5)},
    ),
    (
        "eq9-d-simulated",
        "eq. 9: d(psi) simulated with the approach planner instead of its values (repush only)",
        lambda: {"config": _paper_config(reapproach="simulated")},
    ),
)


def _summary(results: list[Any]) -> dict[str, Any]:
    n = len(results)
    wins = [r for r in results if r.success]
    low, high = wilson_interval(len(wins), n)
    return {
        "episodes": n,
        "successes": len(wins),
        "rate": len(wins) / n,
        "wilson95": [low, high],
        "mean_steps_successes": (sum(r.steps for r in wins) / len(wins)) if wins else None,
        "left_workspace": sum(r.failure for r in results),
        "step_limit": sum(r.truncated for r in results),
        "solved": [r.label for r in results if r.success],
        "outcomes": [bool(r.success) for r in results],
    }


def _mcnemar(rows: dict[str, Any]) -> dict[str, Any]:
    """``repush`` against each other row on the same episodes: discordant pairs and the exact p."""
    out = {}
    for name, s in rows.items():
        if name != "repush":
            a_only, b_only = discordant_pairs(rows["repush"]["outcomes"], s["outcomes"])
            out[name] = {"repush_only": a_only, "other_only": b_only, "p": mcnemar_exact(a_only, b_only)}
    return out


def run_rows(protocol_name: str, rows: tuple[str, ...], **kwargs: Any) -> dict[str, Any]:
    """Each row's summary on a protocol (rows built with ``kwargs``; ``config`` only for repush;
    ``tie_order``: a context manager the rows are built and run in)."""
    protocol = get_protocol(protocol_name)
    episodes = list(enumerate(protocol.episodes))
    context = kwargs.pop("tie_order", contextlib.nullcontext)
    out = {}
    with context():
        for name in rows:
            extra = dict(kwargs)
            if not name.startswith("repush"):
                extra.pop("config", None)
            policy = make_repush_policy(name, protocol.scenario, progress=False, **extra)
            out[name] = _summary(run_episodes(policy, name, protocol.scenario, episodes))
    return out


def _pct(s: dict[str, Any]) -> str:
    low, high = s["wilson95"]
    return f"{100 * s['rate']:.1f} % ({s['successes']}/{s['episodes']}) [{100 * low:.1f}, {100 * high:.1f}]"


def _steps(s: dict[str, Any]) -> str:
    return "-" if s["mean_steps_successes"] is None else f"{s['mean_steps_successes']:.1f}"


def _within(name: str, s: dict[str, Any]) -> str:
    if name not in TARGETS:
        return "-"
    lo, hi = TARGETS[name]
    return "yes" if lo <= s["successes"] <= hi else ("no (above)" if s["successes"] > hi else "no (below)")


def markdown(doc: dict[str, Any]) -> str:
    lines = [
        "# Table 2 in the paper's frame",
        "",
        f"Regenerate: `{COMMAND}` (writes this file and `paper-table2.json`; "
        f"{doc['seconds']:.0f} s on the 2-core machine with the planners' tables cached, about 6 min from an "
        "empty cache). The planners: docs/planners.md, "
        '"The paper\'s frame" (every choice the paper leaves open, written down before these runs).',
        "",
        "## `paper`: the paper's 21 starts (phi_0 = -10, -9, ..., 10 deg)",
        "",
        "Mean steps are over the successful episodes (Table 2's \"Average steps required to reach the goal "
        "region\"); the paper's interval is the 95 % Wilson interval of its rate, in successes of 21 "
        "(`fixed-10`: of either reading, 10/21 or the printed 57.1 % = 12/21).",
        "",
        "| row | ours: success [95 % Wilson] | ours: mean steps (successes) | paper: success | paper: mean steps "
        "| paper's interval (of 21) | inside | left workspace | step limit |",
        "|---|---|---:|---|---:|---|---|---:|---:|",
    ]
    for name, s in doc["paper"].items():
        paper = PAPER.get(name)
        target = TARGETS.get(name)
        lines.append(
            f"| `{name}` | {_pct(s)} | {_steps(s)} | {paper[1] if paper else '-'} | "
            f"{paper[2] if paper else '-'} | {f'{target[0]}..{target[1]}' if target else '-'} | "
            f"{_within(name, s)} | {s['left_workspace']} | {s['step_limit']} |"
        )
    lines += [
        "",
        "## `paper-offgrid`: 50 starts of the same range, not whole degrees",
        "",
        "| row | success [95 % Wilson] | mean steps (successes) | left workspace | step limit |",
        "|---|---|---:|---:|---:|",
    ]
    for name, s in doc["paper-offgrid"].items():
        lines.append(f"| `{name}` | {_pct(s)} | {_steps(s)} | {s['left_workspace']} | {s['step_limit']} |")
    lines += [
        "",
        "`repush` against each row on the same episodes (exact McNemar; discordant pairs repush-only / row-only):",
        "",
    ]
    for protocol in ("paper", "paper-offgrid"):
        tests = ", ".join(
            f"`{n}` {t['repush_only']}/{t['other_only']}, p = {t['p']:.2g}" for n, t in doc["mcnemar"][protocol].items()
        )
        lines.append(f"- `{protocol}`: {tests}")
    lines += [
        "",
        "For reference, the same rows with the approach in the object's frame (the walls not modelled; "
        "the push DP and eq. 9 the same):",
        "",
        "| row | `paper` | `paper-offgrid` |",
        "|---|---|---|",
    ]
    for name in OBJECT_FRAME_ROWS:
        cells = [_pct(doc["object_frame"][p][name]) for p in ("paper", "paper-offgrid")]
        lines.append(f"| `{name}` | " + " | ".join(cells) + " |")
    if doc.get("ablations"):
        lines += [
            "",
            "## One stated choice changed at a time (`paper`, successes of 21)",
            "",
            "| change | " + " | ".join(f"`{n}`" for n in ROWS) + " |",
            "|---|" + "---:|" * len(ROWS),
            "| none (the stated choices) | " + " | ".join(str(doc["paper"][n]["successes"]) for n in ROWS) + " |",
        ]
        for ab in doc["ablations"]:
            cells = [str(ab["rows"][n]["successes"]) if n in ab["rows"] else "=" for n in ROWS]
            lines.append(f"| {ab['what']} | " + " | ".join(cells) + " |")
        lines += ["", "(`=`: the change does not reach that row; its count is the stated one.)"]
    return "\n".join(lines) + "\n"


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m scripts.paper_table2", description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=output_dir, default=Path("docs/results"), help="default: %(default)s")
    parser.add_argument("--skip-ablations", action="store_true")
    return parser


def run(args: argparse.Namespace) -> dict[str, Any]:
    t0 = time.perf_counter()
    doc: dict[str, Any] = {"command": COMMAND, "paper_table2": PAPER, "targets": TARGETS}
    doc["object_frame"] = {}
    for protocol in ("paper", "paper-offgrid"):
        doc[protocol] = run_rows(protocol, ROWS)
        doc.setdefault("mcnemar", {})[protocol] = _mcnemar(doc[protocol])
        print(protocol, {n: s["successes"] for n, s in doc[protocol].items()}, flush=True)
        doc["object_frame"][protocol] = run_rows(protocol, OBJECT_FRAME_ROWS)
    doc["ablations"] = []
    if not args.skip_ablations:
        for name, what, kwargs in ABLATIONS:
            rows = ("repush",) if name.startswith("eq9") else ROWS
            result = run_rows("paper", rows, **kwargs())
            doc["ablations"].append({"name": name, "what": what, "rows": result})
            print(name, {n: s["successes"] for n, s in result.items()}, flush=True)
    doc["seconds"] = time.perf_counter() - t0
    args.out.mkdir(parents=True, exist_ok=True)
    atomic_write_json(args.out / "paper-table2.json", doc)
    atomic_write_text(args.out / "paper-table2.md", markdown(doc))
    print(f"wrote {args.out / 'paper-table2.md'} in {doc['seconds']:.0f} s")
    return doc


def main(argv: list[str] | None = None) -> int:
    return run_main(build_parser(), run, argv, kept="nothing written (the JSON and the table are written at the end)")


if __name__ == "__main__":
    raise SystemExit(main())
