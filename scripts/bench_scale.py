"""How the Ray backend compares with the local pool, and how a sweep scales (docs/scale.md).

    python -m scripts.bench_scale                       # everything, 2 workers
    python -m scripts.bench_scale --policies straight approach-push --protocols paper random-small

Measures, in one run on one local Ray of ``--workers`` CPUs:

1. the comparison (``--protocols`` x ``--policies``) on Ray against the local pool, both with
   ``--workers`` workers: wall time of each and their ratio (the documents must be equal);
2. the Ray backend's per-task overhead: the round trip of a no-op task, alone and in a stream of
   ``--tiny-tasks``, against the evaluator's chunk (``chunk_size`` episodes) as measured in 1;
3. a sweep of ``--trials`` PPO trials of ``--sweep-steps`` steps on 1 worker and on ``--workers``:
   wall times and the speed-up (the trials' results must be equal);
4. a control: as many pure-Python tasks of ~1 s on 1 worker and on ``--workers``, the speed-up
   the machine's free cores allow at the time.

Not a test: the machine's load moves the numbers. ``--json FILE`` keeps them.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from pushenv.evaluation.policies import RegistryBuilder, parse_policy
from pushenv.evaluation.protocols import get_protocol, protocol_names
from pushenv.evaluation.runner import LocalPool, chunk_size, evaluate, get_policy
from pushenv.io import atomic_write_json, load_json

from .backends import RayBackend
from .cli import interruptible, output_file, positive_int
from .sweep_grid import Grid
from .trial import run_trial


def _noop(task: int) -> int:
    return task


def _warm(task: int) -> int:
    """Import the learning libraries in a worker (held 1 s, so that every worker gets one)."""
    import stable_baselines3  # noqa: F401

    time.sleep(1.0)
    return task


def _busy(task: int) -> float:
    """A fixed amount of pure-Python work (about 1 s on one free core); its duration [s]."""
    start = time.perf_counter()
    total = 0
    for i in range(12_000_000):
        total += i & 7
    return time.perf_counter() - start + 0 * total


def bench_control(ray_backend: RayBackend, tasks: int) -> dict[str, float]:
    """What the machine gives now: ``tasks`` CPU-bound tasks on 1 worker and on all, the speed-up."""
    figures = {}
    for workers in (1, ray_backend.workers):
        start = time.perf_counter()
        list(RayBackend(workers=workers).map_unordered(_busy, range(tasks)))
        figures[f"control_{workers}_workers_s"] = time.perf_counter() - start
    figures["control_speedup"] = figures["control_1_workers_s"] / figures[f"control_{ray_backend.workers}_workers_s"]
    return figures


def _outcomes(runs: dict[str, Any]) -> dict[str, list[tuple[Any, ...]]]:
    return {k: [(r.seed, r.success, r.steps, r.episode_return) for r in run.results] for k, run in runs.items()}


def bench_compare(args: argparse.Namespace, ray_backend: RayBackend) -> dict[str, Any]:
    """Wall time of the comparison on each backend [s], their ratio, and the mean chunk time [s]."""
    build = RegistryBuilder(progress=False)
    specs = [parse_policy(p) for p in args.policies]
    for name in args.protocols:  # the planners' tables built (or loaded) once, outside the timings
        for spec in specs:
            get_policy(spec, get_protocol(name).scenario, build=build)
    figures: dict[str, Any] = {}
    outcomes: dict[str, dict[str, Any]] = {}
    for label, backend in (("local", LocalPool(args.workers)), ("ray", ray_backend)):
        start = time.perf_counter()
        compute, chunks, episodes = 0.0, 0, 0
        outcomes[label] = {}
        for name in args.protocols:
            protocol = get_protocol(name)
            runs = evaluate(protocol, specs, progress=False, build=build, backend=backend)
            outcomes[label][name] = _outcomes(runs)
            compute += sum(run.compute_seconds for run in runs.values())
            size = chunk_size(len(protocol), len(specs), backend.workers)
            chunks += len(specs) * -(-len(protocol) // size)
            episodes += len(specs) * len(protocol)
        figures[f"{label}_wall_s"] = time.perf_counter() - start
        figures[f"{label}_chunk_s"] = compute / chunks
        figures[f"{label}_episode_s"] = compute / episodes
        figures["episodes"] = episodes
    if outcomes["local"] != outcomes["ray"]:
        raise AssertionError("the Ray backend's episodes differ from the local pool's")
    figures["ray_over_local"] = figures["ray_wall_s"] / figures["local_wall_s"]
    figures["episodes_per_core_s"] = 1.0 / figures["ray_episode_s"]  # in a worker, start-up aside
    return figures


def bench_overhead(
    args: argparse.Namespace, ray_backend: RayBackend, chunk_s: float, episode_s: float
) -> dict[str, float]:
    """Round trip of one no-op Ray task alone and in a stream [s], against a chunk's and an episode's time [s]."""
    alone = RayBackend(workers=1)
    list(alone.map_unordered(_noop, range(10)))  # warm
    start = time.perf_counter()
    list(alone.map_unordered(_noop, range(args.tiny_tasks)))
    sequential = (time.perf_counter() - start) / args.tiny_tasks
    start = time.perf_counter()
    list(ray_backend.map_unordered(_noop, range(args.tiny_tasks)))
    streamed = (time.perf_counter() - start) * ray_backend.workers / args.tiny_tasks  # per task per worker
    return {
        "noop_round_trip_s": sequential,
        "noop_streamed_s": streamed,
        "overhead_of_a_chunk": sequential / chunk_s,
        "episodes_per_task_for_5pct": 20 * sequential / episode_s,
    }


def _trial_numbers(folder: Path) -> dict[str, Any]:
    """A trial's learning curve and evaluation without their timings."""
    curve = [
        {k: v for k, v in p.items() if k != "wall_time_s"} for p in load_json(folder / "learning_curve.json")["points"]
    ]
    protocols = load_json(folder / "eval.json")["protocols"]
    for result in protocols.values():
        result["summary"].pop("compute_seconds", None)
    return {"curve": curve, "eval": protocols}


def bench_sweep(args: argparse.Namespace, ray_backend: RayBackend) -> dict[str, float]:
    """Wall time of the sweep on 1 worker and on all [s], and the speed-up."""
    from .sweep import tasks_of

    grid = Grid(
        algos=("ppo",),
        scenarios=("paper",),
        seeds=tuple(range(args.trials)),
        total_timesteps=args.sweep_steps,
        eval_freq=args.sweep_steps,
        n_eval_episodes=5,
        checkpoint_freq=args.sweep_steps,
        protocols=("paper-small",),
    )
    results, figures = {}, {}
    list(ray_backend.map_unordered(_warm, range(ray_backend.workers)))  # imports outside the timings
    for workers in (1, ray_backend.workers):
        backend = RayBackend(workers=workers)
        with tempfile.TemporaryDirectory() as folder:
            tasks = tasks_of(grid, Path(folder))
            start = time.perf_counter()
            records = list(backend.map_unordered(run_trial, tasks))
            figures[f"sweep_{workers}_workers_s"] = time.perf_counter() - start
            failed = [r for r in records if r["status"] != "done"]
            if failed:
                raise AssertionError(f"trials failed: {failed}")
            results[workers] = {t.trial_id: _trial_numbers(Path(t.folder)) for t in tasks}
            figures[f"trial_train_{workers}_workers_s"] = sum(r["train_seconds"] for r in records) / len(records)
    if results[1] != results[ray_backend.workers]:
        raise AssertionError("the trials' results depend on the number of workers")
    figures["sweep_speedup"] = figures["sweep_1_workers_s"] / figures[f"sweep_{ray_backend.workers}_workers_s"]
    return figures


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m scripts.bench_scale", description=__doc__.split("\n")[0])
    parser.add_argument("--protocols", nargs="+", choices=protocol_names(), default=["paper", "random-small"])
    parser.add_argument("--policies", nargs="+", default=["straight", "approach-push", "push-only"], metavar="NAME")
    parser.add_argument("--workers", type=positive_int, default=2, help="local processes and Ray CPUs")
    parser.add_argument("--tiny-tasks", type=positive_int, default=500, help="no-op tasks of the overhead test")
    parser.add_argument("--trials", type=positive_int, default=4, help="PPO trials of the sweep")
    parser.add_argument("--sweep-steps", type=positive_int, default=4000, help="env steps per trial")
    parser.add_argument("--json", type=output_file, default=None, help="also write the figures here")
    return parser


@interruptible("nothing written but whole files (--json is written whole at the end)")
def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    import ray

    start = time.perf_counter()
    backend = RayBackend(num_cpus=args.workers, workers=args.workers)
    figures: dict[str, Any] = {"ray_start_s": time.perf_counter() - start, "workers": args.workers}
    try:
        figures.update(bench_compare(args, backend))
        figures.update(bench_overhead(args, backend, figures["ray_chunk_s"], figures["ray_episode_s"]))
        figures.update(bench_sweep(args, backend))
        figures.update(bench_control(backend, args.trials))
    finally:
        backend.close()
    figures["ray_version"] = ray.__version__
    for key, value in figures.items():
        print(f"{key:28s} {value:.4g}" if isinstance(value, float) else f"{key:28s} {value}")
    if args.json is not None:
        atomic_write_json(args.json, figures)
    return 0


if __name__ == "__main__":
    sys.exit(main())
