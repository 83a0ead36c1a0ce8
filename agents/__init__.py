"""RL agents (PPO, DQN from stable-baselines3) for pushenv, with shipped models.

``load_agent(name_or_path, scenario)`` returns a policy with SB3's ``predict`` signature that
takes the env's *raw* observation, exactly like a planner: the egocentric feature transform
(``agents.features``) runs inside ``predict``. ``"ppo"`` and ``"dqn"`` name the shipped models
of ``agents/models/`` (``<algo>-<scenario>.zip``); the ``noisy`` scenario uses the ``random``
models (trained without noise: how they cope with it is part of the comparison). Training:
``python -m scripts.train --help`` (docs/agents.md).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from agents.features import N_FEATURES, egocentric_features

__all__ = [
    "AGENT_NAMES",
    "MODELS_DIR",
    "AgentPolicy",
    "load_agent",
    "shipped_model_path",
    "plot_learning_curves",
]

AGENT_NAMES = ("ppo", "dqn")
MODELS_DIR = Path(__file__).resolve().parent / "models"
MODEL_SCENARIO = {"paper": "paper", "random": "random", "noisy": "random"}  # scenario -> shipped model


class AgentPolicy:
    """An SB3 model behind the raw-observation ``predict`` of every pushenv policy.

    ``predict(observation (N, 10) or (10,), state, episode_start, deterministic)`` ->
    ``(actions (N,) int64 or as SB3 for one observation, state)``. The policies are memoryless:
    ``state`` is passed through.
    """

    def __init__(self, model: Any, name: str, path: Path) -> None:
        self.model = model
        self.name = name
        self.path = path

    def __repr__(self) -> str:
        return f"AgentPolicy({self.name!r}, path={str(self.path)!r})"

    def predict(
        self,
        observation: Any,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        features = egocentric_features(observation)
        actions, _ = self.model.predict(features, deterministic=deterministic)
        return np.asarray(actions, dtype=np.int64), state


def shipped_model_path(algo: str, scenario: str = "paper") -> Path:
    """Path of the shipped model of ``algo`` for ``scenario`` (``noisy`` -> the ``random`` model)."""
    if algo not in AGENT_NAMES:
        raise ValueError(f"unknown agent {algo!r}; shipped agents are {list(AGENT_NAMES)}, or give a model path")
    if scenario not in MODEL_SCENARIO:
        raise ValueError(f"unknown scenario {scenario!r}; choose one of {sorted(MODEL_SCENARIO)}")
    return MODELS_DIR / f"{algo}-{MODEL_SCENARIO[scenario]}.zip"


def load_agent(name_or_path: str | os.PathLike[str], scenario: str = "paper") -> AgentPolicy:
    """A policy from a shipped agent name (``"ppo"``, ``"dqn"``) or from an SB3 model file.

    ValueError for an unknown name or scenario or a model of the wrong shape,
    FileNotFoundError for a missing file, ``pushenv.io.CorruptFileError`` for a damaged one.
    """
    from agents.loading import load_sb3_model

    if scenario not in MODEL_SCENARIO:
        raise ValueError(f"unknown scenario {scenario!r}; choose one of {sorted(MODEL_SCENARIO)}")
    if not isinstance(name_or_path, (str, os.PathLike)):
        raise TypeError(f"load_agent needs an agent name or a model path (str), got {type(name_or_path).__name__}")
    text = os.fspath(name_or_path)
    if not isinstance(text, str) or not text:
        raise ValueError(f"load_agent needs an agent name {list(AGENT_NAMES)} or a model path, got {name_or_path!r}")
    if text in AGENT_NAMES:
        path = shipped_model_path(text, scenario)
        if not path.is_file():
            raise FileNotFoundError(
                f"the shipped {text} model for scenario {scenario!r} is missing ({path}); train it with "
                f"python -m scripts.train --algo {text} --scenario {MODEL_SCENARIO[scenario]} "
                f"--ship-as {path.stem} (docs/agents.md)"
            )
        name = text
    else:
        path = Path(text)
        if not path.exists():
            looks_like_path = os.sep in text or text.endswith(".zip")
            if looks_like_path:
                raise FileNotFoundError(f"model file {text!r} does not exist")
            raise ValueError(f"unknown agent {text!r}; shipped agents are {list(AGENT_NAMES)}, or give a model path")
        if path.is_dir():
            raise ValueError(f"{text!r} is a directory; give the model's .zip file (e.g. {text}/best_model.zip)")
        name = path.stem
    model = load_sb3_model(path)
    shape = getattr(model.observation_space, "shape", None)
    if shape != (N_FEATURES,):
        raise ValueError(
            f"{path}: the model observes shape {shape}, not the {N_FEATURES} features of agents.features; "
            "it was not trained by agents.train"
        )
    return AgentPolicy(model, name, path)


def plot_learning_curves(out_path: str | os.PathLike[str], models_dir: str | os.PathLike[str] | None = None) -> Path:
    """Figure of evaluation success rate vs env steps for every shipped model; saved atomically."""
    from agents.plots import plot_learning_curves as _plot

    return _plot(out_path, MODELS_DIR if models_dir is None else Path(models_dir))
