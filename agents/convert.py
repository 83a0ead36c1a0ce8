"""Rewrite a model file's ``data`` for the current env and policy classes; nothing else changes.

    python -m pushenv_agents.convert OLD.zip NEW.zip          # SB3's plain MLP policy on the 23 features
    python -m pushenv_agents.convert --resave MODEL.zip ...    # a model of pushenv_agents.extractor, in place

``convert``: a model trained on ``pushenv_agents.features`` outside the network (observation
space: the features' Box, policy: SB3's ``ActorCriticPolicy`` or ``DQNPolicy``) gets the policy of
``pushenv_agents.extractor`` and the env's observation space. As the extractor computes the same
features as before, the converted model acts exactly like the original.

``resave``: a model of ``pushenv_agents.extractor``'s policies, saved under the module's old
import name (``agents.extractor``) or on the env's former float64 observation space, gets the
policy class pickled by its installed name (``pushenv_agents.extractor``, so that plain
``PPO.load`` / ``DQN.load`` works from any working folder) and the env's observation space
(``pushenv.observation.observation_space()``, float32). The networks are unchanged; they now see
the float32 observation (``pushenv_agents.extractor``).

Either way only the ``data`` JSON is edited (its ``observation_space`` and ``policy_class``
entries; ``convert`` also empties the last observations, which no longer fit the space); the
weights, the optimizer state and every other member are copied byte for byte, and the target is
written atomically. The file is read as JSON (``pushenv_agents.loading``): nothing in it is
unpickled.

A model that already observes the env's observation needs no conversion: it loads as it is, and
``convert`` says so (exit code 2, as for any file it cannot convert or resave).
"""

from __future__ import annotations

import argparse
import json
import sys
import zipfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces

from pushenv.io import CorruptFileError, atomic_path
from pushenv.motions import N_MOTIONS
from pushenv.observation import observation_space
from pushenv_agents.features import feature_space
from pushenv_agents.loading import (
    ACTOR_CRITIC,
    FEATURE_POLICIES,
    PROJECT_POLICY_CLASSES,
    check_spaces,
    describe_saved_space,
    describe_space,
    global_reference,
    observes_env,
    observes_features,
    read_data,
)


class NothingToConvert(ValueError):
    """The model already observes the env's observation: load it as it is."""


def convert(source: str | Path, target: str | Path) -> Path:
    """Write the converted ``source`` to ``target`` (atomically); return ``target``.

    ``NothingToConvert`` (a ValueError) for a model that already observes the env; ValueError for
    one of other spaces, ``CorruptFileError`` for one whose policy is not SB3's MLP policy.
    """
    source, target = Path(source), Path(target)
    data = read_data(source)
    if observes_env(data):
        raise NothingToConvert(
            f"{source}: the model already observes the env's observation "
            f"({describe_saved_space(data.get('observation_space'))}); nothing to convert: load it as it is"
        )
    if not observes_features(data):
        raise ValueError(
            f"{source}: not a model on the 23 features of pushenv_agents.features: it observes "
            f"{describe_saved_space(data.get('observation_space'))}, not {describe_space(feature_space())} "
            "(nor the env's observation); nothing to convert"
        )
    check_spaces(source, data, feature_space(), spaces.Discrete(N_MOTIONS))
    family = FEATURE_POLICIES.get(global_reference(data.get("policy_class")) or ("", ""))
    if family is None:
        raise CorruptFileError(
            f"{source}: a model on the 23 features, but not of SB3's ActorCriticPolicy or DQNPolicy (MlpPolicy); "
            "nothing to convert"
        )
    data.update(_current_entries("ppo" if family == ACTOR_CRITIC else "dqn"))
    for key in ("_last_obs", "_last_original_obs"):
        if key in data:
            data[key] = None
    return _rewrite(source, target, data)


def resave(source: str | Path, target: str | Path | None = None) -> Path:
    """Write ``source``, a model of ``pushenv_agents.extractor``'s policies, with the policy class
    by its installed name and the env's float32 observation space to ``target`` (default: in
    place, atomically); return ``target``. CorruptFileError for a model of another policy;
    ValueError naming the file if it does not observe the env's observation (in float32 or in
    float64) or act in its actions."""
    source = Path(source)
    target = source if target is None else Path(target)
    data = read_data(source)
    family = PROJECT_POLICY_CLASSES.get(global_reference(data.get("policy_class")) or ("", ""))
    if family is None:
        raise CorruptFileError(
            f"{source}: not a model of pushenv_agents.extractor's policies; nothing to resave "
            "(a model of SB3's MLP policy on the features: convert it, python -m pushenv_agents.convert OLD NEW)"
        )
    try:  # the env's observation as it was (float64) or is
        check_spaces(source, data, observation_space(dtype=np.float64), spaces.Discrete(N_MOTIONS))
    except ValueError:
        check_spaces(source, data, observation_space(), spaces.Discrete(N_MOTIONS))
    data.update(_current_entries("ppo" if family == ACTOR_CRITIC else "dqn"))
    return _rewrite(source, target, data)


def _current_entries(algo: str) -> dict[str, Any]:
    """``data``'s ``observation_space`` and ``policy_class`` entries as SB3 writes them today."""
    from stable_baselines3.common.save_util import data_to_json

    from pushenv_agents.extractor import POLICIES

    entries: dict[str, Any] = json.loads(
        data_to_json({"observation_space": observation_space(), "policy_class": POLICIES[algo]})
    )
    return entries


def _rewrite(source: Path, target: Path, data: dict[str, Any]) -> Path:
    """``source`` with its ``data`` member replaced by ``data``, every other member copied, to
    ``target`` (atomically; ``target`` may be ``source``)."""
    with zipfile.ZipFile(source) as zin, atomic_path(target) as tmp, zipfile.ZipFile(tmp, "w") as zout:
        for item in zin.infolist():
            content = json.dumps(data, indent=4).encode() if item.filename == "data" else zin.read(item.filename)
            zout.writestr(item, content)
    return target


def main(argv: Sequence[str] | None = None) -> int:
    """The command; a file it cannot convert (or need not) is one line on stderr and exit code 2."""
    parser = argparse.ArgumentParser(prog="python -m pushenv_agents.convert", description=__doc__.split("\n")[0])
    parser.add_argument("--resave", action="store_true", help="resave each MODEL in place (see the module docstring)")
    parser.add_argument(
        "paths", type=Path, nargs="+", metavar="PATH", help="OLD.zip NEW.zip, or MODEL.zip ... with --resave"
    )
    args = parser.parse_args(argv)
    if not args.resave and len(args.paths) != 2:
        parser.error(f"convert takes OLD.zip NEW.zip, got {len(args.paths)} paths (resave with --resave MODEL ...)")
    try:
        if args.resave:
            for path in args.paths:
                print(f"resaved {resave(path)}")
        else:
            print(f"converted {args.paths[0]} -> {convert(args.paths[0], args.paths[1])}")
    except (ValueError, FileNotFoundError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:  # each file is written atomically: the done ones are whole, the others untouched
        print("interrupted: the files reported above are rewritten, the others left as they were", file=sys.stderr)
        return 130  # what a shell reports for a command ended by Ctrl-C
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
