"""``load_agent``: a model file, or an agent's name and training seed, as a policy on the raw observation."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from pushenv.observation import DecodedState
from pushenv.policies import BasePolicy
from pushenv_agents.paths import (
    AGENT_NAMES,
    MODEL_NAME,
    ModelsDir,
    available_seeds,
    check_scenario,
    check_seed,
    find_model,
    model_dirs,
    model_path,
    train_command,
)


class AgentPolicy(BasePolicy):
    """An SB3 model behind the ``predict`` of every pushenv policy (``pushenv.policies.BasePolicy``).

    The observation is decoded (the same ValueError as every policy's for a malformed one)
    before the network sees the rows as they were given, in one forward pass for the batch.
    ``deterministic`` is handed to the model; ``state`` and ``episode_start`` too (SB3's
    recurrent policies use them; the shipped agents are memoryless and pass ``state`` through).
    """


    def __init__(self, model: Any, name: str, path: Path) -> None:
        self.model = model
        self.name = name
        self.path = path

    def __repr__(self) -> str:
        return f"AgentPolicy({self.name!r}, path={str(self.path)!r})"

    def _predict(
        self, decoded: DecodedState, observation: np.ndarray, state: Any, episode_start: Any, deterministic: bool
    ) -> tuple[np.ndarray, Any]:
        if observation.shape[0] == 0:  # SB3 cannot predict an empty batch
            return np.empty(0, dtype=np.int64), state
        actions, new_state = self.model.predict(
            observation, state=state, episode_start=episode_start, deterministic=deterministic
        )
        return np.asarray(actions, dtype=np.int64), state if new_state is None else new_state


def _resolve(
    name_or_path: str | os.PathLike[str], scenario: str, seed: int | None, models_dir: ModelsDir
) -> tuple[str, Path]:
    """(policy name, model file) for ``load_agent``'s argument; the errors it documents."""
    if not isinstance(name_or_path, (str, os.PathLike)):
        raise TypeError(f"load_agent needs an agent name or a model path (str), got {type(name_or_path).__name__}")
    text = os.fspath(name_or_path)
    if not isinstance(text, str) or not text:
        raise ValueError(f"load_agent needs an agent name {list(AGENT_NAMES)} or a model path, got {name_or_path!r}")
    if text in AGENT_NAMES:
        seeds = available_seeds(text, scenario, models_dir)
        if seed is None and seeds:
            seed = seeds[0]
        path = model_path(text, scenario, seed, models_dir)
        if not path.is_file():
            which = "" if seed is None else f" seed {seed}"
            have = f"available seeds: {seeds}" if seeds else "no seed of it is there"
            raise FileNotFoundError(
                f"the {text} model{which} for scenario {scenario!r} is missing (looked for {path.name} in "
                f"{', '.join(map(str, model_dirs(models_dir)))}; {have}); train it with "
                f"{train_command(text, scenario, 0 if seed is None else seed)}"
            )
        return text if seed is None else f"{text}@{seed}", path
    if seed is not None:
        raise ValueError(f"seed={seed!r} applies to the agent names {list(AGENT_NAMES)} only, not to {text!r}")
    path = Path(text)
    if path.is_dir():
        raise ValueError(f"{text!r} is a directory; give the model's .zip file (e.g. {text}/best_model.zip)")
    if path.exists():
        return path.stem, path
    if MODEL_NAME.fullmatch(text) and not text.endswith(".zip"):
        found = find_model(text, models_dir)
        if found is not None:
            return text, found
        raise ValueError(
            f"unknown agent {text!r}: not {list(AGENT_NAMES)} and no model {text}.zip in "
            f"{', '.join(map(str, model_dirs(models_dir)))}; or give a model path"
        )
    raise FileNotFoundError(f"model file {text!r} does not exist")


def load_agent(
    name_or_path: str | os.PathLike[str],
    scenario: str = "paper",
    seed: int | None = None,
    models_dir: ModelsDir = None,
) -> AgentPolicy:
    """A policy from a shipped agent name (``"ppo"``, ``"dqn"``), a model name, or a model file:
    the project's own models, or any SB3 PPO, A2C or DQN trained on the env's observation
    (``pushenv_agents.loading``; docs/agents.md, model files).

    ``"ppo"``/``"dqn"`` mean ``<algo>-<scenario>-seed<seed>.zip`` (``pushenv_agents.paths``; ``seed``
    None: the lowest training seed there is); any other simple name (``"ppo-mine"``) is a file
    stem; both are searched in ``pushenv_agents.paths``' folders (shipped first, then the user's), or in
    ``models_dir`` alone if given. ``seed`` is for the agent names only. Nothing in the file is
    unpickled (``pushenv_agents.loading``). ValueError for an unknown name, scenario or seed, or a model
    that does not fit the env, FileNotFoundError for a missing file (for a missing seed: naming
    the seeds there are), ``pushenv.io.CorruptFileError`` for a damaged or unsafe one; every
    message names the file.
    """
    from pushenv_agents.loading import load_model

    check_scenario(scenario)
    if seed is not None:
        check_seed(seed)
    name, path = _resolve(name_or_path, scenario, seed, models_dir)
    return AgentPolicy(load_model(path, optimizer=False), name, path)  # a policy only predicts
