"""Train a PPO or DQN agent on pushenv (``python -m scripts.train --help``).

Reads top to bottom like a cleanrl script: configuration, one seeding block, the training envs,
the evaluation env and callbacks, the model (new or resumed), ``learn``, and the files written.

Output directory layout (``TrainConfig.output_dir``)::

    config.json            the resolved configuration and the command line
    learning_curve.json    success rate and mean reward vs env steps (one point per evaluation)
    best_model.zip         the evaluated model with the best success rate (ties: best mean reward)
    final_model.zip        the model at the end of training
    checkpoints/           ckpt_<steps>.zip (+ the DQN replay buffer) every checkpoint_freq steps
    tb/                    TensorBoard logs (``tensorboard --logdir <output_dir>/tb``)

Every file is written atomically (``pushenv.io``). ``--resume`` continues from the newest
readable checkpoint with the saved configuration; it is an error if ``--output-dir`` holds no run
(no ``config.json``), so a mistyped directory never silently starts a new run. ``--ship-as NAME``
copies the best model to ``agents/models/NAME.zip`` with ``NAME.json`` (configuration, command,
training time, learning curve) beside it.

Bad command-line input (a malformed or unknown ``--hp``, a bad ``--ship-as`` name, ``--resume``
without a run, an ``--output-dir`` that already holds a run) is an argparse error (exit code 2,
the message on stderr) before any env, model or file is made.
"""

from __future__ import annotations

import argparse
import dataclasses
import re
import shlex
import shutil
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import pushenv
from agents.config import DQNConfig, PPOConfig, TrainConfig, config_from_dict, config_to_dict
from agents.features import EgocentricFeatures
from agents.loading import load_sb3_model
from pushenv.io import CorruptFileError, atomic_path, atomic_write_json, load_json

MODELS_DIR = Path(__file__).resolve().parent / "models"
EVAL_SEED_OFFSET = 5_000  # eval env seed = seed + this: not a training env seed, and below the
# evaluation protocols' seeds (>= 10_000, pushenv.evaluation.protocols), so model selection never sees them


class ScaleReward(gym.RewardWrapper[np.ndarray, np.int64]):
    """Multiply rewards by a positive constant (keeps the optimal policy; tames value targets)."""

    def __init__(self, env: gym.Env[np.ndarray, np.int64], scale: float) -> None:
        super().__init__(env)
        self.scale = float(scale)

    def reward(self, reward: Any) -> float:
        return float(reward) * self.scale


def make_env_fn(
    scenario: str,
    shaping_weight: float = 0.0,
    gamma: float = 1.0,
    reward_scale: float = 1.0,
    max_episode_steps: int = pushenv.DEFAULT_MAX_EPISODE_STEPS,
) -> Callable:
    """A factory for DummyVecEnv: pushenv -> Monitor -> reward scale -> egocentric features.

    The failure cost is pinned to the registered step limit (400) whatever ``max_episode_steps``
    is, so that a shorter training TimeLimit changes how often episodes restart, not the task.
    """
    from stable_baselines3.common.monitor import Monitor

    def make() -> gym.Env:
        env = gym.make(
            pushenv.ENV_ID,
            scenario=scenario,
            shaping_weight=shaping_weight,
            shaping_gamma=gamma,
            failure_cost=float(pushenv.DEFAULT_MAX_EPISODE_STEPS),
            max_episode_steps=max_episode_steps,
        )
        env = Monitor(env)  # episode return/length/success for SB3's rollout/* logs
        if reward_scale != 1.0:
            env = ScaleReward(env, reward_scale)
        return EgocentricFeatures(env)

    return make


def make_callbacks(config: TrainConfig, out: Path, eval_env: Any, curve: list[dict[str, Any]]) -> list[Any]:
    """SB3's EvalCallback (success rate) with an after-eval hook writing the curve and best model."""
    from stable_baselines3.common.callbacks import BaseCallback, EvalCallback

    class RecordEvaluation(BaseCallback):
        """After each evaluation: append to learning_curve.json; save a new best model atomically."""

        def _on_step(self) -> bool:
            parent = self.parent
            assert isinstance(parent, EvalCallback)
            successes = list(parent._is_success_buffer)  # this evaluation's info["is_success"] at episode ends
            point = {
                "timesteps": int(self.num_timesteps),
                "success_rate": float(np.mean(successes)) if successes else 0.0,
                "mean_reward": float(parent.last_mean_reward),  # unshaped: -steps, -401 more per failure
                "n_episodes": len(successes),
                "wall_time_s": round(time.monotonic() - started, 1),
            }
            best = max(curve, key=_score) if curve else None
            curve.append(point)
            if best is None or _score(point) > _score(best):
                with atomic_path(out / "best_model.zip") as tmp:
                    self.model.save(tmp)
                point["best"] = True
            atomic_write_json(out / "learning_curve.json", {"points": curve})
            return True

    class AtomicCheckpoint(BaseCallback):
        """Every checkpoint_freq env steps: the model (and DQN replay buffer), written atomically."""

        def __init__(self) -> None:
            super().__init__()
            self.next_at = 0

        def _on_training_start(self) -> None:
            self.next_at = (self.num_timesteps // config.checkpoint_freq + 1) * config.checkpoint_freq

        def _on_step(self) -> bool:
            if self.num_timesteps >= self.next_at:
                save_checkpoint(self.model, out / "checkpoints", self.num_timesteps)
                self.next_at += config.checkpoint_freq
            return True

    started = time.monotonic()
    evaluation = EvalCallback(
        eval_env,
        callback_after_eval=RecordEvaluation(),
        n_eval_episodes=config.n_eval_episodes,
        eval_freq=max(config.eval_freq // config.num_envs, 1),  # EvalCallback counts vec-env steps
        deterministic=True,
        verbose=0,
    )
    return [evaluation, AtomicCheckpoint()]


def _score(point: dict[str, Any]) -> tuple[float, float]:
    return (point["success_rate"], point["mean_reward"])


def save_checkpoint(model: Any, directory: Path, steps: int) -> None:
    """ckpt_<steps>.zip, and for DQN ckpt_<steps>_buffer.pkl (buffer first: the zip marks completion)."""
    if hasattr(model, "replay_buffer") and model.replay_buffer is not None:
        with atomic_path(directory / f"ckpt_{steps}_buffer.pkl") as tmp:
            model.save_replay_buffer(tmp)
    with atomic_path(directory / f"ckpt_{steps}.zip") as tmp:
        model.save(tmp)


def checkpoints(directory: Path) -> list[tuple[int, Path]]:
    """(steps, path) of the checkpoints in ``directory``, newest first."""
    found = []
    for p in directory.glob("ckpt_*.zip"):
        m = re.fullmatch(r"ckpt_(\d+)\.zip", p.name)
        if m:
            found.append((int(m.group(1)), p))
    return sorted(found, reverse=True)


def build_model(config: TrainConfig, env: Any, tb_dir: Path) -> Any:
    from stable_baselines3 import DQN, PPO

    cls = PPO if config.algo == "ppo" else DQN
    return cls(
        "MlpPolicy", env, seed=config.seed, tensorboard_log=str(tb_dir), device="cpu", **config.hyper.to_sb3_kwargs()
    )


def resume_model(config: TrainConfig, env: Any, out: Path) -> tuple[Any, int] | None:
    """The newest readable checkpoint loaded onto ``env`` and its step count, or None."""
    for steps, path in checkpoints(out / "checkpoints"):
        try:
            model = load_sb3_model(path, config.algo, env=env, tensorboard_log=str(out / "tb"))
            buffer = path.with_name(f"ckpt_{steps}_buffer.pkl")
            if config.algo == "dqn" and buffer.exists():
                model.load_replay_buffer(buffer)
        except (CorruptFileError, OSError, EOFError, ValueError) as exc:
            print(f"skipping unreadable checkpoint {path}: {exc}", file=sys.stderr)
            continue
        return model, steps
    return None


def train(config: TrainConfig, *, resume: bool = False, command: str = "", progress_bar: bool = True) -> Path:
    """Run one training; return the output directory (see the module docstring)."""
    import torch
    from stable_baselines3.common.utils import set_random_seed
    from stable_baselines3.common.vec_env import DummyVecEnv

    out = Path(config.output_dir)
    saved_config = out / "config.json"
    if saved_config.exists() and not resume:
        raise FileExistsError(f"{out} already holds a run; pass --resume to continue it or choose another --output-dir")
    record: dict[str, Any] = {"command": command}
    if saved_config.exists():  # resuming: the command that started the run stays the record
        saved = load_json(saved_config)
        record = {"command": saved.get("command") or command, "resumed_by": [*saved.get("resumed_by", []), command]}

    # -- seeding: one block --------------------------------------------------------------------
    torch.set_num_threads(1)  # small MLPs: threads cost more than they give (DQN ran ~2x faster)
    set_random_seed(config.seed)  # python, numpy, torch

    # -- envs: shaped and scaled for training, unshaped for evaluation ------------------------
    gamma = config.hyper.gamma
    train_env = DummyVecEnv(
        [
            make_env_fn(config.scenario, config.shaping_weight, gamma, config.reward_scale, config.train_episode_steps)
            for _ in range(config.num_envs)
        ]
    )
    train_env.seed(config.seed)  # env i gets seed + i
    eval_env = DummyVecEnv([make_env_fn(config.scenario)])
    eval_env.seed(config.seed + EVAL_SEED_OFFSET)

    # -- model: new, or resumed from the newest readable checkpoint ----------------------------
    curve: list[dict[str, Any]] = []
    resumed = resume_model(config, train_env, out) if resume else None
    if resumed is not None:
        model, steps = resumed
        if (out / "learning_curve.json").exists():
            curve = [p for p in load_json(out / "learning_curve.json")["points"] if p["timesteps"] <= steps]
        print(f"resuming {out} from the checkpoint at {steps} steps")
    else:
        model = build_model(config, train_env, out / "tb")
    history = load_json(saved_config).get("wall_time_s", 0.0) if resumed is not None and saved_config.exists() else 0.0
    atomic_write_json(saved_config, {**config_to_dict(config), **record, "wall_time_s": history})

    # -- learn -----------------------------------------------------------------------------------
    started = time.monotonic()
    remaining = config.total_timesteps - model.num_timesteps
    if remaining > 0:
        model.learn(
            total_timesteps=remaining,
            callback=make_callbacks(config, out, eval_env, curve),
            tb_log_name=f"{config.algo}-{config.scenario}",
            reset_num_timesteps=resumed is None,
            progress_bar=progress_bar,
        )
    wall = history + time.monotonic() - started
    with atomic_path(out / "final_model.zip") as tmp:
        model.save(tmp)
    if not (out / "best_model.zip").exists():  # no evaluation ran (a budget below eval_freq)
        with atomic_path(out / "best_model.zip") as tmp:
            shutil.copyfile(out / "final_model.zip", tmp)
    atomic_write_json(saved_config, {**config_to_dict(config), **record, "wall_time_s": round(wall, 1)})
    train_env.close()
    eval_env.close()
    return out


def check_ship_name(name: str) -> None:
    """ValueError unless ``name`` is a simple lowercase file stem (no path), like 'ppo-paper'."""
    if not isinstance(name, str) or not re.fullmatch(r"[a-z0-9][a-z0-9_.-]*", name):
        raise ValueError(
            f"--ship-as must be a simple lowercase name like 'ppo-paper' "
            f"(letters a-z, digits, '_', '.', '-'; no path), got {name!r}"
        )


def ship(out: Path, name: str, models_dir: Path = MODELS_DIR) -> Path:
    """Copy ``out``'s best model to ``models_dir/name.zip`` with its JSON card; return the zip."""
    check_ship_name(name)
    card = load_json(out / "config.json")
    curve = load_json(out / "learning_curve.json")["points"] if (out / "learning_curve.json").exists() else []
    target = models_dir / f"{name}.zip"
    with atomic_path(target) as tmp:
        shutil.copyfile(out / "best_model.zip", tmp)
    best = max(curve, key=_score) if curve else None
    atomic_write_json(
        models_dir / f"{name}.json",
        {
            "name": name,
            "algo": card["algo"],
            "scenario": card["scenario"],
            "command": card.get("command", ""),
            "training_wall_time_s": card.get("wall_time_s"),
            "selected_checkpoint": best,
            "resumed_by": card.get("resumed_by", []),
            "config": {k: v for k, v in card.items() if k not in ("command", "resumed_by", "wall_time_s")},
            "learning_curve": curve,
        },
    )
    return target


# -- command line ------------------------------------------------------------------------------


_TRUE, _FALSE = ("1", "true", "yes", "on"), ("0", "false", "no", "off")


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
    algo_cls: type[PPOConfig] | type[DQNConfig] = PPOConfig if algo == "ppo" else DQNConfig
    other_cls: type[PPOConfig] | type[DQNConfig] = DQNConfig if algo == "ppo" else PPOConfig
    defaults = {f.name: f.default for f in dataclasses.fields(algo_cls)}
    overrides: dict[str, Any] = {}
    for item in items:
        name, sep, value = item.partition("=")
        name = name.strip()
        if not sep or not name:
            raise ValueError(f"--hp {item!r}: expected NAME=VALUE, e.g. --hp learning_rate=1e-3")
        if name not in defaults:
            hint = ""
            if name in {f.name for f in dataclasses.fields(other_cls)}:
                hint = f" ({name!r} is a {other_cls.__name__} hyperparameter; is --algo right?)"
            raise ValueError(
                f"--hp {item!r}: unknown {algo_cls.__name__} hyperparameter {name!r}{hint}; known: {sorted(defaults)}"
            )
        overrides[name] = _parse_value(name, value.strip(), defaults[name])
    return overrides


def _load_saved_config(output_dir: str, total_timesteps: int | None) -> TrainConfig:
    """The configuration of the run in ``output_dir`` (for --resume); ValueError naming the problem."""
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
        fields = {k: v for k, v in saved.items() if k not in ("command", "resumed_by", "wall_time_s")}
        config = config_from_dict(fields)
        if total_timesteps is not None:  # a resume may extend the budget
            config = dataclasses.replace(config, total_timesteps=total_timesteps)
    except (ValueError, TypeError, OSError) as exc:  # CorruptFileError is a ValueError
        raise ValueError(f"--resume: cannot use the saved run {saved_path}: {exc}") from None
    return config


RESUME_HELP = (
    "continue the run in --output-dir from its newest readable checkpoint (from step 0 if it has none yet), "
    "with the run's saved configuration: the other options are ignored except --total-timesteps (extends "
    "the budget) and --ship-as, though --hp items are still checked. It is an error if --output-dir "
    "holds no run (no config.json): a mistyped directory never silently starts a new run"
)


def parse_args(argv: Sequence[str] | None = None) -> tuple[TrainConfig, argparse.Namespace]:
    """The run's configuration and the parsed options; argparse error (exit 2) on any bad input."""
    defaults = TrainConfig()
    parser = argparse.ArgumentParser(
        prog="python -m scripts.train",
        description="Train a PPO or DQN agent on pushenv. Hyperparameters: --hp name=value "
        "(names of agents.config.PPOConfig / DQNConfig, e.g. --hp learning_rate=1e-3 --hp net_arch=64,64). "
        "Bad input is refused (exit code 2) before training starts.",
    )
    parser.add_argument("--algo", choices=("ppo", "dqn"), default=defaults.algo)
    parser.add_argument("--scenario", choices=sorted(pushenv.SCENARIOS), default=defaults.scenario)
    parser.add_argument(
        "--total-timesteps", type=int, default=None, help=f"env steps in all (default {defaults.total_timesteps})"
    )
    parser.add_argument("--n-envs", type=int, default=None, help="parallel training envs (default: 8 PPO, 4 DQN)")
    parser.add_argument("--seed", type=int, default=defaults.seed)
    parser.add_argument("--eval-freq", type=int, default=defaults.eval_freq, help="env steps between evaluations")
    parser.add_argument("--n-eval-episodes", type=int, default=defaults.n_eval_episodes)
    parser.add_argument("--checkpoint-freq", type=int, default=defaults.checkpoint_freq, help="env steps")
    parser.add_argument("--shaping-weight", type=float, default=defaults.shaping_weight, help="0 = no shaping")
    parser.add_argument("--reward-scale", type=float, default=defaults.reward_scale)
    parser.add_argument(
        "--train-episode-steps", type=int, default=defaults.train_episode_steps, help="TimeLimit of the training envs"
    )
    parser.add_argument("--output-dir", default=None, help="default: runs/<algo>-<scenario>")
    parser.add_argument("--hp", action="append", default=[], metavar="NAME=VALUE", help="algorithm hyperparameter")
    parser.add_argument("--resume", action="store_true", help=RESUME_HELP)
    parser.add_argument(
        "--ship-as",
        default=None,
        metavar="NAME",
        help="copy the best model to agents/models/NAME.zip (NAME: lowercase letters, digits, '_', '.', '-')",
    )
    parser.add_argument("--no-progress-bar", action="store_true")
    args = parser.parse_args(argv)

    try:  # every check before any work: a bad name must not cost a whole training run
        if args.ship_as is not None:
            check_ship_name(args.ship_as)
        output_dir = args.output_dir or f"runs/{args.algo}-{args.scenario}"
        if Path(output_dir).exists() and not Path(output_dir).is_dir():
            raise ValueError(f"--output-dir {output_dir!r} is a file, not a directory")
        if args.resume:
            config = _load_saved_config(output_dir, args.total_timesteps)
            parse_hyperparameters(args.hp, config.algo)  # checked (against the saved algo), not applied
            return config, args
        overrides = parse_hyperparameters(args.hp, args.algo)
        if (Path(output_dir) / "config.json").exists():
            raise ValueError(
                f"--output-dir {output_dir!r} already holds a run; pass --resume to continue it or choose another"
            )
        algo_cls: type[PPOConfig] | type[DQNConfig] = PPOConfig if args.algo == "ppo" else DQNConfig
        config = TrainConfig(
            algo=args.algo,
            scenario=args.scenario,
            total_timesteps=defaults.total_timesteps if args.total_timesteps is None else args.total_timesteps,
            n_envs=args.n_envs,
            seed=args.seed,
            eval_freq=args.eval_freq,
            n_eval_episodes=args.n_eval_episodes,
            checkpoint_freq=args.checkpoint_freq,
            shaping_weight=args.shaping_weight,
            reward_scale=args.reward_scale,
            train_episode_steps=args.train_episode_steps,
            output_dir=output_dir,
            algo_config=algo_cls(**overrides),
        )
    except ValueError as exc:
        parser.error(str(exc))
    return config, args


def main(argv: Sequence[str] | None = None) -> int:
    config, args = parse_args(argv)
    command = "python -m scripts.train " + shlex.join(sys.argv[1:] if argv is None else list(argv))
    out = train(config, resume=args.resume, command=command, progress_bar=not args.no_progress_bar)
    print(f"trained {config.algo} on {config.scenario}: {out}/best_model.zip, curve {out}/learning_curve.json")
    if args.ship_as:
        print(f"shipped {ship(out, args.ship_as)}")
    return 0
