"""Train a PPO or DQN agent on pushenv (``python -m scripts.train --help``).

``train`` reads top to bottom like a cleanrl script: one seeding block, the training envs, the
evaluation env and callbacks, the model (new or resumed), ``learn``, and the files written. The
parts live beside it: ``pushenv_agents.cli`` (the command line), ``pushenv_agents.envs`` (env factories),
``pushenv_agents.callbacks`` (evaluation, learning curve, checkpoints), ``pushenv_agents.ship`` (``--ship-as``).

Output directory layout (``TrainConfig.output_dir``)::

    config.json            the resolved configuration and the command line
    learning_curve.json    success rate and mean reward vs env steps (one point per evaluation); always
                           written, with no points when no evaluation ran (a budget below eval_freq)
    best_model.zip         the evaluated model with the best success rate (ties: best mean reward);
                           the final model when no evaluation ran
    final_model.zip        the model at the end of training
    checkpoints/           ckpt_<steps>.zip (+ the DQN replay buffer) every checkpoint_freq steps
    tb/                    TensorBoard logs (``tensorboard --logdir <output_dir>/tb``)

Every file is written atomically (``pushenv.io``). ``--resume`` continues from the newest
readable checkpoint with the saved configuration; it is an error if ``--output-dir`` holds no run
(no ``config.json``), so a mistyped directory never silently starts a new run. ``--ship-as NAME``
copies the best model to ``NAME.zip`` in the user's model folder (``pushenv_agents.paths``; never into the
installed package) with ``NAME.json`` (configuration, command, training time, learning curve) beside it.

Bad command-line input (a malformed or unknown ``--hp``, a bad ``--ship-as`` name, ``--resume``
without a run, an ``--output-dir`` that already holds a run) is an argparse error (exit code 2,
the message on stderr) before any env, model or file is made.
"""

from __future__ import annotations

import shlex
import shutil
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from pushenv.io import CorruptFileError, atomic_path, atomic_write_json, load_json
from pushenv_agents.callbacks import checkpoints, make_callbacks, set_near_wall_share
from pushenv_agents.cli import parse_args
from pushenv_agents.config import TrainConfig, config_to_dict
from pushenv_agents.envs import EVAL_SEED_OFFSET, make_env_fn, make_native_env
from pushenv_agents.loading import FeatureFormatError, load_sb3_model, require_rl
from pushenv_agents.ship import ship

__all__ = ["build_model", "resume_model", "train", "main", "checkpoints", "parse_args", "ship"]


def build_model(config: TrainConfig, env: Any, tb_dir: Path) -> Any:
    """A new model whose policy computes the egocentric features from the env's observation."""
    from stable_baselines3 import DQN, PPO

    from pushenv_agents.extractor import POLICIES

    cls = PPO if config.algo == "ppo" else DQN
    policy: Any = POLICIES[config.algo]
    return cls(
        policy,
        env,
        seed=config.seed,
        tensorboard_log=str(tb_dir),
        device="cpu",
        **config.hyper.to_sb3_kwargs(),
    )


def resume_model(config: TrainConfig, env: Any, out: Path) -> tuple[Any, int] | None:
    """The newest readable checkpoint loaded onto ``env`` and its step count, or None.

    A damaged checkpoint is skipped; one of the 23-feature format stops the resume
    (``FeatureFormatError``): skipping it would restart the run from scratch in its folder.
    """
    for steps, path in checkpoints(out / "checkpoints"):
        try:
            model = load_sb3_model(path, config.algo, config=config, env=env, tensorboard_log=str(out / "tb"))
            buffer = path.with_name(f"ckpt_{steps}_buffer.pkl")
            if config.algo == "dqn" and buffer.exists():
                model.load_replay_buffer(buffer)
        except FeatureFormatError:
            raise
        except (CorruptFileError, OSError, EOFError, ValueError) as exc:
            print(f"skipping unreadable checkpoint {path}: {exc}", file=sys.stderr)
            continue
        return model, steps
    return None


def train(config: TrainConfig, *, resume: bool = False, command: str = "", progress_bar: bool = True) -> Path:
    """Run one training; return the output directory (see the module docstring).

    The folder always ends with config.json, learning_curve.json, best_model.zip and final_model.zip,
    whatever the budget: with a budget below ``eval_freq`` no evaluation runs, the curve has no points
    and the best model is the final one.
    """
    import torch
    from stable_baselines3.common.utils import set_random_seed
    from stable_baselines3.common.vec_env import DummyVecEnv

    from pushenv_agents.vec_wrappers import TerminalTimeLimit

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
    train_env: Any
    eval_env: Any
    if config.vec_env == "native":  # env i gets seed + i in both kinds
        train_env = make_native_env(
            config.scenario, config.num_envs, config.seed, config.shaping_weight, gamma, config.reward_scale,
            config.train_episode_steps, config.noise_scales, failure_cost=config.failure_cost,
            shaping_target=config.shaping_target, near_wall_fraction=config.near_wall_fraction,
            near_wall_after=config.near_wall_after,
        )  # fmt: skip
        eval_env = make_native_env(  # one episode per sub-env, the same ones at every evaluation
            config.scenario, config.eval_episodes, config.seed + EVAL_SEED_OFFSET,
            noise_scales=config.noise_scales, fixed_episodes=True,
        )  # fmt: skip
    else:
        train_env = DummyVecEnv(
            [
                make_env_fn(
                    config.scenario,
                    config.shaping_weight,
                    gamma,
                    config.reward_scale,
                    config.train_episode_steps,
                    config.failure_cost,
                    config.shaping_target,
                )  # fmt: skip
                for _ in range(config.num_envs)
            ]
        )
        train_env.seed(config.seed)
        eval_env = DummyVecEnv([make_env_fn(config.scenario)])
        eval_env.seed(config.seed + EVAL_SEED_OFFSET)
    if not config.bootstrap_time_limit:  # the training limit as a terminal state (evaluation keeps the env's)
        train_env = TerminalTimeLimit(
            train_env, config.shaping_weight, gamma, reward_scale=config.reward_scale,
            shaping_target=config.shaping_target,
        )  # the potential 0 at the cut, as at any end

    # -- model: new, or resumed from the newest readable checkpoint ----------------------------
    curve: list[dict[str, Any]] = []
    resumed = resume_model(config, train_env, out) if resume else None
    if resumed is not None:
        model, steps = resumed
        if (out / "learning_curve.json").exists():
            curve = [p for p in load_json(out / "learning_curve.json")["points"] if p["timesteps"] <= steps]
        print(f"resuming {out} from the checkpoint at {steps} steps")
        if config.near_wall_after:  # before learn() resets the envs: their first episodes draw with it
            set_near_wall_share(train_env, config, steps)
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
    if not curve or not (out / "best_model.zip").exists():  # no evaluation ran (a budget below eval_freq)
        with atomic_path(out / "best_model.zip") as tmp:
            shutil.copyfile(out / "final_model.zip", tmp)
    # the curve of the whole run, as the evaluations left it: no points if none ran, and after a resume
    # without an evaluation not the points past the checkpoint the run continued from
    atomic_write_json(out / "learning_curve.json", {"points": curve})
    atomic_write_json(saved_config, {**config_to_dict(config), **record, "wall_time_s": round(wall, 1)})
    train_env.close()
    eval_env.close()
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m scripts.train``: exit 0; 2 on bad input (argparse) or a run of checkpoints to
    convert first; 1 without the rl extra."""
    config, args = parse_args(argv)
    try:
        require_rl()
    except ImportError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    command = "pushenv-train " + shlex.join(sys.argv[1:] if argv is None else list(argv))
    try:
        out = train(config, resume=args.resume, command=command, progress_bar=not args.no_progress_bar)
    except FeatureFormatError as exc:
        print(f"error: --resume: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:  # Ctrl-C: one line, exit 130 as a shell reports SIGINT
        print(
            f"\ninterrupted: the checkpoints in {config.output_dir} are whole; --resume continues from the newest",
            file=sys.stderr,
        )
        return 130
    curve = out / "learning_curve.json"  # train writes it, with no points if no evaluation ran
    points = load_json(curve)["points"] if curve.is_file() else []
    note = ""
    if not points:
        note = (
            f" (no points: no evaluation ran in {config.total_timesteps} steps at --eval-freq {config.eval_freq}; "
            "best_model.zip is the final model)"
        )
    print(f"trained {config.algo} on {config.scenario}: {out}/best_model.zip, curve {curve}{note}")
    if args.ship_as:
        print(f"shipped {ship(out, args.ship_as)}")
    return 0
