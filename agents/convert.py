"""Convert a model of SB3's plain MLP policy on the 23 features into one on the env's observation.

    python -m pushenv_agents.convert OLD.zip NEW.zip

A model trained on ``pushenv_agents.features`` outside the network (observation space: the features'
Box, policy: SB3's ``ActorCriticPolicy`` or ``DQNPolicy``) gets the policy of
``pushenv_agents.extractor`` and the env's observation space; nothing else changes. Only the ``data``
JSON is edited (its ``observation_space`` and ``policy_class`` entries, and the last
observations, which no longer fit the space, are emptied); the weights, the optimizer state
and every other member are copied byte for byte. As the extractor computes the same features
as before, the converted model acts exactly like the original. The file is read as JSON
(``pushenv_agents.loading``): nothing in it is unpickled.

A model that already observes the env's observation needs no conversion: it loads as it is, and
the command says so (exit code 2, as for any file it cannot convert).
"""

from __future__ import annotations

import argparse
import json
import sys
import zipfile
from collections.abc import Sequence
from pathlib import Path

from gymnasium import spaces

from pushenv.io import CorruptFileError, atomic_path
from pushenv.motions import N_MOTIONS
from pushenv.observation import observation_space
from pushenv_agents.features import feature_space
from pushenv_agents.loading import (
    ACTOR_CRITIC,
    FEATURE_POLICIES,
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
    from stable_baselines3.common.save_util import data_to_json

    from pushenv_agents.extractor import POLICIES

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
    policy = POLICIES["ppo" if family == ACTOR_CRITIC else "dqn"]
    data.update(json.loads(data_to_json({"observation_space": observation_space(), "policy_class": policy})))
    for key in ("_last_obs", "_last_original_obs"):
        if key in data:
            data[key] = None
    with zipfile.ZipFile(source) as zin, atomic_path(target) as tmp, zipfile.ZipFile(tmp, "w") as zout:
        for item in zin.infolist():
            content = json.dumps(data, indent=4).encode() if item.filename == "data" else zin.read(item.filename)
            zout.writestr(item, content)
    return target


def main(argv: Sequence[str] | None = None) -> int:
    """The command; a file it cannot convert (or need not) is one line on stderr and exit code 2."""
    parser = argparse.ArgumentParser(prog="python -m pushenv_agents.convert", description=__doc__.split("\n")[0])
    parser.add_argument("source", type=Path)
    parser.add_argument("target", type=Path)
    args = parser.parse_args(argv)
    try:
        target = convert(args.source, args.target)
    except (ValueError, FileNotFoundError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"converted {args.source} -> {target}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
