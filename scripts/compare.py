"""The comparison: run named protocols for named policies; write tables, JSON and figures.

    python -m scripts.compare                                  # all protocols, all available policies
    python -m scripts.compare --quick                          # random, noisy .. noisy-4x on 50 episodes each
    python -m scripts.compare --protocols paper --policies repush fixed-10 fixed-20 push-only
    python -m scripts.compare --protocols paper --policies ppo repush-best --agent-models runs/models
    python -m scripts.compare --protocols noisy-4x --episodes 2000 --policies repush-best fixed-10-best

For each protocol it writes ``<out>/<protocol>.json`` (summaries, paired tests, every episode),
``<out>/<protocol>.md`` (the table it prints) and PNG figures beside them: success rates with
95 % Wilson intervals, and a trajectory per policy coloured by mode (paper Fig. 10); with a
re-push planner also its particles (Fig. 8) and value map (Fig. 9). Protocols that share
their starts at different noise (``noisy``, ``noisy-2x`` .. ``noisy-4x``) also give
``<out>/noise_sweep.md`` and ``noise_sweep.png``: success against noise. Protocols and their
seeds: ``pushenv.evaluation.protocols``; docs/evaluation.md records the results.

An agent named ``ppo`` or ``dqn`` (given, or in the default "every available policy") runs once
per training seed it has a model of for the protocol's scenario (``ppo@0`` .. ``ppo@4``, each
on the same episodes as every policy); with two seeds or more the results keep every seed's
runs and report the agent across seeds (``pushenv.evaluation.seeds``: mean and IQM of the
seeds' success rates with bootstrap intervals, the probability of improvement over
``repush-best``). ``ppo@3`` is that one seed, an ordinary policy. ``--agent-models DIR`` takes
the agents' models from ``DIR`` instead of the shipped and the user's model folders.
"""

from __future__ import annotations

if __name__ == "__main__":  # python -m scripts.compare: as pushenv-compare, the workers' server first
    from pushenv_scripts.launch import start_worker_server

    start_worker_server()

import argparse
import contextlib
import functools
import sys
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from tqdm import tqdm

import pushenv_agents
from pushenv import policies
from pushenv.evaluation import figures
from pushenv.evaluation.manifest import ResultsFolder
from pushenv.evaluation.policies import PolicyRequest, RegistryBuilder, parse_policy
from pushenv.evaluation.protocols import COMPARISON_PROTOCOLS, QUICK_VARIANT, SEEDED, get_protocol, protocol_names
from pushenv.evaluation.report import markdown_table, noise_sweep_table, results_document, write_results
from pushenv.evaluation.runner import Backend, LocalPool, PolicyRun, evaluate, get_policy
from pushenv.io import atomic_write_bytes, atomic_write_text
from pushenv_planners.repush import RepushPolicy, ValueThreshold, write_figures

from .backends import RayBackend, open_backend
from .cli import (
    add_episodes_option,
    add_run_options,
    check_run_options,
    input_dir,
    output_dir,
    run_main,
    sized_protocol,
)
from .policies import (
    build_unlisted,
    check_policy_names,
    default_policies,
    expand_agents,
    file_stem,
    refuse_repeats,
    runs_per_seed,
)

# pyplot keeps global state: one thread of this process draws at a time (see ``Background``).
PYPLOT = threading.Lock()


class Background:
    """``fn()`` in a thread of this process, started now; ``result()`` waits for it and returns
    its value or raises its exception.

    The comparison's process mostly waits for its workers; this overlaps that wait with work of
    its own (the results document, the figures that need no episode). Only where the episodes
    and the trajectory figures run in other processes (``overlapping``): with one worker they
    run in this process, whose pyplot drawing must not be shared between threads.
    """

    def __init__(self, fn: Callable[[], Any]) -> None:
        self._value: Any = None
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, args=(fn,), daemon=True)
        self._thread.start()

    def _run(self, fn: Callable[[], Any]) -> None:
        try:
            self._value = fn()
        except BaseException as exc:  # raised again in the caller's thread by result()
            self._error = exc

    def result(self) -> Any:
        self._thread.join()
        if self._error is not None:
            raise self._error
        return self._value


def overlapping(backend: Backend) -> bool:
    """Whether the backend runs its tasks in other processes, so that this process may draw in a
    thread of its own meanwhile."""
    return backend.workers > 1 or isinstance(backend, RayBackend)


class RunNow:
    """``Background``'s interface without a thread: ``fn()`` runs when its result is asked for
    (when nothing may overlap, the work keeps its place in the sequence)."""

    def __init__(self, fn: Callable[[], Any]) -> None:
        self._fn = fn

    def result(self) -> Any:
        return self._fn()


def start_background(fn: Callable[[], Any], backend: Backend) -> Background | RunNow:
    """``fn`` in a ``Background`` thread if the backend's tasks run elsewhere, else when its
    result is asked for (``RunNow``)."""
    return Background(fn) if overlapping(backend) else RunNow(fn)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="pushenv-compare",
        description="Compare policies (planners, agents, baselines) on fixed evaluation protocols.",
        epilog=f"Protocols: {', '.join(protocol_names())}. "
        "A policy is an id of pushenv.policies (see --list-policies), an SB3 model file (.zip) or "
        "module:attr (a factory attr(scenario, **kwargs) of one's own), optionally with keyword arguments: "
        "ID:key=value,key=value.",
    )
    parser.add_argument(
        "--protocols", nargs="+", default=list(COMPARISON_PROTOCOLS), metavar="NAME", help="default: %(default)s"
    )
    parser.add_argument(
        "--policies",
        nargs="+",
        default=None,
        metavar="NAME",
        help="policy ids, model files (.zip) or module:attr factories (default: every listed id that can run)",
    )
    parser.add_argument(
        "--agent-models",
        type=input_dir,
        default=None,
        metavar="DIR",
        help="take the agents' models (<algo>-<scenario>-seed<k>.zip) from DIR only "
        "(default: the shipped models, then the user's model folder)",
    )
    parser.add_argument("--out", type=output_dir, default=Path("results"), help="output directory (default: results/)")
    parser.add_argument(
        "--quick", action="store_true", help="smoke run: " + ", ".join(f"{a} -> {b}" for a, b in QUICK_VARIANT.items())
    )
    parser.add_argument(
        "--list-policies", action="store_true", help="print every registered policy id and family, and exit"
    )
    add_episodes_option(parser)
    add_run_options(parser)
    return parser


def resolve(args: argparse.Namespace) -> tuple[list[str], list[PolicyRequest], list[str]]:
    """Protocols and policy requests, checked before any work starts (ValueError names the bad ones).

    With explicit ``--policies`` every policy must run on every protocol's scenario. With the
    default (every listed id of ``pushenv.policies`` that runs now) an id that cannot run on any
    of them (an agent without learning libraries or models) is left out, with a note. An agent's
    ``ppo`` stays one request here; ``specs_for`` expands it per protocol into its seeds.
    """
    protocols = [QUICK_VARIANT.get(p, p) if args.quick else p for p in args.protocols]
    unknown = [p for p in protocols if p not in protocol_names()]
    if unknown:
        raise ValueError(f"unknown protocol(s) {unknown}; choose from {protocol_names()}")
    if len(set(protocols)) != len(protocols):
        raise ValueError(f"--protocols repeats a protocol: {protocols}; give each once")
    scenarios = tuple(dict.fromkeys(get_protocol(p).scenario for p in protocols))
    episodes = getattr(args, "episodes", None)
    if episodes is not None:
        if args.quick:
            raise ValueError("--episodes and --quick ask for different protocol sizes; give one")
        if not any(p in SEEDED for p in protocols):
            raise ValueError(f"--episodes applies to the seeded protocols {list(SEEDED)}; none of {protocols} is one")
    models = getattr(args, "agent_models", None)
    notes: list[str] = []
    fixed = [p for p in protocols if p not in SEEDED]
    if episodes is not None and fixed:
        notes.append(f"--episodes {episodes}: {', '.join(fixed)} keep their own episodes")
    if args.policies is not None:
        specs = [parse_policy(t) for t in args.policies]
        check_policy_names([s.name for s in specs], scenarios, models)
    else:
        specs, skipped = default_policies(scenarios, models)
        notes += skipped
    refuse_repeats([s.label for s in specs])
    check_run_options(args)
    build_unlisted(specs, scenarios, RegistryBuilder(progress=not args.no_progress, models_dir=models), models)
    return protocols, specs, notes


def specs_for(
    specs: Sequence[PolicyRequest], scenario: str, explicit: bool, notes: list[str], models_dir: Path | None = None
) -> tuple[list[PolicyRequest], list[str]]:
    """The policies that run on ``scenario`` (by default, those that can: an agent needs a model
    for it), every agent expanded into its seeds (``expand_agents``), and the ids so expanded."""
    kept = []
    for spec in specs:
        missing = None if explicit else policies.check(spec.name, scenario, models_dir)
        if missing:
            notes.append(f"{missing}; skipped on this protocol")
            continue
        kept.append(spec)
    return expand_agents(kept, scenario, models_dir)


def _safe(label: str) -> str:
    return file_stem(label)


def planner_figures(
    specs: Sequence[PolicyRequest], protocols: Sequence[Any], out: Path, build: RegistryBuilder
) -> list[Path]:
    """Particles (Fig. 8) and value map (Fig. 9) of the re-push policies in the comparison, on the
    first protocol (``<policy>_value_map.png``); and for every later protocol whose noise gives a
    value-based policy other tables (a noise sweep: the ``-best`` ones model the noise),
    ``<policy>_<protocol>_value_map.png`` and ``..._particles.png`` too."""
    paths: list[Path] = []
    drawn: set[tuple[PolicyRequest, Any]] = set()
    for k, protocol in enumerate(protocols):
        for spec in specs:
            policy = get_policy(spec, protocol.scenario, protocol.noise, build)
            if not isinstance(policy, RepushPolicy):
                continue
            value_based = isinstance(policy.rule, ValueThreshold)
            if k == 0 and (value_based or spec.name == "push-only"):
                paths += write_figures(out, policy, spec.label)
            elif value_based and (spec, policy.rule.config) not in drawn:
                label = f"{spec.label} on {protocol.name}"
                paths += write_figures(out, policy, label, stem=f"{_safe(spec.label)}_{protocol.name}")
            if value_based:
                drawn.add((spec, policy.rule.config))
    return paths


def agent_figures(specs: Sequence[PolicyRequest], out: Path, models_dir: Path | None = None) -> list[Path]:
    """The agents' learning curves across seeds, one figure per training scenario
    (``learning_curves_<scenario>.png``, from the model cards of the shipped folder or
    ``models_dir``), when agents are compared."""
    if not any(runs_per_seed(s.name) for s in specs):
        return []
    try:
        return pushenv_agents.plot_learning_curves(out, models_dir)
    except (FileNotFoundError, ValueError) as exc:  # no training logs shipped
        print(f"note: {exc}" if str(exc).startswith("no learning curves") else f"note: no learning curves ({exc})")
        return []


def trajectory_figures(protocol: Any, runs: dict[str, PolicyRun], backend: Backend, bar: Any) -> dict[str, bytes]:
    """Each policy's episode chosen by ``figures.trajectory_key`` (as in Fig. 10; its trajectory
    recorded while the episodes ran) drawn on the backend's workers: the PNG of each policy, by label."""
    tasks = []
    for policy_run in runs.values():
        assert policy_run.best is not None, "evaluate(..., record_best=figures.trajectory_key) keeps it"
        tasks.append((policy_run.best, protocol.name))
    drawn: dict[str, bytes] = {}
    for label, png in backend.map_unordered(figures.draw_trajectory, tasks):
        drawn[label] = png
        bar.update(1)
    return drawn


def write_trajectories(
    protocol: Any, runs: dict[str, PolicyRun], drawn: dict[str, bytes], folder: ResultsFolder
) -> None:
    """``<protocol>_trajectory_<policy>.png`` for each policy, in the policies' order."""
    for label in runs:
        path = folder.out / f"{protocol.name}_trajectory_{_safe(label)}.png"
        atomic_write_bytes(path, drawn[label])
        folder.record(path)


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


def built_here(spec: PolicyRequest) -> bool:
    """Whether the comparison builds ``spec`` in its own process before the chunks run (the
    planners: their tables cached once, and used again for their figures); an agent's seed is
    loaded only in the workers that evaluate it, so that this process never loads torch for it."""
    return not runs_per_seed(spec.name)


def run_protocol(
    name: str, specs: list[PolicyRequest], args: argparse.Namespace, backend: Backend
) -> tuple[Any, dict[str, PolicyRun], float]:
    """One protocol's episodes on ``backend`` (each policy's figure episode recorded as it runs,
    ``figures.trajectory_key``): the protocol, its runs by label and the wall time [s]."""
    protocol = sized_protocol(name, getattr(args, "episodes", None))
    build = RegistryBuilder(progress=not args.no_progress, models_dir=getattr(args, "agent_models", None))
    start = time.perf_counter()
    runs = evaluate(
        protocol,
        specs,
        progress=not args.no_progress,
        build=build,
        backend=backend,
        prebuild=built_here,
        record_best=figures.trajectory_key,
    )
    return protocol, runs, time.perf_counter() - start


def report_protocol(
    protocol: Any,
    runs: dict[str, PolicyRun],
    wall: float,
    folder: ResultsFolder,
    backend: Backend,
    args: argparse.Namespace,
    aggregate: Sequence[str] = (),
) -> dict[str, Any]:
    """Write one protocol's JSON, table and figures and print its summary table (``tqdm.write``:
    it may print while the next protocol's bar runs); ``aggregate``: the agents whose seed runs
    (``ppo@k``) are reported across seeds."""
    name = protocol.name
    with tqdm(total=len(runs), unit="figure", desc=f"{name}: figures", disable=args.no_progress, leave=False) as bar:
        # The workers draw the trajectories while this process writes the results.
        drawing = start_background(lambda: trajectory_figures(protocol, runs, backend, bar), backend)
        document = results_document(protocol, runs, wall, backend.workers, aggregate)
        for path in write_results(folder.out, document):
            folder.record(path)
        drawn = drawing.result()
        with PYPLOT:
            folder.record(figures.success_figure(document, folder.out / f"{name}_success.png"))
        write_trajectories(protocol, runs, drawn, folder)
    tqdm.write("\n" + markdown_table(document, pairwise=False))
    tqdm.write(f"{name}: {len(protocol)} episodes x {len(runs)} policies in {wall:.1f} s; pairwise tests in {name}.md")
    return document


def side_figures(all_specs: Sequence[PolicyRequest], protocols: Sequence[Any], args: argparse.Namespace) -> list[Path]:
    """The figures that need no episode: ``planner_figures`` and ``agent_figures`` (pyplot held)."""
    models = getattr(args, "agent_models", None)
    build = RegistryBuilder(progress=not args.no_progress, models_dir=models)
    planner_specs = [s for s in all_specs if not runs_per_seed(s.name)]  # the figures take the re-push planners
    with PYPLOT:
        paths = planner_figures(planner_specs, protocols, args.out, build)
        return paths + agent_figures(all_specs, args.out, models)


def run(args: argparse.Namespace) -> dict[str, Any]:
    if args.list_policies:
        policies.pprint_registry()
        return {}
    if args.ray or args.ray_address:  # names and files checked before Ray starts
        protocols, all_specs, notes = resolve(args)
        with open_backend(args) as backend:
            return _run_on(backend, protocols, all_specs, notes, args)
    with open_backend(args) as backend:
        if isinstance(backend, LocalPool):  # the workers start, importing the policies' code, while names are checked
            backend.start(RegistryBuilder(progress=False, models_dir=getattr(args, "agent_models", None)))
        protocols, all_specs, notes = resolve(args)
        return _run_on(backend, protocols, all_specs, notes, args)


def _run_on(
    backend: Backend, protocols: list[str], all_specs: list[PolicyRequest], notes: list[str], args: argparse.Namespace
) -> dict[str, Any]:
    workers = backend.workers
    where = f"{workers} on Ray" if isinstance(backend, RayBackend) else str(workers)
    print(f"policies: {', '.join(s.label for s in all_specs)}; protocols: {', '.join(protocols)}; workers: {where}")
    for note in notes:
        print(f"note: {note}")
    models = getattr(args, "agent_models", None)
    settings: dict[str, Any] = {"protocols": protocols, "policies": [s.label for s in all_specs], "workers": workers}
    if getattr(args, "episodes", None) is not None:
        settings["episodes"] = args.episodes
    if models is not None:
        settings["agent_models"] = str(models)
    documents = {}
    episodes = getattr(args, "episodes", None)
    sized = [sized_protocol(p, episodes) for p in protocols]
    with ResultsFolder(args.out, settings) as folder:
        # The figures that need no episode (the re-push planners' particles and value maps, the
        # agents' learning curves) are drawn in this process while the workers evaluate.
        side = start_background(lambda: side_figures(all_specs, sized, args), backend)
        # A protocol's results and figures are written while the next one's episodes run (in the
        # workers; one report at a time, in the protocols' order). With nothing to overlap (one
        # local worker) each report is written at once.
        reporting: tuple[str, Background] | None = None
        try:
            for name in protocols:
                protocol_notes: list[str] = []
                explicit = args.policies is not None
                specs, aggregate = specs_for(all_specs, get_protocol(name).scenario, explicit, protocol_notes, models)
                for note in protocol_notes:
                    tqdm.write(f"note ({name}): {note}")
                protocol, runs, wall = run_protocol(name, specs, args, backend)
                if reporting is not None:
                    documents[reporting[0]] = reporting[1].result()
                    reporting = None
                report = functools.partial(report_protocol, protocol, runs, wall, folder, backend, args, aggregate)
                if overlapping(backend):
                    reporting = (name, Background(report))
                else:
                    documents[name] = report()
        except BaseException:
            # An error or Ctrl-C: the report under way and the side figures are finished before the
            # folder is closed (their own errors, if any, give way to the one leaving). A thread left
            # running would meet the interpreter's exit inside compiled code (numba's LLVM loading
            # the planners' kernels), which aborts the process instead of exiting with the code given.
            for pending in ([reporting[1]] if reporting is not None else []) + [side]:
                with contextlib.suppress(BaseException):
                    pending.result()
            raise
        if reporting is not None:
            documents[reporting[0]] = reporting[1].result()
        if not args.no_progress:
            print("figures: noise sweep, re-push planners' particles and value maps, learning curves ...", flush=True)
        sweeps = noise_sweeps(sized)
        for group in sweeps:  # one sweep: noise_sweep.*; several: noise_sweep_<first protocol>.*
            stem = "noise_sweep" if len(sweeps) == 1 else f"noise_sweep_{group[0]}"
            table = noise_sweep_table([documents[p] for p in group])
            print("\n" + table)
            atomic_write_text(args.out / f"{stem}.md", table)
            folder.record(args.out / f"{stem}.md")
            with PYPLOT:
                folder.record(figures.noise_sweep_figure([documents[p] for p in group], args.out / f"{stem}.png"))
        for path in side.result():
            folder.record(path)
    manifest = args.out / "manifest.json"
    print(f"\nwrote {len(folder.document['files'])} files to {args.out} (list and hashes: {manifest})")
    return documents


def main(argv: Sequence[str] | None = None) -> int:
    return run_main(build_parser(), run, argv)


if __name__ == "__main__":
    sys.exit(main())
