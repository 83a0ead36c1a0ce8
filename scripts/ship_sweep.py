"""Ship a training sweep's finished trials as models, one per training seed.

    python -m scripts.ship_sweep runs/sweep                         # into the user's model folder
    python -m scripts.ship_sweep runs/sweep --into agents/models    # how the project ships its own
    python -m scripts.compare --policies ppo repush-best --agent-models DIR   # then compare them

Every finished trial of ``SWEEP_DIR`` (its ``eval.json`` is valid as ``scripts.sweep`` judges it,
``scripts.trial.eval_is_valid``: a trial the sweep would run again is unfinished) becomes
``<into>/<algo>-<scenario>-seed<k>.zip`` with its JSON card beside it (``pushenv_agents.ship.ship``:
the trial's best model and its training record, the sweep's command), the name ``load_agent(algo, scenario,
seed=k)`` and the policy names ``ppo``/``ppo@k`` look for. Unfinished trials are listed and left
out. Refused, before anything is written: a folder that holds no ``sweep.json`` (or one whose
grid names no protocols, or whose command is no list of strings), a sweep in which two trials
(the same algorithm, scenario and seed with other hyperparameters) would get the same name, a
trial id that is not one folder name, and a finished trial whose model does not load or whose
training record makes no card. Models and cards are checked, then
replace the old ones together.
"""

from __future__ import annotations

import argparse
import re
import shlex
import sys
from collections.abc import Sequence
from pathlib import Path

from pushenv.io import CorruptFileError, atomic_group, load_json
from pushenv_agents.paths import user_models_dir
from pushenv_agents.ship import stage_ship

from .cli import input_dir, interruptible, output_dir
from .trial import eval_is_valid

__all__ = ["build_parser", "main", "model_names", "ship_sweep"]

SWEEP_FILE = "sweep.json"
# a trial's folder name (scripts.sweep_grid.Trial.id): one path component, never a way out of the sweep
TRIAL_ID = re.compile(r"(?P<algo>[a-z0-9]+)-(?P<scenario>[a-z0-9]+)-seed(?P<seed>0|[1-9][0-9]*)(?:-[A-Za-z0-9._=-]*)?")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="pushenv-ship-sweep",
        description="Ship a training sweep's finished trials as <algo>-<scenario>-seed<k> models.",
    )
    parser.add_argument("sweep", type=input_dir, metavar="SWEEP_DIR", help="the folder of pushenv-sweep")
    parser.add_argument(
        "--into",
        type=output_dir,
        default=None,
        metavar="DIR",
        help="model folder (default: the user's, pushenv_agents.user_models_dir(); in a checkout the project's is "
        "agents/models)",
    )
    return parser


def model_names(sweep: Path) -> dict[str, str]:
    """Trial id -> model name (``ppo-paper-seed3``) of every trial of the sweep in ``sweep``;
    ValueError for a folder that is no sweep, a trial id of another form, or two trials that
    would get the same name."""
    path = sweep / SWEEP_FILE
    if not path.is_file():
        raise ValueError(f"{sweep} is no sweep: it holds no {SWEEP_FILE} (pushenv-sweep writes it)")
    try:
        trials = load_json(path)["trials"]
        ids = list(trials)
    except (CorruptFileError, KeyError, TypeError) as exc:
        raise ValueError(f"{path}: not a sweep record ({exc})") from None
    names: dict[str, str] = {}
    for trial_id in ids:
        match = TRIAL_ID.fullmatch(trial_id) if isinstance(trial_id, str) else None
        if match is None:
            raise ValueError(
                f"{path}: trial {str(trial_id)[:80]!r} is not named <algo>-<scenario>-seed<k>[-hyperparameters] "
                "(one folder name of letters, digits, '.', '_', '=', '-')"
            )
        folder = sweep / trial_id
        if folder.is_symlink() or (folder.exists() and not folder.is_dir()):
            raise ValueError(f"{path}: trial {trial_id!r}: {folder} is a link or not a folder; not shipped")
        names[trial_id] = f"{match['algo']}-{match['scenario']}-seed{match['seed']}"
    by_name: dict[str, list[str]] = {}
    for trial_id, name in names.items():
        by_name.setdefault(name, []).append(trial_id)
    clashes = {name: found for name, found in by_name.items() if len(found) > 1}
    if clashes:
        shown = "; ".join(f"{name}: {', '.join(found)}" for name, found in clashes.items())
        raise ValueError(
            f"{sweep}: trials with other hyperparameters would ship under the same name ({shown}); "
            "ship a sweep of one hyperparameter setting (each setting its own sweep folder)"
        )
    return names


def ship_sweep(sweep: Path, into: Path | None = None) -> tuple[list[Path], list[str]]:
    """Ship every finished trial of ``sweep`` into ``into`` (default: ``user_models_dir()``);
    (the model files written, the unfinished trials left out). Every finished trial is checked
    first (its training record names its algorithm, scenario and seed; its ``best_model.zip``
    loads; its card can be made), then all models and cards replace the old ones together
    (``pushenv.io.atomic_group``): one bad trial ships nothing. ValueError as ``model_names``,
    and for a finished trial that fails a check, naming it."""
    names = model_names(sweep)
    into = user_models_dir() if into is None else into
    command, protocols = _command_and_protocols(sweep / SWEEP_FILE)
    finished = {t: n for t, n in names.items() if eval_is_valid(sweep / t / "eval.json", t, protocols)}
    for trial_id, name in finished.items():
        try:
            config = load_json(sweep / trial_id / "config.json")
            recorded = f"{config['algo']}-{config['scenario']}-seed{config['seed']}"
        except (OSError, CorruptFileError, KeyError, TypeError) as exc:
            raise ValueError(f"trial {trial_id}: no readable training record config.json ({exc})") from None
        if recorded != name:
            raise ValueError(f"trial {trial_id}: its config.json is of {recorded}, not {name}")
    with atomic_group() as stage:
        shipped = []
        for trial_id, name in finished.items():
            try:
                shipped.append(stage_ship(stage, sweep / trial_id, name, into, command))
            except ValueError as exc:
                raise ValueError(f"trial {trial_id}: {exc}; nothing shipped") from None
    return shipped, [t for t in names if t not in finished]


def _command_and_protocols(path: Path) -> tuple[str | None, tuple[str, ...]]:
    """The sweep's command for the cards (None if it recorded none) and the protocols its trials
    were evaluated on, from ``sweep.json`` at ``path`` (read by ``model_names`` already);
    ValueError naming the file if either is of another kind."""
    document = load_json(path)
    argv = document.get("command") or []
    if not isinstance(argv, list) or not all(isinstance(a, str) for a in argv):
        raise ValueError(f"{path}: not a sweep record (its command is no list of strings)")
    grid = document.get("grid")
    protocols = grid.get("protocols") if isinstance(grid, dict) else None
    if not isinstance(protocols, list) or not protocols or not all(isinstance(p, str) for p in protocols):
        raise ValueError(f"{path}: not a sweep record (its grid names no protocols)")
    command = "pushenv-sweep " + shlex.join(argv[1:]) if argv else None  # argv[0]: the module
    return command, tuple(protocols)


@interruptible("nothing shipped: the model folder is as it was (models and cards replace the old ones together, last)")
def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        shipped, unfinished = ship_sweep(args.sweep, args.into)
    except ValueError as exc:
        parser.error(str(exc))
    for path in shipped:
        print(f"shipped {path} (+ {path.with_suffix('.json').name})")
    if unfinished:
        print(f"not finished, not shipped: {', '.join(unfinished)}")
    if not shipped:
        print(f"no finished trial in {args.sweep}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
