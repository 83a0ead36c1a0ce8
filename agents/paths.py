"""Where model files live, and which file an agent name (and training seed) means.

Every training seed of an agent is a file of its own: ``<algo>-<scenario>-seed<k>.zip`` with
its JSON card ``<algo>-<scenario>-seed<k>.json`` beside it (``pushenv_agents.ship.ship`` writes both),
for the training scenario ``MODEL_SCENARIO[scenario]`` of the scenario asked for.

Two folders, searched in this order:

1. ``SHIPPED_MODELS_DIR`` (``agents/models/`` inside the package): the models of the comparison,
   installed with the package and never written to at run time;
2. ``user_models_dir()``: ``platformdirs.user_data_dir("pushenv")/models`` (on Linux
   ``$XDG_DATA_HOME/pushenv/models``, by default ``~/.local/share/pushenv/models``), where
   ``python -m scripts.train --ship-as NAME`` and ``python -m scripts.ship_sweep`` put the
   models a user trains.

Shipped models come first, so a user model can never change what ``"ppo"`` seed ``k`` means
while the shipped file is there; it fills in only for a shipped seed that is missing. Every
function taking ``models_dir`` searches that one folder instead of both (a test, or a user's
own set of models: ``scripts.compare --agent-models DIR``).
"""

from __future__ import annotations

import os
import re
from pathlib import Path

from pushenv_agents.config import ALGOS

AGENT_NAMES = (*ALGOS, "bc")  # the shipped agents: the RL algorithms and behaviour cloning (pushenv_agents.bc)
SHIPPED_MODELS_DIR = Path(__file__).resolve().parent / "models"
MODEL_NAME = re.compile(r"[a-z0-9][a-z0-9_.-]*")  # a model file's stem, as --ship-as takes it
MAX_MODEL_BYTES = 2**31  # a model zip the project copies or hashes (the shipped ones: about 0.5 MB)
MODEL_SCENARIO = {"paper": "paper", "random": "random", "noisy": "noisy"}  # scenario -> model's training scenario
SEED_SUFFIX = re.compile(r"-seed(0|[1-9][0-9]*)")  # ``-seed<k>`` ending a model stem

ModelsDir = str | os.PathLike[str] | None


def user_models_dir() -> Path:
    """The folder of the user's own models (created by ``--ship-as``, not here)."""
    import platformdirs

    return Path(platformdirs.user_data_dir("pushenv", appauthor=False)) / "models"


def model_dirs(models_dir: ModelsDir = None) -> list[Path]:
    """The folders searched for a model name, in order: ``[models_dir]`` if given, else the
    shipped folder and the user's."""
    if models_dir is not None:
        return [Path(models_dir)]
    return [SHIPPED_MODELS_DIR, user_models_dir()]


def check_scenario(scenario: str) -> None:
    if scenario not in MODEL_SCENARIO:
        raise ValueError(f"unknown scenario {scenario!r}; choose one of {sorted(MODEL_SCENARIO)}")


def check_seed(seed: object) -> int:
    """``seed`` as a training seed (an int >= 0); ValueError naming it otherwise."""
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
    return seed


def _check_algo(algo: str) -> None:
    if algo not in AGENT_NAMES:
        raise ValueError(f"unknown agent {algo!r}; shipped agents are {list(AGENT_NAMES)}, or give a model path")


def model_prefix(algo: str, scenario: str) -> str:
    """``<algo>-<training scenario>``: the stems of ``algo``'s models for ``scenario`` start with it."""
    _check_algo(algo)
    check_scenario(scenario)
    return f"{algo}-{MODEL_SCENARIO[scenario]}"


def model_stem(algo: str, scenario: str, seed: int) -> str:
    """The file stem of ``algo``'s model for ``scenario`` trained with ``seed``: ``ppo-paper-seed3``."""
    return f"{model_prefix(algo, scenario)}-seed{check_seed(seed)}"


def train_command(algo: str, scenario: str, seed: int) -> str:
    """The command that trains and ships ``algo``'s model of ``seed`` for ``scenario`` into the user's folder."""
    stem = model_stem(algo, scenario, seed)
    if algo == "bc":
        return f"pushenv-train-bc --scenario {MODEL_SCENARIO[scenario]} --seeds {seed}"
    return f"pushenv-train --algo {algo} --scenario {MODEL_SCENARIO[scenario]} --seed {seed} --ship-as {stem}"


def available_seeds(algo: str, scenario: str, models_dir: ModelsDir = None) -> list[int]:
    """The training seeds of ``algo`` on ``scenario`` that have a model file in any folder of
    ``model_dirs(models_dir)``, ascending."""
    prefix = model_prefix(algo, scenario)
    seeds: set[int] = set()
    for directory in model_dirs(models_dir):
        if not directory.is_dir():
            continue
        for path in directory.glob(f"{prefix}-seed*.zip"):
            match = SEED_SUFFIX.fullmatch(path.stem[len(prefix) :])
            if match and path.is_file():
                seeds.add(int(match.group(1)))
    return sorted(seeds)


def shipped_model_path(algo: str, scenario: str = "paper", seed: int = 0) -> Path:
    """The package's file for ``algo`` on ``scenario`` with training seed ``seed`` (it may be missing)."""
    return SHIPPED_MODELS_DIR / f"{model_stem(algo, scenario, seed)}.zip"


def find_model(stem: str, models_dir: ModelsDir = None) -> Path | None:
    """``<stem>.zip`` in the first folder of ``model_dirs(models_dir)`` that holds it, or None."""
    for directory in model_dirs(models_dir):
        path = directory / f"{stem}.zip"
        if path.is_file():
            return path
    return None


def model_path(algo: str, scenario: str = "paper", seed: int | None = None, models_dir: ModelsDir = None) -> Path:
    """The file ``load_agent(algo, scenario, seed=seed, models_dir=models_dir)`` loads: seed
    ``seed`` (None: the lowest available), from the first folder of ``model_dirs(models_dir)``
    that holds it. If there is none, the path it would have in the first folder (for messages;
    seed 0 when ``seed`` is None)."""
    if seed is None:
        seeds = available_seeds(algo, scenario, models_dir)
        seed = seeds[0] if seeds else 0
    stem = model_stem(algo, scenario, seed)
    return find_model(stem, models_dir) or model_dirs(models_dir)[0] / f"{stem}.zip"
