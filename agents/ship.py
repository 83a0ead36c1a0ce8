"""``--ship-as NAME``: a run's best model and its JSON card, copied into the user's model folder.

The folder is ``pushenv_agents.paths.user_models_dir()``, outside the installed package; ``load_agent``
searches it after the shipped models (``load_agent(NAME)``; or ``"ppo"``/``"dqn"`` of training
seed ``k`` for the name ``<algo>-<scenario>-seed<k>``, when the shipped file of that name is
missing). ``python -m scripts.ship_sweep`` ships a sweep's trials so, one per seed.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

from pushenv.io import CorruptFileError, atomic_group, load_json, read_bounded
from pushenv_agents.callbacks import score
from pushenv_agents.loading import global_reference, load_model, read_data
from pushenv_agents.paths import MAX_MODEL_BYTES, MODEL_NAME, user_models_dir

OBSERVATION = "the env's float32 observation (10,); the policy computes the 23 features of pushenv_agents.features"


def check_ship_name(name: str) -> None:
    """ValueError unless ``name`` is a simple lowercase file stem (no path), like 'ppo-paper-seed0'."""
    if not isinstance(name, str) or not MODEL_NAME.fullmatch(name):
        raise ValueError(
            f"--ship-as must be a simple lowercase name like 'ppo-paper-seed0' "
            f"(letters a-z, digits, '_', '.', '-'; no path), got {name!r}"
        )


def _card(out: Path, name: str, command: str | None, policy: tuple[str, str] | None, digest: str) -> dict[str, Any]:
    """The JSON card of ``out``'s model; ValueError naming ``out`` if its training record is unreadable."""
    try:
        card = load_json(out / "config.json")
        curve = load_json(out / "learning_curve.json")["points"] if (out / "learning_curve.json").exists() else []
        if not isinstance(card, dict) or not isinstance(curve, list):
            raise TypeError("config.json is not an object or learning_curve.json has no list of points")
        best = max(curve, key=score) if curve else None
        document = {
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
            "model_sha256": digest,
        }
        text = json.dumps(document, indent=2, allow_nan=False) + "\n"
    except (OSError, CorruptFileError, KeyError, TypeError, ValueError) as exc:
        raise ValueError(
            f"{out}: its training record cannot make a model card ({str(exc)[:200]}); not shipped"
        ) from None
    return {"document": document, "text": text}


def stage_ship(
    stage: Callable[[str | os.PathLike[str], bytes], Path],
    out: Path,
    name: str,
    models_dir: Path,
    command: str | None = None,
) -> Path:
    """Stage ``out``'s best model as ``models_dir/name.zip`` and its card ``name.json`` in the
    ``pushenv.io.atomic_group`` of ``stage``, after checking both: the model must load as an
    agent (read once; the staged copy is what is checked) and the training record must make a
    card. ValueError naming ``out`` otherwise; nothing replaced until the group ends."""
    check_ship_name(name)
    source = out / "best_model.zip"
    if not source.is_file() or source.is_symlink():
        raise ValueError(f"{out}: no best_model.zip (a regular file) to ship; not shipped")
    raw = read_bounded(source, MAX_MODEL_BYTES, "model file")
    digest = hashlib.sha256(raw).hexdigest()
    target = models_dir / f"{name}.zip"
    staged = stage(target, raw)
    try:
        load_model(staged)  # every check of a model file a user gives, on the bytes that will ship
        policy = global_reference(read_data(staged).get("policy_class"))
    except (CorruptFileError, ValueError, FileNotFoundError) as exc:
        raise ValueError(
            f"{source}: not a model that loads ({str(exc).replace(str(staged), str(source))[:300]}); not shipped"
        ) from None
    card = _card(out, name, command, policy, digest)
    stage(models_dir / f"{name}.json", card["text"].encode("utf-8"))
    return target


def ship(out: Path, name: str, models_dir: Path | None = None, command: str | None = None) -> Path:
    """Copy ``out``'s best model to ``models_dir/name.zip`` (default: ``pushenv_agents.paths.user_models_dir()``,
    never the installed package) with its JSON card ``name.json``; return the zip. ``command``:
    the command the card names (default: the run's own, from its ``config.json``), e.g. the
    sweep that trained it. Both are checked before either replaces a file (``stage_ship``), then
    replaced together: a damaged model or a bad card leaves the old pair as it was."""
    models_dir = user_models_dir() if models_dir is None else models_dir
    with atomic_group() as stage:
        return stage_ship(stage, out, name, models_dir, command)
