"""Fixed re-push thresholds against the value-based rule of eq. 9: what does the value buy?

    python -m scripts.threshold_sweep                      # best planners: random, noisy .. noisy-4x
    python -m scripts.threshold_sweep --variant paper --protocols paper random
    python -m scripts.threshold_sweep --variant object-frame --protocols paper random
    python -m scripts.threshold_sweep --quick              # the protocols' small variants (50 episodes)
    python -m scripts.threshold_sweep --protocols noisy noisy-4x --episodes 2000   # larger seeded protocols

The paper compares its value-based threshold with two fixed ones, 10 and 20 deg. This runs
every fixed threshold of ``--thresholds`` (``fixed-<deg>[-best]``), never re-pushing
(``push-only[-best]``), the value-based rule (``repush[-best]``, the reference) and any
``--policies`` (one's own agent, say; an agent id such as ``ppo`` runs each training seed, a row
of the table each, with the across-seed record in the JSON's ``aggregates``) on the same seeds,
and tests each against the reference: McNemar on success, the paired permutation test on the
return (time, a failure also paying its cost: the paper's objective). ``--variant best``
uses our best planners (the ``-best`` names), ``paper`` the paper's discretization in the
paper's frame (the names without a suffix), ``object-frame`` the paper's discretization with the
approach in the object's frame (the ``-object-frame`` names).

Writes ``<out>/<protocol>.json`` (the comparison's record, plus ``reference``, ``versus``,
``phi_a`` (fixed label -> rad) and ``never``), ``<out>/thresholds.md`` (the table it prints) and
``<out>/thresholds.png`` (``figures.threshold_sweep_figure``). docs/evaluation.md records the
results.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from pushenv.evaluation import figures
from pushenv.evaluation.manifest import ResultsFolder
from pushenv.evaluation.policies import PolicyRequest, RegistryBuilder, parse_policy
from pushenv.evaluation.protocols import COMPARISON_PROTOCOLS, SEEDED, get_protocol, protocol_names
from pushenv.evaluation.report import results_document, threshold_sweep_table, versus_reference
from pushenv.evaluation.runner import Backend, evaluate
from pushenv.io import atomic_write_json, atomic_write_text
from pushenv_planners.repush import (
    MAX_FIXED_DEG,
    MIN_FIXED_DEG,
    VARIANTS,
    fixed_threshold,
    fixed_threshold_name,
    variant_suffix,
)

from .backends import RayBackend, open_backend
from .cli import add_episodes_option, add_run_options, check_run_options, output_dir, run_main, sized_protocol
from .policies import build_unlisted, check_policy_names, expand_agents, refuse_repeats

DEFAULT_THRESHOLDS = (2.5, 5.0, 7.5, 10.0, 12.5, 15.0, 20.0, 30.0)  # [deg]
SWEEP_PROTOCOLS = tuple(p for p in COMPARISON_PROTOCOLS if p != "paper")  # random and the noise sweep


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="pushenv-thresholds",
        description="Fixed re-push thresholds against the value-based rule (eq. 9) on the same seeds.",
        epilog=f"Protocols: {', '.join(protocol_names())}.",
    )
    parser.add_argument(
        "--protocols", nargs="+", default=list(SWEEP_PROTOCOLS), metavar="NAME", help="default: %(default)s"
    )
    parser.add_argument(
        "--thresholds",
        nargs="+",
        type=float,
        default=list(DEFAULT_THRESHOLDS),
        metavar="DEG",
        help=f"fixed thresholds phi_a [deg], each in [{MIN_FIXED_DEG:g}, {MAX_FIXED_DEG:g}], named to 6 significant "
        "digits (default: %(default)s)",
    )
    parser.add_argument(
        "--variant",
        choices=tuple(VARIANTS.values()),
        default="best",
        help="planner settings: best (the -best ids), paper (the paper's discretization in the paper's frame: the "
        "ids without a suffix) or object-frame (its approach in the object's frame: the -object-frame ids) "
        "(default: %(default)s)",
    )
    parser.add_argument(
        "--out", type=output_dir, default=Path("results/thresholds"), help="output directory (default: %(default)s)"
    )
    parser.add_argument(
        "--quick", action="store_true", help="each protocol's small variant (<name>-small: 50 episodes, paper-small 5)"
    )
    parser.add_argument(
        "--policies",
        nargs="+",
        default=[],
        metavar="ID",
        help="more policies to test against the reference on the same seeds: ids, model files (.zip) or "
        "module:attr factories, as in pushenv-compare (default: none)",
    )
    add_episodes_option(parser)
    add_run_options(parser)
    return parser


def sweep_policies(thresholds: Sequence[float], variant: str) -> tuple[list[PolicyRequest], dict[str, float], str, str]:
    """(specs, fixed label -> phi_a [rad] as its name gives it, the push-only label, the reference
    label) for ``thresholds`` [rad] and a variant ("best", "paper" or "object-frame")."""
    suffix = variant_suffix(variant)
    fixed: dict[str, float] = {}
    for phi_a in sorted(thresholds):
        try:
            name = fixed_threshold_name(phi_a, variant)
        except ValueError as exc:
            raise ValueError(f"--thresholds: {exc}") from exc
        if name in fixed:
            raise ValueError(f"--thresholds: {math.degrees(phi_a):g} deg names {name} a second time")
        fixed[name] = fixed_threshold(name)
    never, reference = f"push-only{suffix}", f"repush{suffix}"
    specs = [PolicyRequest(label) for label in (*fixed, never, reference)]
    return specs, fixed, never, reference


def resolve(args: argparse.Namespace) -> list[str]:
    """The protocol names to run (``--quick``: their ``-small`` variants), checked before any work."""
    names = []
    for name in args.protocols:
        small = f"{name}-small"
        names.append(small if args.quick and small in protocol_names() else name)
    unknown = [n for n in names if n not in protocol_names()]
    if unknown:
        raise ValueError(f"unknown protocol(s) {unknown}; choose from {protocol_names()}")
    if args.episodes is not None and args.quick:
        raise ValueError("--episodes and --quick ask for different protocol sizes; give one")
    if args.episodes is not None and not any(n in SEEDED for n in names):
        raise ValueError(f"--episodes applies to the seeded protocols {list(SEEDED)}; none of {names} is one")
    if len(set(names)) != len(names):
        raise ValueError(f"--protocols repeats a protocol: {names}")
    extra = [parse_policy(text) for text in getattr(args, "policies", [])]
    scenarios = tuple(dict.fromkeys(get_protocol(n).scenario for n in names))
    check_policy_names([r.name for r in extra], scenarios)
    check_run_options(args)
    build_unlisted(extra, scenarios, RegistryBuilder(progress=not args.no_progress))  # a bad model: before --out
    return names


def run(args: argparse.Namespace) -> list[dict[str, Any]]:
    names = resolve(args)
    sweep_policies([math.radians(d) for d in args.thresholds], args.variant)  # bad thresholds fail before Ray starts
    with open_backend(args) as backend:
        return _run_on(backend, names, args)


def _run_on(backend: Backend, names: list[str], args: argparse.Namespace) -> list[dict[str, Any]]:
    specs, fixed, never, reference = sweep_policies([math.radians(d) for d in args.thresholds], args.variant)
    specs += [parse_policy(text) for text in getattr(args, "policies", [])]
    refuse_repeats([s.label for s in specs], " (--policies and the sweep's own)")
    workers = backend.workers
    out: Path = args.out
    where = f"{workers} on Ray" if isinstance(backend, RayBackend) else str(workers)
    print(
        f"thresholds [deg]: {', '.join(f'{math.degrees(p):g}' for p in fixed.values())}; reference: {reference}; "
        f"protocols: {', '.join(names)}; workers: {where}"
    )
    build = RegistryBuilder(progress=not args.no_progress)
    settings = {"protocols": names, "variant": args.variant, "phi_a": fixed, "workers": workers}
    if args.episodes is not None:
        settings["episodes"] = args.episodes
    documents = []
    with ResultsFolder(out, settings) as folder:
        for name in names:
            protocol = sized_protocol(name, args.episodes)
            here, aggregate = expand_agents(specs, protocol.scenario)  # ppo: each training seed, reported across
            start = time.perf_counter()
            runs = evaluate(protocol, here, progress=not args.no_progress, build=build, backend=backend)
            document = results_document(protocol, runs, time.perf_counter() - start, workers, aggregate)
            document.update(reference=reference, never=never, phi_a=fixed, versus=versus_reference(runs, reference))
            atomic_write_json(out / f"{name}.json", document)
            folder.record(out / f"{name}.json")
            documents.append(document)
        table = threshold_sweep_table(documents)
        print("\n" + table)
        atomic_write_text(out / "thresholds.md", table)
        folder.record(out / "thresholds.md")
        figure = folder.record(figures.threshold_sweep_figure(documents, out / "thresholds.png"))
    print(f"wrote {out / 'thresholds.md'}, {figure} and one JSON per protocol in {out} (manifest.json lists them)")
    return documents


def main(argv: Sequence[str] | None = None) -> int:
    return run_main(build_parser(), run, argv)


if __name__ == "__main__":
    sys.exit(main())
