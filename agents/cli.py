"""The command line of ``python -m scripts.train``: options, ``--hp`` items, the saved run of ``--resume``.

Bad input is an argparse error (exit code 2, the message on stderr) before any env, model or file is made.
"""

from __future__ import annotations

import argparse
import dataclasses
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import pushenv
from pushenv.io import load_json
from pushenv.world import SHAPING_TARGETS
from pushenv_agents.config import (
    ALGO_CONFIGS,
    ALGOS,
    MAX_SEED,
    RECIPE_EVAL_EPISODES,
    RECIPE_N_ENVS,
    RECIPE_TIMESTEPS,
    TrainConfig,
    check_ppo_rollout,
    config_from_dict,
)
from pushenv_agents.ship import check_ship_name

_TRUE, _FALSE = ("1", "true", "yes", "on"), ("0", "false", "no", "off")


def _seed(text: str) -> int:
    """A training seed, 0..MAX_SEED (what SB3 seeds numpy's global generator with)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer 0..{MAX_SEED}, got {text!r}") from None
    if not 0 <= value <= MAX_SEED:
        raise argparse.ArgumentTypeError(f"must be an integer 0..{MAX_SEED}, got {value}")
    return value


def _parse_value(name: str, text: str, default: Any) -> Any:
    """``text`` as the type of ``default``; ValueError naming ``--hp name=text`` if it is not one."""
    bad = f"--hp {name}={text!r}"
    if isinstance(default, bool):
        if text.lower() not in _TRUE + _FALSE:
            raise ValueError(f"{bad}: expected true or false")
        return text.lower() in _TRUE
    if isinstance(default, int):
        try:
            number = float(text)  # accepts 1e4 and 10000
        except ValueError:
            raise ValueError(f"{bad}: expected an integer") from None
        if not number.is_integer():  # 1.5 (or inf, nan) is refused, not truncated
            raise ValueError(f"{bad}: expected an integer")
        return int(number)
    if isinstance(default, float):
        try:
            return float(text)
        except ValueError:
            raise ValueError(f"{bad}: expected a number") from None
    if isinstance(default, tuple):
        try:
            return tuple(int(v) for v in text.split(","))
        except ValueError:
            raise ValueError(f"{bad}: expected comma-separated integers like 64,64") from None
    return text


def parse_hyperparameters(items: Sequence[str], algo: str) -> dict[str, Any]:
    """``--hp NAME=VALUE`` items as typed keyword arguments of the algorithm's config class.

    ValueError naming the item: no '=', a NAME that is not a field of ``PPOConfig``/``DQNConfig``
    (an other algorithm's field is named as such), or a VALUE that is not of the field's type.
    The values' ranges are checked by the config class itself.
    """
    algo_cls = ALGO_CONFIGS[algo]
    others = [cls for cls in ALGO_CONFIGS.values() if cls is not algo_cls]
    defaults = {f.name: f.default for f in dataclasses.fields(algo_cls)}
    overrides: dict[str, Any] = {}
    for item in items:
        name, sep, value = item.partition("=")
        name = name.strip()
        if not sep or not name:
            raise ValueError(f"--hp {item!r}: expected NAME=VALUE, e.g. --hp learning_rate=1e-3")
        if name not in defaults:
            hint = ""
            for other_cls in others:
                if name in {f.name for f in dataclasses.fields(other_cls)}:
                    hint = f" ({name!r} is a {other_cls.__name__} hyperparameter; is --algo right?)"
            raise ValueError(
                f"--hp {item!r}: unknown {algo_cls.__name__} hyperparameter {name!r}{hint}; known: {sorted(defaults)}"
            )
        overrides[name] = _parse_value(name, value.strip(), defaults[name])
    return overrides


_RECORD_FIELDS = ("command", "resumed_by", "wall_time_s")  # what train writes into config.json beside the config
# Fields a run's config.json may lack: they came after runs were saved without them, and what a
# missing one is given is what those runs did (no near-wall starts, from the first episode, the gap
# to the object as the shaping target, a constant learning rate, tanh layers: ``config_from_dict``).
_MISSING_MEANS_BEFORE = (
    "near_wall_fraction",
    "near_wall_after",
    "shaping_target",
    "algo_config.lr_schedule",
    "algo_config.activation",
)


def _check_saved_fields(fields: dict[str, Any]) -> None:
    """ValueError naming every field of a run's saved configuration that is missing or unknown, and
    the fields not of their JSON type that the config classes cannot name themselves.

    ``train`` writes every field of ``TrainConfig`` and of the algorithm's config class, so a run's
    config.json must hold them all: a field left out (deleted by hand, say) is refused rather than
    resumed with its default, which may not be what the run was started with; only the fields of
    ``_MISSING_MEANS_BEFORE`` may be missing, in runs saved before they existed. The values' ranges
    (and the other fields' types) are then checked by the config classes.
    """
    known = [f.name for f in dataclasses.fields(TrainConfig)]
    missing = [name for name in known if name not in fields]
    unknown = sorted(set(fields) - set(known))
    problems = []
    algo_data = fields.get("algo_config")
    algo_cls = ALGO_CONFIGS.get(fields["algo"]) if isinstance(fields.get("algo"), str) else None
    if "algo_config" in fields and not isinstance(algo_data, dict):
        problems.append(f"algo_config is {_json_type(algo_data)}, not an object of hyperparameters")
    elif isinstance(algo_data, dict) and algo_cls is not None:  # an unknown algo: TrainConfig names it
        names = [f.name for f in dataclasses.fields(algo_cls)]
        missing += [f"algo_config.{name}" for name in names if name not in algo_data]
        unknown += [f"algo_config.{name}" for name in sorted(set(algo_data) - set(names))]
        arch = algo_data.get("net_arch", [])
        if not isinstance(arch, list):
            problems.append(f"algo_config.net_arch is {_json_type(arch)} {arch!r}, not a list of layer widths")
    scales = fields.get("noise_scales")
    if scales is not None and not isinstance(scales, list):
        problems.append(f"noise_scales is {_json_type(scales)} {scales!r}, not null or a list [low, high]")
    missing = [name for name in missing if name not in _MISSING_MEANS_BEFORE]
    if unknown:
        problems.insert(0, f"it holds the field(s) {unknown}, which the configuration does not have")
    if missing:
        hint = "put each back with the value the run was started with"
        problems.insert(0, f"it lacks the field(s) {missing}, which a run's config.json holds ({hint})")
    if problems:
        raise ValueError("; ".join(problems))


def _json_type(value: Any) -> str:
    """The JSON type of a parsed value, in words."""
    names = {bool: "a boolean", int: "a number", float: "a number", str: "a string", list: "a list", dict: "an object"}
    return "null" if value is None else names.get(type(value), type(value).__name__)


def _load_saved_config(output_dir: str, total_timesteps: int | None) -> TrainConfig:
    """The configuration of the run in ``output_dir`` (for --resume); ValueError naming the problem
    and the file: unreadable, not an object, or a field missing, unknown or of the wrong type
    (``_check_saved_fields``) or out of its range (the config classes)."""
    directory = Path(output_dir)
    saved_path = directory / "config.json"
    if not directory.exists():
        raise ValueError(
            f"--resume: {output_dir!r} does not exist, so there is no run to resume; "
            "drop --resume to start a new run there"
        )
    if not saved_path.is_file():
        raise ValueError(
            f"--resume: {output_dir!r} holds no previous run (no config.json); drop --resume to start a new run there"
        )
    try:
        saved = load_json(saved_path)
        if not isinstance(saved, dict):
            raise ValueError(f"expected a JSON object, got {type(saved).__name__}")
        fields = {k: v for k, v in saved.items() if k not in _RECORD_FIELDS}
        _check_saved_fields(fields)
        config = config_from_dict(fields)
        # The run continues in the folder given, wherever it was started: a moved or copied run
        # never writes back into the folder its config.json names.
        config = dataclasses.replace(config, output_dir=output_dir)
        if total_timesteps is not None:  # a resume may extend the budget
            config = dataclasses.replace(config, total_timesteps=total_timesteps)
    except (ValueError, TypeError, OSError) as exc:  # CorruptFileError is a ValueError
        raise ValueError(f"--resume: cannot use the saved run {saved_path}: {exc}") from None
    return config


RESUME_HELP = (
    "continue the run in --output-dir from its newest readable checkpoint (from step 0 if it has none yet), "
    "writing only inside --output-dir (a moved or copied run continues where it is now), "
    "with the run's saved configuration: the other options are ignored except --total-timesteps (extends "
    "the budget) and --ship-as, though --hp items are still checked. It is an error if --output-dir "
    "holds no run (no config.json), so a mistyped directory never silently starts a new run, and if its "
    "config.json lacks a field of the configuration or holds an unknown one (no field is filled in with a default "
    "but those that runs saved before them lack)"
)


def build_parser() -> argparse.ArgumentParser:
    """The options of ``pushenv-train`` (defaults: ``TrainConfig``'s)."""
    defaults = TrainConfig()
    parser = argparse.ArgumentParser(
        prog="pushenv-train",
        description="Train a PPO or DQN agent on pushenv. Hyperparameters: --hp name=value "
        "(names of pushenv_agents.config.PPOConfig / DQNConfig, e.g. --hp learning_rate=1e-3 --hp net_arch=64,64). "
        "Bad input is refused (exit code 2) before training starts.",
    )
    parser.add_argument("--algo", choices=ALGOS, default=defaults.algo)
    parser.add_argument("--scenario", choices=sorted(pushenv.SCENARIOS), default=defaults.scenario)
    parser.add_argument(
        "--total-timesteps",
        type=int,
        default=None,
        help=f"env steps in all (default: the recipe's, {_per_algo_and_scenario(RECIPE_TIMESTEPS)})",
    )
    parser.add_argument(
        "--n-envs",
        type=int,
        default=None,
        help="parallel training envs (default: " + ", ".join(f"{a} {n}" for a, n in RECIPE_N_ENVS.items()) + ")",
    )
    parser.add_argument(
        "--vec-env",
        choices=("native", "dummy"),
        default=defaults.vec_env,
        help="training vector env (default: %(default)s)",
    )
    parser.add_argument(
        "--noise-scales",
        type=float,
        nargs=2,
        default=None,
        metavar=("LOW", "HIGH"),
        help="each episode at a noise level drawn in [LOW, HIGH] x the scenario's (default on noisy: 1 4)",
    )
    parser.add_argument("--seed", type=_seed, default=defaults.seed, help=f"0..{MAX_SEED}")
    parser.add_argument("--eval-freq", type=int, default=defaults.eval_freq, help="env steps between evaluations")
    parser.add_argument(
        "--n-eval-episodes",
        type=int,
        default=None,
        help="episodes of each evaluation that selects the model (default: the recipe's, "
        + ", ".join(f"{a} {n}" for a, n in RECIPE_EVAL_EPISODES.items())
        + ")",
    )
    parser.add_argument("--checkpoint-freq", type=int, default=defaults.checkpoint_freq, help="env steps")
    parser.add_argument("--shaping-weight", type=float, default=defaults.shaping_weight, help="0 = no shaping")
    parser.add_argument(
        "--shaping-target",
        choices=SHAPING_TARGETS,
        default=defaults.shaping_target,
        help="the robot's term of the shaping potential: its gap to the object, or its distance to the pre-push point",
    )
    parser.add_argument(
        "--near-wall-fraction",
        type=float,
        default=defaults.near_wall_fraction,
        help="share of the training episodes that start with the object near a wall (0: the scenario's starts)",
    )
    parser.add_argument(
        "--near-wall-after",
        type=int,
        default=defaults.near_wall_after,
        metavar="STEPS",
        help="env steps of training before that share starts (default: %(default)s, from the first episode)",
    )
    parser.add_argument("--reward-scale", type=float, default=defaults.reward_scale)
    parser.add_argument(
        "--failure-cost", type=float, default=defaults.failure_cost, help="of the training envs [steps]"
    )
    parser.add_argument(
        "--train-episode-steps", type=int, default=defaults.train_episode_steps, help="TimeLimit of the training envs"
    )
    parser.add_argument(
        "--bootstrap-time-limit",
        action=argparse.BooleanOptionalAction,
        default=defaults.bootstrap_time_limit,
        help="bootstrap the value at the training envs' TimeLimit (--no-bootstrap-time-limit: a terminal state)",
    )
    parser.add_argument("--output-dir", default=None, help="default: runs/<algo>-<scenario>")
    parser.add_argument("--hp", action="append", default=[], metavar="NAME=VALUE", help="algorithm hyperparameter")
    parser.add_argument("--resume", action="store_true", help=RESUME_HELP)
    parser.add_argument(
        "--ship-as",
        default=None,
        metavar="NAME",
        help="copy the best model to NAME.zip in the user's model folder (pushenv_agents.user_models_dir(): "
        "$XDG_DATA_HOME/pushenv/models on Linux), where load_agent finds it by NAME and the commands "
        "take it as that file's path (NAME: lowercase letters, digits, '_', '.', '-')",
    )
    parser.add_argument(
        "--no-progress", "--no-progress-bar", dest="no_progress_bar", action="store_true", help="no progress bar"
    )
    return parser


def _per_algo_and_scenario(values: dict[tuple[str, str], int]) -> str:
    """``{("ppo", "random"): 800_000, ..}`` as "ppo random 800,000, ..." for a help text."""
    return ", ".join(f"{algo} {scenario} {n:,}" for (algo, scenario), n in values.items())


def _check_writable(folder: Path) -> None:
    """ValueError unless a file can be written in ``folder`` or, if it does not exist yet, in its
    nearest existing ancestor (a probe file, removed at once)."""
    probe = folder.absolute()
    while not probe.exists():
        probe = probe.parent
    if not probe.is_dir():
        raise ValueError(f"--output-dir {str(folder)!r}: {probe} is not a directory")
    try:
        with tempfile.TemporaryFile(dir=probe):
            pass
    except OSError as exc:
        raise ValueError(f"--output-dir {str(folder)!r}: cannot write there ({exc.strerror or exc})") from None


def parse_args(argv: Sequence[str] | None = None) -> tuple[TrainConfig, argparse.Namespace]:
    """The run's configuration and the parsed options; argparse error (exit 2) on any bad input."""
    parser = build_parser()
    args = parser.parse_args(argv)

    try:  # every check before any work: a bad name must not cost a whole training run
        if args.ship_as is not None:
            check_ship_name(args.ship_as)
        if args.output_dir is not None and not args.output_dir.strip():
            raise ValueError("--output-dir must name a folder, got an empty string")
        output_dir = args.output_dir if args.output_dir is not None else f"runs/{args.algo}-{args.scenario}"
        if Path(output_dir).exists() and not Path(output_dir).is_dir():
            raise ValueError(f"--output-dir {output_dir!r} is a file, not a directory")
        if args.resume:  # the saved run is checked before the write probe: a refused run's folder is left as it was
            config = _load_saved_config(output_dir, args.total_timesteps)
            parse_hyperparameters(args.hp, config.algo)  # checked (against the saved algo), not applied
            _check_writable(Path(output_dir))
            return config, args
        _check_writable(Path(output_dir))
        overrides = parse_hyperparameters(args.hp, args.algo)
        if (Path(output_dir) / "config.json").exists():
            raise ValueError(
                f"--output-dir {output_dir!r} already holds a run; pass --resume to continue it or choose another"
            )
        algo_cls = ALGO_CONFIGS[args.algo]
        config = TrainConfig(
            algo=args.algo,
            scenario=args.scenario,
            total_timesteps=args.total_timesteps,
            n_envs=args.n_envs,
            vec_env=args.vec_env,
            noise_scales=None if args.noise_scales is None else tuple(args.noise_scales),
            seed=args.seed,
            eval_freq=args.eval_freq,
            n_eval_episodes=args.n_eval_episodes,
            checkpoint_freq=args.checkpoint_freq,
            shaping_weight=args.shaping_weight,
            shaping_target=args.shaping_target,
            near_wall_fraction=args.near_wall_fraction,
            near_wall_after=args.near_wall_after,
            reward_scale=args.reward_scale,
            failure_cost=args.failure_cost,
            train_episode_steps=args.train_episode_steps,
            bootstrap_time_limit=args.bootstrap_time_limit,
            output_dir=output_dir,
            algo_config=algo_cls(**overrides),
        )
        check_ppo_rollout(config)
    except ValueError as exc:
        parser.error(str(exc))
    return config, args
