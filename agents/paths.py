"""Where model files live, and which file an agent name means.

Two folders, searched in this order:

1. ``SHIPPED_MODELS_DIR`` (``agents/models/`` inside the package): the models of the comparison,
   installed with the package and never written to at run time;
2. ``user_models_dir()``: ``platformdirs.user_data_dir("pushenv")/models`` (on Linux
   ``$XDG_DATA_HOME/pushenv/models``, by default ``~/.local/share/pushenv/models``), where
   ``python -m scripts.train --ship-as NAME`` puts the models a user trains.

Shipped models come first, so a user model can never change what ``"ppo"`` or ``"dqn"`` means
while the shipped file is there; it fills in only for a shipped model that is missing.
"""

from __future__ import annotations

import re
from pathlib import Path

from agents.config import ALGOS

SHIPPED_MODELS_DIR = Path(__file__).resolve().parent / "models"
MODEL_NAME = re.compile(r"[a-z0-9][a-z0-9_.-]*")  # a model file's stem, as --ship-as takes it
MODEL_SCENARIO = {"paper": "paper", "random": "random", "noisy": "random"}  # scenario -> model's training scenario


def user_models_dir() -> Path:
    """The folder of the user's own models (created by ``--ship-as``, not here)."""
    import platformdirs

    return Path(platformdirs.user_data_dir("pushenv", appauthor=False)) / "models"


def model_dirs() -> list[Path]:
    """The folders searched for a model name, in order."""
    return [SHIPPED_MODELS_DIR, user_models_dir()]


def check_scenario(scenario: str) -> None:
    if scenario not in MODEL_SCENARIO:
        raise ValueError(f"unknown scenario {scenario!r}; choose one of {sorted(MODEL_SCENARIO)}")


def model_stem(algo: str, scenario: str) -> str:
    """The file stem of ``algo``'s model for ``scenario`` (``noisy`` -> the ``random`` model)."""
    if algo not in ALGOS:
        raise ValueError(f"unknown agent {algo!r}; shipped agents are {list(ALGOS)}, or give a model path")
    check_scenario(scenario)
    return f"{algo}-{MODEL_SCENARIO[scenario]}"


def shipped_model_path(algo: str, scenario: str = "paper") -> Path:
    """The package's file for ``algo`` on ``scenario`` (it may be missing)."""
    return SHIPPED_MODELS_DIR / f"{model_stem(algo, scenario)}.zip"


def find_model(stem: str) -> Path | None:
    """``<stem>.zip`` in the first folder of ``model_dirs()`` that holds it, or None."""
    for directory in model_dirs():
        path = directory / f"{stem}.zip"
        if path.is_file():
            return path
    return None


def model_path(algo: str, scenario: str = "paper") -> Path:
    """The file ``load_agent(algo, scenario)`` loads: the shipped one, else the user's; if neither
    exists, the shipped path (for messages)."""
    return find_model(model_stem(algo, scenario)) or shipped_model_path(algo, scenario)
