"""Train and ship the behaviour-cloning agent ``bc``: one set of demonstrations, one student per seed.

    python -m scripts.train_bc --scenario random --seeds 0 1 2 3 4 --into agents/models

1. **Demonstrations** (once, shared by the seeds): ``--demonstrator`` (default ``repush-best``)
   on ``--scenario`` for ``--episodes`` episodes seeded ``--first-seed`` .. (default 1000 ..:
   training-side seeds, none of the PPO/DQN trainings' envs, their evaluations' 5000 .., the
   held-out 8000 .. or the protocols' >= 10 000), written as the Minari dataset
   ``pushenv/<scenario>/<demonstrator>-bc-v0`` under ``<out>/datasets`` (``scripts.demos``). On a
   noisy scenario episode i runs at ``--noise-levels`` (default 1 2 3 4) times its noise, with
   the demonstrator built for that level: the range of the noise-trained PPO and DQN. If the
   dataset is there already (a run again into the same ``--out``), it is read back instead of
   generated; a folder that holds another dataset's run, or a damaged one, is refused by name.
   The demonstrator is one policy (``ppo@0``, not every seed) and its seeds stay below the
   evaluation protocols'.
2. **Behaviour cloning** per seed (``pushenv_agents.bc.fit``) on the demonstrator's successful
   episodes, read from the dataset through Minari: ``<out>/seed<k>/best_model.zip`` (a PPO file)
   and ``config.json`` (the fit's record, the demonstrations' size and cost).
3. **Shipping**: every seed as ``<into>/bc-<scenario>-seed<k>.zip`` with its card (``pushenv_agents.ship``:
   checked, then replaced together), default into the user's model folder.

The card's ``training_wall_time_s`` is the seed's fit; ``config.demos_wall_time_s`` the whole
demonstrations' (they are generated once for all the seeds); ``config.budget_wall_time_s`` the
two added, what the budget of a seed counts.
"""

from __future__ import annotations

import argparse
import shlex
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from pushenv.evaluation.protocols import EVAL_SEED_FLOOR
from pushenv.io import atomic_group, atomic_path, atomic_write_json, load_json
from pushenv.scenarios import SCENARIOS

from .cli import nonnegative_int, output_dir, positive_float, positive_int, run_main, seed_int
from .demos import (
    collect,
    default_dataset_id,
    import_minari,
    level_noise,
    minari_root,
    one_policy,
    valid_dataset_id,
    write_dataset,
)

DEFAULT_EPISODES = 1_000
DEFAULT_FIRST_SEED = 1_000
NOISY_LEVELS = (1.0, 2.0, 3.0, 4.0)


def build_parser() -> argparse.ArgumentParser:
    from pushenv_agents.bc import BCConfig

    defaults = BCConfig()
    parser = argparse.ArgumentParser(
        prog="pushenv-train-bc",
        description="Demonstrations of a planner as a Minari dataset, then one behaviour-cloning agent per seed.",
    )
    parser.add_argument("--scenario", required=True, choices=sorted(SCENARIOS))
    parser.add_argument("--seeds", type=seed_int, nargs="+", required=True, metavar="K")
    parser.add_argument("--demonstrator", default="repush-best", help="a policy id (default: %(default)s)")
    parser.add_argument("--episodes", type=positive_int, default=DEFAULT_EPISODES, help="demonstrations (%(default)s)")
    parser.add_argument("--first-seed", type=nonnegative_int, default=DEFAULT_FIRST_SEED, help="default: %(default)s")
    parser.add_argument(
        "--noise-levels", type=positive_float, nargs="+", default=None, metavar="K",
        help=f"a noisy scenario: episode i at K[i mod len] times its noise (default {' '.join(map(str, NOISY_LEVELS))})",  # noqa: E501
    )  # fmt: skip
    parser.add_argument("--epochs", type=positive_int, default=defaults.epochs, help="default: %(default)s")
    parser.add_argument("--batch-size", type=positive_int, default=defaults.batch_size, help="default: %(default)s")
    parser.add_argument("--learning-rate", type=positive_float, default=defaults.learning_rate)
    parser.add_argument("--out", type=output_dir, default=None, help="run folder (default: runs/bc-<scenario>)")
    parser.add_argument(
        "--into", type=output_dir, default=None, metavar="DIR",
        help="model folder to ship into (default: the user's; the project's, in a checkout: agents/models)",
    )  # fmt: skip
    parser.add_argument("--no-ship", action="store_true", help="train only, ship nothing")
    parser.add_argument("--no-progress", action="store_true")
    return parser


RECORD_KEYS: dict[str, type | tuple[type, ...]] = {  # what demos.json holds, checked where it is read back
    "dataset_id": str, "demonstrator": str, "episodes": int, "first_seed": int, "env_steps": int,
    "successful_episodes": int, "wall_time_s": (int, float),
}  # fmt: skip


def noise_levels(args: argparse.Namespace) -> list[float] | None:
    """The noise levels of the demonstrations (a noisy scenario's default: ``NOISY_LEVELS``);
    ValueError for levels asked of a scenario without noise."""
    levels = args.noise_levels
    if levels is None and SCENARIOS[args.scenario].noise.enabled:
        levels = list(NOISY_LEVELS)
    if levels is not None:
        level_noise(args.scenario, levels[0])
    return levels


def check_demonstrations(args: argparse.Namespace) -> str:
    """The dataset id of the demonstrations, every input checked before any episode runs: a
    demonstrator of one model (``ppo@0``, not every seed), seeds below the protocols', an id
    Minari takes. ValueError otherwise."""
    request = one_policy(args.demonstrator, "--demonstrator")
    last = args.first_seed + args.episodes - 1
    if last >= EVAL_SEED_FLOOR:
        raise ValueError(
            f"--first-seed/--episodes: the demonstrations' seeds {args.first_seed}..{last} must stay below "
            f"{EVAL_SEED_FLOOR}, where the evaluation protocols' seeds begin"
        )
    noise_levels(args)
    dataset_id = default_dataset_id(request.label, args.scenario, "-bc")
    return valid_dataset_id(dataset_id, f"--demonstrator {args.demonstrator!r}: its dataset id")


def read_record(record_path: Path, dataset_id: str) -> dict[str, Any]:
    """The demonstrations' record of a run folder; ValueError naming the file if it is not one, or
    if it records another dataset (the folder holds another scenario's or demonstrator's run)."""
    try:
        record = load_json(record_path)
    except (OSError, ValueError) as exc:
        raise ValueError(f"{record_path}: unreadable ({exc}); remove it and the datasets to regenerate") from None
    bad = [k for k, kind in RECORD_KEYS.items() if not isinstance(record, dict) or not isinstance(record.get(k), kind)]
    if bad:
        raise ValueError(f"{record_path}: not a demonstrations record (no valid {bad}); remove it to regenerate")
    if record["dataset_id"] != dataset_id:
        raise ValueError(
            f"{record_path.parent} holds the run of {record['dataset_id']!r}, not {dataset_id!r}; give another --out"
        )
    return {k: v for k, v in record.items() if k != "root"}  # where it was written: not part of the record


def demonstrations(args: argparse.Namespace, out: Path, dataset_id: str) -> dict[str, Any]:
    """The demonstrations' record (``<out>/demos.json``), generating the dataset ``dataset_id``
    under ``<out>/datasets`` if it is not there, else checking that it holds what is asked."""
    levels = noise_levels(args)
    root = out / "datasets"
    record_path = out / "demos.json"
    if record_path.exists():
        record = read_record(record_path, dataset_id)
        asked = {"demonstrator": args.demonstrator, "episodes": args.episodes, "first_seed": args.first_seed,
                 "noise_levels": levels}  # fmt: skip
        if {k: record.get(k) for k in asked} != asked:
            raise ValueError(
                f"{root / dataset_id} holds other demonstrations ({ {k: record.get(k) for k in asked} }); "
                f"give another --out or the same options ({asked})"
            )
        if not (root / dataset_id).exists():
            raise ValueError(f"{record_path} records {root / dataset_id}, which is gone; remove {record_path}")
        print(f"demonstrations: {dataset_id} read back from {root}", file=sys.stderr)
        return record
    if (root / dataset_id).exists():
        raise ValueError(f"{root / dataset_id} exists without {record_path}; remove it or give another --out")
    started = time.monotonic()
    episodes = collect(args.demonstrator, args.scenario, args.episodes, args.first_seed, levels, not args.no_progress)
    write_dataset(episodes, dataset_id, args.scenario, args.demonstrator, root)
    record = {
        "dataset_id": dataset_id,
        "demonstrator": args.demonstrator,
        "episodes": args.episodes,
        "first_seed": args.first_seed,
        "noise_levels": levels,
        "successful_episodes": sum(e.success for e in episodes),
        "env_steps": sum(len(e.actions) for e in episodes),
        "wall_time_s": time.monotonic() - started,
    }
    atomic_write_json(record_path, record)
    return record


def load_successful(dataset_id: str, root: Path, expected_episodes: int) -> list[tuple[Any, Any]]:
    """(observations acted in (T, 10), actions (T,)) of every successful episode of the dataset
    under ``root``, via Minari; ValueError naming the folder if Minari cannot read it or it holds
    another number of episodes than its record says."""
    minari = import_minari()
    folder = root / dataset_id
    try:
        with minari_root(root):
            dataset = minari.load_dataset(dataset_id)
            if dataset.total_episodes != expected_episodes:
                raise ValueError(f"{dataset.total_episodes} episodes, its record says {expected_episodes}")
            return [
                (episode.observations[:-1], episode.actions)
                for episode in dataset.iterate_episodes()
                if bool(episode.infos["is_success"][-1])
            ]
    except (OSError, ValueError, KeyError) as exc:  # a truncated HDF5 file, a missing part, a mismatch
        raise ValueError(f"{folder}: not a readable dataset ({exc}); remove it and demos.json to regenerate") from None


def run(args: argparse.Namespace) -> list[Path]:
    import torch

    from pushenv_agents.bc import BCConfig, fit
    from pushenv_agents.paths import model_stem, user_models_dir
    from pushenv_agents.ship import stage_ship

    from .policies import check_policy_names

    if len(set(args.seeds)) != len(args.seeds):
        raise ValueError(f"--seeds repeats a seed: {args.seeds}")
    check_policy_names([one_policy(args.demonstrator, "--demonstrator").name], (args.scenario,))
    try:
        import_minari()
    except ImportError as exc:
        raise ValueError(str(exc)) from None
    dataset_id = check_demonstrations(args)
    configs = [
        BCConfig(args.scenario, seed, args.epochs, args.batch_size, args.learning_rate) for seed in args.seeds
    ]
    torch.set_num_threads(1)
    out = args.out or Path("runs") / f"bc-{args.scenario}"
    given = getattr(args, "argv", None)
    command = shlex.join(["pushenv-train-bc", *(sys.argv[1:] if given is None else given)])
    demos = demonstrations(args, out, dataset_id)
    data = load_successful(dataset_id, out / "datasets", demos["episodes"])
    runs = []
    for config in configs:
        model, record = fit(data, config, progress=not args.no_progress)
        folder = out / f"seed{config.seed}"
        with atomic_path(folder / "best_model.zip") as tmp:
            model.save(tmp)
        atomic_write_json(
            folder / "config.json",
            {
                "algo": "bc",
                "scenario": args.scenario,
                "seed": config.seed,
                "bc": config.to_dict(),
                "demonstrations": demos,
                "demo_episodes_used": len(data),
                "env_steps": demos["env_steps"],
                "fit": record,
                "demos_wall_time_s": demos["wall_time_s"],
                "budget_wall_time_s": record["wall_time_s"] + demos["wall_time_s"],
                "wall_time_s": record["wall_time_s"],
                "command": command,
            },
        )
        print(
            f"bc seed {config.seed}: accuracy {record['train_accuracy']:.3f} (held-out episodes "
            f"{record['validation_accuracy']:.3f}), fit {record['wall_time_s']:.1f} s + demonstrations "
            f"{demos['wall_time_s']:.1f} s",
            file=sys.stderr,
        )
        runs.append((config, folder))
    if args.no_ship:
        return [folder for _, folder in runs]
    into = user_models_dir() if args.into is None else args.into
    with atomic_group() as stage:
        shipped = [
            stage_ship(stage, folder, model_stem("bc", args.scenario, config.seed), into, command)
            for config, folder in runs
        ]
    for path in shipped:
        print(f"shipped {path}")
    return shipped


def main(argv: Sequence[str] | None = None) -> int:
    def run_given(args: argparse.Namespace) -> list[Path]:
        args.argv = None if argv is None else list(argv)  # the card's command: what was asked, not this process's argv
        return run(args)

    return run_main(
        build_parser(),
        run_given,
        argv,
        kept="the seeds finished under --out are whole (model, config.json); nothing shipped (all seeds ship together)",
    )


if __name__ == "__main__":
    raise SystemExit(main())
