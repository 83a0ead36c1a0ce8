"""Checked loading of SB3 model files: a bad file is a clear error here, never a crash inside SB3."""

from __future__ import annotations

import json
import warnings
import zipfile
from pathlib import Path
from typing import Any

from agents.config import ALGOS
from agents.features import N_FEATURES
from pushenv.io import CorruptFileError


def detect_algo(path: str | Path) -> str:
    """``"ppo"`` or ``"dqn"`` from an SB3 zip's stored policy class; CorruptFileError if unreadable."""
    check_zip(path)
    with zipfile.ZipFile(path) as zf:
        try:
            data = json.loads(zf.read("data").decode("utf-8"))
        except (KeyError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise CorruptFileError(f"{path}: not an SB3 model (no readable 'data' member: {exc})") from exc
    policy = json.dumps(data.get("policy_class", ""))
    if "dqn.policies" in policy:
        return "dqn"
    if "ActorCriticPolicy" in policy:
        return "ppo"
    raise ValueError(f"{path}: an SB3 model of an algorithm the agents do not know (policy {policy[:120]})")


def check_zip(path: str | Path) -> None:
    """FileNotFoundError if missing; CorruptFileError if not a complete zip (truncated, altered)."""
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"model file {str(p)!r} does not exist")
    if not zipfile.is_zipfile(p):
        raise CorruptFileError(f"{p}: not a zip archive (truncated or not an SB3 model file)")
    try:
        with zipfile.ZipFile(p) as zf:
            bad = zf.testzip()  # reads every member and checks its CRC
    except (zipfile.BadZipFile, OSError, EOFError, ValueError) as exc:
        raise CorruptFileError(f"{p}: damaged zip archive ({exc})") from exc
    if bad is not None:
        raise CorruptFileError(f"{p}: member {bad!r} fails its CRC check; the file is corrupt")


def load_sb3_model(path: str | Path, algo: str | None = None, **kwargs: Any) -> Any:
    """Load a PPO or DQN model (``algo`` detected when None) with every failure made clear."""
    from stable_baselines3 import DQN, PPO

    algo = algo or detect_algo(path)
    if algo not in ALGOS:
        raise ValueError(f"algo must be 'ppo' or 'dqn', got {algo!r}")
    check_zip(path)
    cls = PPO if algo == "ppo" else DQN
    try:
        with warnings.catch_warnings():
            # An n-step DQN stores replay_buffer_class=NStepReplayBuffer *and* its kwargs
            # ({"n_steps": n, "gamma": g}); SB3 warns on load that n_steps is ignored, but the
            # stored kwargs set it up exactly as trained.
            warnings.filterwarnings(
                "ignore", message=r"`n_steps=\d+` is ignored because a custom", category=UserWarning
            )
            return cls.load(str(path), device="cpu", **kwargs)
    except Exception as exc:  # pickle, torch and key errors from a damaged or foreign file
        raise CorruptFileError(
            f"{path}: cannot load as an SB3 {algo.upper()} model ({type(exc).__name__}: {exc})"
        ) from exc


def load_model(path: Path) -> Any:
    """A model of ``agents.train`` for prediction; ValueError naming ``path`` if it is not one."""
    model = load_sb3_model(path)
    shape = getattr(model.observation_space, "shape", None)
    if shape != (N_FEATURES,):
        raise ValueError(
            f"{path}: the model observes shape {shape}, not the {N_FEATURES} features of agents.features; "
            "it was not trained by agents.train"
        )
    return model
