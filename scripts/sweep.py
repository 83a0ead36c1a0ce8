"""A training sweep: train a grid of agents, evaluate each on named protocols, tabulate.

    python -m scripts.sweep --out runs/sweep --algos ppo dqn --scenarios paper random --seeds 0 1 2 \\
        --hp n_steps=64 n_steps=128 --total-timesteps 20000 --protocols paper-small random-small
    python -m scripts.sweep --out runs/sweep --grid grid.toml --ray     # the same, on Ray

Each trial (``scripts.sweep_grid``) trains with the project's training code into
``<out>/<trial-id>/`` and writes ``eval.json`` there (``scripts.trial``); the trials run in
parallel on the backend (``--workers``, ``--ray``, ``--ray-address``: ``scripts.backends``),
one core each. ``<out>/sweep.json`` holds the grid, every trial's status and results, and
``<out>/sweep.md`` a table per (algorithm, scenario): each seed's success rate per protocol.

Started again with the same grid, a sweep runs only the trials without a valid ``eval.json``
(a killed trial resumes: ``scripts.trial``); another grid into the same folder is refused (the
same axes' values in another order are the same grid), and so is a second sweep while one holds
the folder (``<out>/.lock``). A trial that raises is
reported with its error and the others go on; the exit code is then 1.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

from tqdm import tqdm

from pushenv.evaluation.manifest import versions
from pushenv.evaluation.protocols import protocol_names
from pushenv.evaluation.runner import Backend, WorkerDied
from pushenv.io import CorruptFileError, atomic_write_json, atomic_write_text, exclusive_lock, load_json
from pushenv.scenarios import SCENARIOS
from pushenv_agents.config import TrainConfig, check_ppo_rollout, config_from_dict

from .backends import open_backend
from .cli import add_run_options, check_local_workers, exit_code, output_dir, positive_int, seed_int
from .policies import RL_EXTRA, agents_installed
from .sweep_grid import AXES, Grid, grid_from_file, parse_hp_items
from .sweep_report import summary_tables
from .trial import ALGORITHMS, TrialTask, eval_is_valid, is_seconds, run_trial, train_config, trained_seconds

__all__ = ["build_parser", "grid_of", "main", "run", "tasks_of"]

SWEEP_FILE = "sweep.json"
LOCK = ".lock"


def build_parser() -> argparse.ArgumentParser:
    d = Grid(algos=("ppo",), scenarios=("paper",), seeds=(0,))
    parser = argparse.ArgumentParser(
        prog="pushenv-sweep",
        description="Train a grid of agents (algorithm x scenario x seed x hyperparameters), evaluate each, tabulate.",
        epilog="Resumable: the same command again finishes what is missing. Bad input: exit code 2 before any work.",
    )
    parser.add_argument("--out", type=output_dir, required=True, help="the sweep's folder")
    parser.add_argument("--grid", type=Path, default=None, metavar="FILE", help="grid keys from a JSON or TOML file")
    parser.add_argument("--algos", nargs="+", choices=tuple(ALGORITHMS), default=None, help="default: ppo")
    parser.add_argument("--scenarios", nargs="+", choices=sorted(SCENARIOS), default=None, help="default: paper")
    parser.add_argument("--seeds", nargs="+", type=seed_int, default=None, help="default: 0")
    parser.add_argument(
        "--hp", nargs="+", action="extend", default=None, metavar="NAME=VALUE", help="one axis value per item"
    )
    parser.add_argument(
        "--total-timesteps",
        type=positive_int,
        default=None,
        help="default: the recipe's (pushenv_agents.config.RECIPE_TIMESTEPS; pushenv-train --help lists them)",
    )
    parser.add_argument("--n-envs", type=positive_int, default=None, help="default: the algorithm's")
    parser.add_argument(
        "--eval-freq", type=positive_int, default=None, help=f"env steps (default: {TrainConfig.eval_freq})"
    )
    parser.add_argument(
        "--n-eval-episodes", type=positive_int, default=None, help="default: the algorithm's (RECIPE_EVAL_EPISODES)"
    )
    parser.add_argument(
        "--checkpoint-freq", type=positive_int, default=None, help=f"default: {TrainConfig.checkpoint_freq}"
    )
    parser.add_argument(
        "--protocols", nargs="+", choices=protocol_names(), default=None, metavar="NAME", help=f"default: {d.protocols}"
    )
    add_run_options(parser)
    return parser


_FLAGS: tuple[str, ...] = ("algos", "scenarios", "seeds", "total_timesteps", "n_envs", "eval_freq")
_FLAGS += ("n_eval_episodes", "checkpoint_freq", "protocols")


def grid_of(args: argparse.Namespace) -> Grid:
    """The grid from ``--grid FILE`` and the flags (a flag wins over the file); ValueError if bad."""
    data: dict[str, Any] = grid_from_file(args.grid) if args.grid is not None else {}  # its axes and hp checked
    data = {"algos": ["ppo"], "scenarios": ["paper"], "seeds": [0], **data}
    data.update({k: getattr(args, k) for k in _FLAGS if getattr(args, k) is not None})
    hp = data.pop("hp", {})
    hp = {k: tuple(tuple(v) if isinstance(v, list) else v for v in vs) for k, vs in hp.items()}
    if args.hp is not None:
        hp = parse_hp_items(args.hp, data["algos"])
    for key in AXES:
        if key in data:
            data[key] = tuple(data[key])
    try:
        grid = Grid(**data, hp=hp)
    except TypeError as exc:
        raise ValueError(f"bad grid: {exc}") from None
    unknown = [p for p in grid.protocols if p not in protocol_names()]
    if unknown:
        raise ValueError(f"unknown protocol(s) {unknown}; choose from {protocol_names()}")
    grid.check()
    return grid


def tasks_of(grid: Grid, out: Path) -> list[TrialTask]:
    """One task per trial, each in a folder of its own, each configuration checked by the training
    code's config classes; ValueError naming what is wrong."""
    names = ("total_timesteps", "n_envs", "eval_freq", "n_eval_episodes", "checkpoint_freq")
    settings = {k: getattr(grid, k) for k in names if getattr(grid, k) is not None}  # None: TrainConfig's
    trials = grid.trials()
    named: dict[str, Any] = {}
    for trial in trials:
        if trial.id in named:  # values that differ only in characters a folder name cannot hold
            first, again = dict(named[trial.id].hp), dict(trial.hp)
            raise ValueError(f"--hp: the trials of {first} and {again} would share the folder {trial.id}")
        named[trial.id] = trial
    tasks = []
    for trial in trials:
        try:
            config = train_config(trial.algo, trial.scenario, trial.seed, dict(trial.hp), settings, out / trial.id)
            if not (out / trial.id / "config.json").exists():  # a new trial; one begun resumes as it was started
                check_ppo_rollout(config_from_dict(dict(config)))
        except ValueError as exc:
            raise ValueError(f"trial {trial.id}: {exc}") from None
        tasks.append(TrialTask(trial.id, str(out / trial.id), config, grid.protocols))
    return tasks


@contextlib.contextmanager
def locked(out: Path) -> Iterator[None]:
    """Hold ``<out>/.lock`` exclusively (``out`` made if missing); ValueError if another sweep holds it."""
    out.mkdir(parents=True, exist_ok=True)
    with contextlib.ExitStack() as stack:
        try:
            stack.enter_context(exclusive_lock(out / LOCK))
        except BlockingIOError:
            raise ValueError(f"another sweep is running in {out}; wait for it or choose another --out") from None
        yield


def previous(out: Path, grid: Grid) -> dict[str, Any]:
    """The trials' records of an earlier run of this grid in ``out`` ({} if none); ValueError if
    ``out`` holds another grid's sweep, or something that is no sweep."""
    path = out / SWEEP_FILE
    if not path.exists():
        others = [p.name for p in out.iterdir() if p.name != LOCK]
        if others:
            raise ValueError(f"--out {out} is not empty and holds no {SWEEP_FILE} ({others[:3]}...); choose another")
        return {}
    try:
        document = load_json(path)
    except (OSError, CorruptFileError) as exc:
        raise ValueError(f"{path}: not a sweep record ({exc})") from None
    if not isinstance(document, dict):
        raise ValueError(f"{path}: not a sweep record (a JSON {type(document).__name__}, not an object)")
    for key, default in (("grid", None), ("trials", {})):
        if not isinstance(document.get(key, default), dict):
            raise ValueError(f"{path}: not a sweep record (its {key!r} is no object)")
    changed = grid.differing_keys(document["grid"])
    if changed:
        raise ValueError(f"--out {out} holds a sweep of another grid (differs in {changed}); choose another --out")
    return dict(document.get("trials", {}))


def state_on_disk(
    out: Path, tasks: Sequence[TrialTask], records: dict[str, Any]
) -> tuple[dict[str, Any], list[TrialTask]]:
    """Every trial's record as its folder says, and the trials to run. A trial with a valid
    ``eval.json`` is ``done`` with that file's results (whatever ``sweep.json`` said: a run killed
    between the two writes); any other is ``pending`` and to run (a ``done`` of ``sweep.json``
    without its file included). ``sweep.json`` only lends a finished trial's timings (numbers
    only), else ``trained.json`` its training time (if valid: ``scripts.trial.trained_seconds``)."""
    trials: dict[str, Any] = {}
    todo: list[TrialTask] = []
    for task in tasks:
        path = Path(task.folder) / "eval.json"
        if not eval_is_valid(path, task.trial_id, task.protocols):
            trials[task.trial_id] = {"status": "pending"}
            todo.append(task)
            continue
        old = records.get(task.trial_id)
        timings = old.items() if isinstance(old, dict) else ()
        record = {k: v for k, v in timings if k in ("train_seconds", "eval_seconds") and is_seconds(v)}
        if "train_seconds" not in record:
            seconds = trained_seconds(Path(task.folder) / "trained.json", task.trial_id)
            if seconds is not None:
                record["train_seconds"] = seconds
        trials[task.trial_id] = {
            "trial": task.trial_id,
            "status": "done",
            **record,
            "eval": load_json(path)["protocols"],
        }
    return trials, todo


def final_status(trials: dict[str, Any]) -> str:
    """``complete`` if every trial is done, ``failed`` if any failed, else ``incomplete``."""
    statuses = {record.get("status") for record in trials.values()}
    return "complete" if statuses <= {"done"} else "failed" if "failed" in statuses else "incomplete"


def write_record(out: Path, grid: Grid, trials: dict[str, Any], status: str, argv: Sequence[str]) -> None:
    """``sweep.json`` and ``sweep.md`` as they stand."""
    document = {"status": status, "command": list(argv), "versions": versions(), "grid": grid.as_dict()}
    document["trials"] = trials
    atomic_write_json(out / SWEEP_FILE, document)
    atomic_write_text(out / "sweep.md", summary_tables(grid, trials))


def run(args: argparse.Namespace) -> int:
    """The sweep; 0 if every trial finished, 1 if any failed."""
    grid = grid_of(args)
    out: Path = args.out
    tasks = tasks_of(grid, out)
    argv = [sys.argv[0], *(sys.argv[1:] if args.argv is None else args.argv)]
    with locked(out):
        trials, todo = state_on_disk(out, tasks, previous(out, grid))
        write_record(out, grid, trials, "running", argv)
        print(f"sweep {out}: {len(tasks)} trials, {len(tasks) - len(todo)} finished already")
        failed: list[str] = []
        if todo:
            try:
                with open_backend(args) as backend:
                    print(f"running {len(todo)} trial(s), {backend.workers} at once")
                    failed = _run_trials(backend, todo, trials, out, grid, argv, not args.no_progress)
            except KeyboardInterrupt:
                write_record(out, grid, trials, "interrupted", argv)
                print(f"\ninterrupted: run the same command again to finish {out}", file=sys.stderr)
                raise
            except WorkerDied as exc:  # a worker process killed (the out-of-memory killer): its trial is lost
                write_record(out, grid, trials, final_status(trials), argv)
                raise WorkerDied(f"{exc}; run the same command again to finish {out}") from None
        write_record(out, grid, trials, final_status(trials), argv)
    print("\n" + summary_tables(grid, trials))
    if failed:
        print(f"{len(failed)} trial(s) failed: {', '.join(failed)} (errors in {out / SWEEP_FILE})", file=sys.stderr)
    return 1 if failed else 0


def _run_trials(
    backend: Backend,
    todo: list[TrialTask],
    trials: dict[str, Any],
    out: Path,
    grid: Grid,
    argv: list[str],
    progress: bool,
) -> list[str]:
    failed = []
    with tqdm(total=len(todo), unit="trial", desc="sweep", disable=not progress) as bar:
        for record in backend.map_unordered(run_trial, todo):
            trial_id = record["trial"]
            if record["status"] == "done":
                record["eval"] = load_json(out / trial_id / "eval.json")["protocols"]
            else:
                failed.append(trial_id)
                tqdm.write(f"trial {trial_id} failed: {record['error']}", file=sys.stderr)
            trials[trial_id] = record
            write_record(out, grid, trials, "running", argv)
            bar.update()
    return failed


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    check_local_workers(parser, args)
    args.argv = argv
    try:
        if not agents_installed():
            raise ValueError(f"training needs stable-baselines3 and torch ({RL_EXTRA})")
        tasks_of(grid_of(args), args.out)
    except ValueError as exc:
        parser.error(str(exc))
    return exit_code(lambda: run(args), kept=None)  # run says itself what an interrupted sweep kept


if __name__ == "__main__":
    sys.exit(main())
