"""``--ship-as NAME``: a run's best model and its JSON card, copied into the user's model folder.

The folder is ``pushenv_agents.paths.user_models_dir()``, outside the installed package; ``load_agent``
searches it after the shipped models (``load_agent(NAME)``; or ``"ppo"``/``"dqn"`` of training
seed ``k`` for the name ``<algo>-<scenario>-seed<k>``, when the shipped file of that name is
missing). ``python -m scripts.ship_sweep`` ships a sweep's trials so, one per seed.
"""

from __future__ import annotations

import shutil
from pathlib import Path

from pushenv.io import atomic_path, atomic_write_json, load_json
from pushenv_agents.callbacks import score
from pushenv_agents.loading import global_reference, read_data
from pushenv_agents.paths import MODEL_NAME, user_models_dir

OBSERVATION = "the env's float32 observation (10,); the policy computes the 23 features of pushenv_agents.features"


def check_ship_name(name: str) -> None:
    """ValueError unless ``name`` is a simple lowercase file stem (no path), like 'ppo-paper-seed0'."""
    if not isinstance(name, str) or not MODEL_NAME.fullmatch(name):
        raise ValueError(
            f"--ship-as must be a simple lowercase name like 'ppo-paper-seed0' "
            f"(letters a-z, digits, '_', '.', '-'; no path), got {name!r}"
        )


def ship(out: Path, name: str, models_dir: Path | None = None, command: str | None = None) -> Path:
    """Copy ``out``'s best model to ``models_dir/name.zip`` (default: ``pushenv_agents.paths.user_models_dir()``,
    never the installed package) with its JSON card ``name.json``; return the zip. ``command``:
    the command the card names (default: the run's own, from its ``config.json``), e.g. the
    sweep that trained it."""
    check_ship_name(name)
    models_dir = user_models_dir() if models_dir is None else models_dir
    models_dir.mkdir(parents=True, exist_ok=True)
    card = load_json(out / "config.json")
    curve = load_json(out / "learning_curve.json")["points"] if (out / "learning_curve.json").exists() else []
    target = models_dir / f"{name}.zip"
    with atomic_path(target) as tmp:
        shutil.copyfile(out / "best_model.zip", tmp)
    best = max(curve, key=score) if curve else None
    policy = global_reference(read_data(target).get("policy_class"))
    atomic_write_json(
        models_dir / f"{name}.json",
        {
            "name": name,
            "algo": card["algo"],
            "scenario": card["scenario"],
            "policy": ".".join(policy) if policy else None,
            "observation": OBSERVATION,
            "command": card.get("command", "") if command is None else command,
            "training_wall_time_s": card.get("wall_time_s"),
            "selected_checkpoint": best,
            "resumed_by": card.get("resumed_by", []),
            "config": {k: v for k, v in card.items() if k not in ("command", "resumed_by", "wall_time_s")},
            "learning_curve": curve,
        },
    )
    return target
