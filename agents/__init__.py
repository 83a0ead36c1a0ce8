"""pushenv_agents (the agents/ folder): RL agents (PPO, DQN of stable-baselines3) and behaviour cloning
(``bc``: SB3's PPO policy fitted to a planner's demonstrations, ``pushenv_agents.bc``) with shipped models.

``load_agent(name_or_path, scenario)`` returns a policy (``pushenv.policies.BasePolicy``) that
takes the env's *raw* observation, exactly like a planner: for the shipped models the egocentric
feature transform (``pushenv_agents.features``) runs inside the SB3 policy; any SB3 PPO, A2C or
DQN file trained on the env's observation loads too. The ids ``ppo``, ``dqn``, ``bc``,
``<agent>@<seed>`` and ``<file>.zip`` are registered in ``pushenv.policies``
(``pushenv_agents.registration``). ``"ppo"``, ``"dqn"`` and ``"bc"`` (``AGENT_NAMES``, the one list
of agent names) name the models
``<algo>-<scenario>-seed<k>.zip``, one per training seed (``pushenv_agents.paths``: the
package's ``agents/models/``, then the user's model folder, or one ``models_dir`` given
instead): ``load_agent("ppo", "random", seed=3)``; without ``seed`` the lowest seed there is.
``available_seeds(algo, scenario)`` lists them. The ``noisy`` scenario has models of its own,
trained under noise. Training: ``pushenv-train --help``, a sweep of seeds
``pushenv-sweep`` and ``pushenv-ship-sweep``; BC ``pushenv-train-bc``
(docs/agents.md).

Importing this package loads neither torch nor stable-baselines3; loading a model does.
"""

from __future__ import annotations

import os
from pathlib import Path

from pushenv_agents.paths import (
    AGENT_NAMES,
    SHIPPED_MODELS_DIR,
    available_seeds,
    model_path,
    shipped_model_path,
    user_models_dir,
)
from pushenv_agents.policy import AgentPolicy, load_agent

__all__ = [
    "AGENT_NAMES",
    "SHIPPED_MODELS_DIR",
    "AgentPolicy",
    "available_seeds",
    "load_agent",
    "model_path",
    "shipped_model_path",
    "user_models_dir",
    "plot_learning_curves",
]


def plot_learning_curves(
    out_dir: str | os.PathLike[str], models_dir: str | os.PathLike[str] | None = None
) -> list[Path]:
    """One learning-curve figure per training scenario, ``out_dir/learning_curves_<scenario>.png``,
    from every model card in ``models_dir`` (default: the shipped models), the seeds' mean and its
    95 % bootstrap band (``pushenv_agents.plots``); saved atomically. Returns the files written."""
    from pushenv_agents.plots import plot_learning_curves as _plot

    return _plot(out_dir, SHIPPED_MODELS_DIR if models_dir is None else models_dir)
