"""The agents' policy ids, registered in ``pushenv.policies`` (the ``pushenv.policies`` entry point).

- ``ppo``, ``dqn``, ``bc``: the shipped models of that agent (``bc``: behaviour cloning,
  ``pushenv_agents.bc``) for the scenario asked for, lowest
  training seed (a comparison runs every seed there is: ``variants``);
- ``<agent>@<seed>``: one training seed, e.g. ``ppo@3``;
- ``<file>.zip``: a model file, e.g. ``runs/ppo/best_model.zip`` (any SB3 PPO, A2C or DQN on the
  env's observation, or one of ``pushenv_agents.train``'s; ``pushenv_agents.loading``).

Registering loads neither torch nor stable-baselines3; building an agent does. An agent that
cannot run (no learning libraries, no model for the scenario or seed) says why through ``missing``.
"""

from __future__ import annotations

import os
from pathlib import Path

from pushenv import policies
from pushenv_agents.config import RL_EXTRA
from pushenv_agents.paths import (
    AGENT_NAMES,
    MODEL_SCENARIO,
    ModelsDir,
    available_seeds,
    model_dirs,
    model_stem,
    train_command,
)

CONTEXT = ("models_dir",)
DESCRIBED = {"ppo": "PPO", "dqn": "DQN", "bc": "behaviour-cloning (BC)"}


def parse_agent(text: str) -> str:
    """An agent's name (``AGENT_NAMES``); ValueError otherwise."""
    if text not in AGENT_NAMES:
        raise ValueError(f"{text!r} is no agent; agents are {list(AGENT_NAMES)}")
    return text


def parse_seed(text: str) -> int:
    """A training seed as written in a name: an integer >= 0 without padding; ValueError otherwise."""
    if not (text.isascii() and text.isdigit()) or (len(text) > 1 and text[0] == "0"):
        raise ValueError(f"{text!r} is no training seed (an integer >= 0, no padding)")
    return int(text)


def parse_file(text: str) -> str:
    """The stem of a model file's path (``runs/a/best_model`` of ``runs/a/best_model.zip``)."""
    if not text:
        raise ValueError("a model file needs a name before .zip")
    return text


def installed() -> bool:
    """Whether the agents' learning libraries (stable-baselines3, torch) are installed."""
    import importlib.util
    import sys

    def found(module: str) -> bool:
        if module in sys.modules:  # imported already, or blocked (None)
            return sys.modules[module] is not None
        return importlib.util.find_spec(module) is not None

    return found("stable_baselines3") and found("torch")


def agent(scenario: str, agent: str, seed: int | None = None, models_dir: ModelsDir = None) -> object:
    """The agent's model for ``scenario`` and training ``seed`` (None: the lowest) as a policy."""
    from pushenv_agents.policy import load_agent

    return load_agent(agent, scenario, seed=seed, models_dir=models_dir)


def model_file(scenario: str, file: str, models_dir: ModelsDir = None) -> object:
    """The model file ``<file>.zip`` as a policy (``models_dir`` does not apply to a path)."""
    from pushenv_agents.policy import load_agent

    del models_dir
    return load_agent(f"{file}.zip", scenario)


def seeds(scenario: str, models_dir: ModelsDir = None, agent: str = "", seed: int | None = None) -> list[str]:
    """The ids a comparison runs for ``agent``: one per training seed with a model for ``scenario``."""
    if seed is not None:
        return [f"{agent}@{seed}"]
    return [f"{agent}@{k}" for k in (available_seeds(agent, scenario, models_dir) if installed() else [])]


def missing_model(scenario: str, models_dir: ModelsDir = None, agent: str = "", seed: int | None = None) -> str | None:
    """Why ``agent`` (seed ``seed``; None: any) cannot run on ``scenario``, else None."""
    if not installed():
        return f"the agents need stable-baselines3 and torch ({RL_EXTRA})"
    if scenario not in MODEL_SCENARIO:
        return f"no agent models for scenario {scenario!r}; scenarios: {sorted(MODEL_SCENARIO)}"
    have = available_seeds(agent, scenario, models_dir)
    if (seed is None and have) or seed in have:
        return None
    folders = ", ".join(map(str, model_dirs(models_dir)))
    stem = model_stem(agent, scenario, 0 if seed is None else seed)
    if seed is None:
        how = (
            train_command(agent, scenario, 0)
            if agent == "bc"
            else f"pushenv-train --algo {agent} --scenario {MODEL_SCENARIO[scenario]} --seed 0 --ship-as {stem}"
        )
        return f"no {agent} model for scenario {scenario!r} (no {stem}.zip nor other seed in {folders}; train it with {how})"  # noqa: E501
    return (
        f"no {agent} model of seed {seed} for scenario {scenario!r} ({stem}.zip is in none of {folders}); "
        f"available seeds: {have or 'none'}"
    )


def missing_file(scenario: str, models_dir: ModelsDir = None, file: str = "") -> str | None:
    """Why the model file ``<file>.zip`` cannot be loaded (missing, or no learning libraries), else None."""
    del scenario, models_dir
    path = Path(os.fspath(f"{file}.zip"))
    if not path.is_file():
        return f"model file {str(path)!r} not found" + (" (it is a directory)" if path.is_dir() else "")
    if not installed():
        return f"loading a model needs stable-baselines3 and torch ({RL_EXTRA})"
    return None


def register_policies() -> None:
    """Register the agents' ids (called once by ``pushenv.policies`` through the entry point)."""
    here = "pushenv_agents.registration"
    for name in AGENT_NAMES:
        policies.register(
            name,
            f"{here}:agent",
            context=CONTEXT,
            variants=f"{here}:seeds",
            missing=f"{here}:missing_model",
            description=f"the shipped {DESCRIBED.get(name, name.upper())} models (every training seed in a comparison)",
            agent=name,
        )
    policies.register(
        "<agent>@<seed>",
        f"{here}:agent",
        params={"agent": f"{here}:parse_agent", "seed": f"{here}:parse_seed"},
        context=CONTEXT,
        missing=f"{here}:missing_model",
        description=f"one training seed of an agent ({', '.join(AGENT_NAMES)}), e.g. ppo@3",
    )
    policies.register(
        "<file>.zip",
        f"{here}:model_file",
        params={"file": f"{here}:parse_file"},
        context=CONTEXT,
        missing=f"{here}:missing_file",
        description="an SB3 model file (PPO, A2C or DQN on the env's observation)",
    )
