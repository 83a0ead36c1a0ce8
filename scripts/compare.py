"""The comparison: run named protocols for named policies; write tables, JSON and figures.

    python -m scripts.compare                                  # all protocols, all available policies
    python -m scripts.compare --quick                          # random, noisy .. noisy-4x on 50 episodes each
    python -m scripts.compare --protocols paper --policies repush fixed-10 fixed-20 push-only

For each protocol it writes ``<out>/<protocol>.json`` (summaries, paired tests, every episode),
``<out>/<protocol>.md`` (the table it prints) and PNG figures beside them: success rates with
95 % Wilson intervals, and a trajectory per policy coloured by mode (paper Fig. 10); with a
re-push planner also its particles (Fig. 8) and value map (Fig. 9). Protocols that share
their starts at different noise (``noisy``, ``noisy-2x`` .. ``noisy-4x``) also give
``<out>/noise_sweep.md`` and ``noise_sweep.png``: success against noise. Protocols and their
seeds: ``pushenv.evaluation.protocols``; docs/evaluation.md records the results.
"""

from __future__ import annotations

import argparse
import importlib
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from pushenv.evaluation import figures
from pushenv.evaluation.policies import (
    AGENT_NAMES,
    PolicySpec,
    available_policies,
    check_policy_names,
    missing_agent_model,
    parse_policy,
)
from pushenv.evaluation.protocols import DEFAULT_PROTOCOLS, QUICK_VARIANT, get_protocol, protocol_names
from pushenv.evaluation.report import markdown_table, noise_sweep_table, results_document, write_results
from pushenv.evaluation.runner import EpisodeResult, PolicyRun, default_workers, evaluate, get_policy, run_episodes
from pushenv.io import atomic_write_text
from scripts.cli import add_run_options, check_run_options, run_main

TRAJECTORY_EPISODE = 0  # drawn when a policy re-pushed in no successful episode (paper: phi_0 = -10 deg)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m scripts.compare",
        description="Compare policies (planners, agents, baselines) on fixed evaluation protocols.",
        epilog=f"Protocols: {', '.join(protocol_names())}. "
        "A policy is a name, optionally with keyword arguments: name:key=value,key=value.",
    )
    parser.add_argument(
        "--protocols", nargs="+", default=list(DEFAULT_PROTOCOLS), metavar="NAME", help="default: %(default)s"
    )
    parser.add_argument(
        "--policies",
        nargs="+",
        default=None,
        metavar="NAME",
        help="policy names or agent model paths (default: every available policy)",
    )
    parser.add_argument("--out", type=Path, default=Path("results"), help="output directory (default: results/)")
    parser.add_argument(
        "--quick", action="store_true", help="smoke run: " + ", ".join(f"{a} -> {b}" for a, b in QUICK_VARIANT.items())
    )
    add_run_options(parser)
    return parser


def resolve(args: argparse.Namespace) -> tuple[list[str], list[PolicySpec], list[str]]:
    """Protocols and policy specs, checked before any work starts (ValueError names the bad ones).

    With explicit ``--policies`` every policy must build on every protocol's scenario. With the
    default (every available policy) an agent without a shipped model for some scenario is
    skipped there, and the returned notes say so.
    """
    protocols = [QUICK_VARIANT.get(p, p) if args.quick else p for p in args.protocols]
    unknown = [p for p in protocols if p not in protocol_names()]
    if unknown:
        raise ValueError(f"unknown protocol(s) {unknown}; choose from {protocol_names()}")
    scenarios = tuple(dict.fromkeys(get_protocol(p).scenario for p in protocols))
    notes: list[str] = []
    if args.policies is not None:
        specs = [parse_policy(t) for t in args.policies]
        check_policy_names([s.name for s in specs], scenarios)
    else:
        specs = [PolicySpec(name) for name in available_policies()]
        for name in AGENT_NAMES:
            if name not in [s.name for s in specs]:
                notes.append(f"{name}: {missing_agent_model(name, scenarios[0])}; not compared")
    if len({s.label for s in specs}) != len(specs):
        raise ValueError(f"policy list repeats a policy: {[s.label for s in specs]}")
    check_run_options(args)
    for spec in specs:  # policies given keyword arguments are built now, so bad ones fail first
        if spec.kwargs:
            for scenario in scenarios:
                get_policy(spec, scenario)
    return protocols, specs, notes


def specs_for(specs: Sequence[PolicySpec], scenario: str, explicit: bool, notes: list[str]) -> list[PolicySpec]:
    """The policies that run on ``scenario``: default agents need a shipped model for it."""
    kept = []
    for spec in specs:
        missing = missing_agent_model(spec.name, scenario) if spec.name in AGENT_NAMES else None
        if missing and not explicit:
            notes.append(f"{spec.name}: {missing}; skipped on this protocol")
            continue
        kept.append(spec)
    return kept


def _safe(label: str) -> str:
    return "".join(c if c.isalnum() or c in "-_" else "_" for c in label)


def planner_figures(specs: Sequence[PolicySpec], protocols: Sequence[Any], out: Path) -> list[Path]:
    """Particles (Fig. 8) and value map (Fig. 9) of the re-push policies in the comparison, on the
    first protocol (``<policy>_value_map.png``); and for every later protocol whose noise gives a
    value-based policy other tables (a noise sweep: the ``-best`` ones model the noise),
    ``<policy>_<protocol>_value_map.png`` and ``..._particles.png`` too."""
    try:
        repush: Any = importlib.import_module("planners.repush")
    except ImportError:
        return []
    paths: list[Path] = []
    drawn: set[tuple[PolicySpec, Any]] = set()
    for k, protocol in enumerate(protocols):
        for spec in specs:
            policy = get_policy(spec, protocol.scenario, protocol.noise)
            if not isinstance(policy, repush.RepushPolicy):
                continue
            value_based = isinstance(policy.rule, repush.ValueThreshold)
            if k == 0 and (value_based or spec.name == "push-only"):
                paths += repush.write_figures(out, policy, spec.label)
            elif value_based and (spec, policy.rule.config) not in drawn:
                label = f"{spec.label} on {protocol.name}"
                paths += repush.write_figures(out, policy, label, stem=f"{_safe(spec.label)}_{protocol.name}")
            if value_based:
                drawn.add((spec, policy.rule.config))
    return paths


def agent_figures(specs: Sequence[PolicySpec], out: Path) -> list[Path]:
    """The shipped agents' learning curves (``agents.plot_learning_curves``), when agents are compared."""
    if not any(s.name in AGENT_NAMES for s in specs):
        return []
    try:
        agents: Any = importlib.import_module("agents")
        plot = agents.plot_learning_curves
    except (ImportError, AttributeError):
        return []
    try:
        return [Path(plot(out / "agents_learning_curves.png"))]
    except (FileNotFoundError, ValueError) as exc:  # no training logs shipped
        print(f"note: no learning curves ({exc})")
        return []


def trajectory_episode(protocol: Any, policy_run: PolicyRun) -> EpisodeResult:
    """The episode to draw as in Fig. 10: the successful one with the most re-pushes (the lowest
    index among equals), else ``TRAJECTORY_EPISODE``; re-run here with its trajectory recorded
    (episodes are deterministic given their seed, so it is the same episode)."""
    wins = [r for r in policy_run.results if r.success]
    index = max(wins, key=lambda r: (r.n_repush, -r.index)).index if wins else TRAJECTORY_EPISODE
    policy = get_policy(policy_run.spec, protocol.scenario, protocol.noise)
    (episode,) = run_episodes(
        policy,
        policy_run.spec.label,
        protocol.scenario,
        [(index, protocol.episodes[index])],
        record=[index],
        noise=protocol.noise,
    )
    return episode


def noise_sweeps(protocols: Sequence[Any]) -> list[list[str]]:
    """Groups of protocol names that run the same starts (scenario and seeds) at different noise
    (a group in which two protocols share a noise level is no sweep and is left out)."""
    groups: dict[tuple[Any, ...], list[Any]] = {}
    for protocol in protocols:
        key = (protocol.scenario, tuple(e.seed for e in protocol.episodes))
        groups.setdefault(key, []).append(protocol)
    return [
        [p.name for p in group] for group in groups.values() if len({p.world_noise for p in group}) == len(group) > 1
    ]


def run(args: argparse.Namespace) -> dict[str, Any]:
    protocols, all_specs, notes = resolve(args)
    workers = args.workers or default_workers()
    out: Path = args.out
    print(f"policies: {', '.join(s.label for s in all_specs)}; protocols: {', '.join(protocols)}; workers: {workers}")
    for note in notes:
        print(f"note: {note}")
    documents = {}
    figure_paths: list[Path] = []
    for name in protocols:
        protocol = get_protocol(name)
        protocol_notes: list[str] = []
        specs = specs_for(all_specs, protocol.scenario, args.policies is not None, protocol_notes)
        for note in protocol_notes:
            print(f"note ({name}): {note}")
        start = time.perf_counter()
        runs = evaluate(protocol, specs, workers=workers, progress=not args.no_progress)
        wall = time.perf_counter() - start
        document = results_document(protocol, runs, wall, workers)
        json_path, md_path = write_results(out, document)
        figure_paths.append(figures.success_figure(document, out / f"{name}_success.png"))
        for label, policy_run in runs.items():
            episode = trajectory_episode(protocol, policy_run)
            title = f"{label} on {name}, {episode.label}: " + ("success" if episode.success else "failure")
            title += f", {episode.n_repush} re-push(es)"
            path = out / f"{name}_trajectory_{_safe(label)}.png"
            assert episode.trajectory is not None
            figure_paths.append(figures.trajectory_figure(episode.trajectory, path, title))
        print()
        print(markdown_table(document))
        print(f"{name}: {len(protocol)} episodes x {len(specs)} policies in {wall:.1f} s; wrote {json_path}, {md_path}")
        documents[name] = document
    sweeps = noise_sweeps([get_protocol(p) for p in protocols])
    for group in sweeps:  # one sweep: noise_sweep.*; several: noise_sweep_<first protocol>.*
        stem = "noise_sweep" if len(sweeps) == 1 else f"noise_sweep_{group[0]}"
        table = noise_sweep_table([documents[p] for p in group])
        print("\n" + table)
        atomic_write_text(out / f"{stem}.md", table)
        figure_paths.append(figures.noise_sweep_figure([documents[p] for p in group], out / f"{stem}.png"))
    figure_paths += planner_figures(all_specs, [get_protocol(p) for p in protocols], out)
    figure_paths += agent_figures(all_specs, out)
    print("\nfigures:")
    for path in figure_paths:
        print(f"  {path}")
    return documents


def main(argv: Sequence[str] | None = None) -> int:
    return run_main(build_parser(), run, argv)


if __name__ == "__main__":
    sys.exit(main())
