"""Every policy name of the project, in the one layer that knows both planners and agents.

Three sources of names, each asked through its own package's API (no probing):

- the evaluator's built-in baseline (``"straight"``: ``pushenv.evaluation.policies``);
- the planners (``planners.make_policy(name, scenario, **kwargs)``: ``"approach-push"``,
  ``"repush-best"``, ``"fixed-12.5"``, ...);
- the agents (``agents.load_agent(name_or_path, scenario)``: ``"ppo"``, ``"dqn"``, or the path
  of a model file).

``build_policy`` is the builder handed to ``pushenv.evaluation.evaluate``; ``check_policy_names``
names every bad policy before any work starts.
"""

from __future__ import annotations

import importlib.util
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import agents
import planners
from planners.repush import is_repush_policy_name
from pushenv.evaluation.policies import BUILTIN_POLICIES, Policy, PolicySpec, build_builtin
from pushenv.scenarios import NoiseConfig

__all__ = [
    "RL_EXTRA",
    "ProjectPolicies",
    "agent_names",
    "agents_installed",
    "available_policies",
    "build_policy",
    "check_policy_names",
    "missing_agent_model",
]

RL_EXTRA = 'pip install "pushenv[rl]"'  # what brings stable-baselines3 and torch


def _installed(module: str) -> bool:
    if module in sys.modules:  # imported already, or blocked (None)
        return sys.modules[module] is not None
    return importlib.util.find_spec(module) is not None


def agents_installed() -> bool:
    """Whether the agents' learning libraries (stable-baselines3, torch) are installed."""
    return all(_installed(module) for module in ("stable_baselines3", "torch"))


def _is_model_path(name: str) -> bool:
    return name.endswith(".zip") or "/" in name or Path(name).suffix != ""


def missing_agent_model(name: str, scenario: str) -> str | None:
    """Why shipped agent ``name`` cannot run on ``scenario`` (no learning libraries, no model), else None."""
    if not agents_installed():
        return f"the agents need stable-baselines3 and torch ({RL_EXTRA})"
    path = agents.model_path(name, scenario)
    if path.is_file():
        return None
    stem = agents.shipped_model_path(name, scenario).stem
    return (
        f"no {name} model for scenario {scenario!r} ({path}, nor in {agents.user_models_dir()}; train one with "
        f"`python -m scripts.train --algo {name} --ship-as {stem}`)"
    )


def agent_names(scenario: str | None = None) -> list[str]:
    """Shipped agents that can run now, on ``scenario`` (on any scenario if None)."""
    scenarios = [scenario] if scenario is not None else ["paper", "random", "noisy"]
    return [n for n in agents.AGENT_NAMES if any(missing_agent_model(n, s) is None for s in scenarios)]


def available_policies(scenario: str | None = None) -> list[str]:
    """Every policy name that would build now: built-ins, planners, shipped agents (for ``scenario``)."""
    return list(BUILTIN_POLICIES) + planners.policy_names() + agent_names(scenario)


def check_policy_names(names: list[str], scenarios: tuple[str, ...] = ()) -> None:
    """ValueError naming every unknown policy or missing model (for any of ``scenarios``), before any work."""
    problems = []
    for name in names:
        if name in BUILTIN_POLICIES or planners.is_policy_name(name):
            continue
        family = planners.policy_family(name)
        if family is not None:
            problems.append(f"{name!r}: not a valid name of the form {family}")
        elif name in agents.AGENT_NAMES:
            for scenario in scenarios or ("paper",):
                missing = missing_agent_model(name, scenario)
                if missing:
                    problems.append(f"{name!r}: {missing}")
        elif _is_model_path(name):
            if not Path(name).exists():
                problems.append(f"{name!r}: model file not found")
            elif not agents_installed():
                problems.append(f"{name!r}: loading a model needs stable-baselines3 and torch ({RL_EXTRA})")
        else:
            problems.append(f"{name!r}: unknown policy")
    if problems:
        more = "".join(f", and any {f}" for f in planners.policy_families())
        raise ValueError("bad policy name(s): " + "; ".join(problems) + f". Available: {available_policies()}{more}")


def build_policy(spec: PolicySpec, scenario: str, noise: NoiseConfig | None = None, progress: bool = True) -> Policy:
    """The policy object for ``spec`` on ``scenario`` (built-in, planner or agent).

    ``noise`` (None: the scenario's) is the world's noise where it differs from the scenario's
    (a noise-sweep protocol); it is handed to the re-push planners, of which the ``-best``
    variants model it (their particles are pushed under it). The agents and the other planners
    act the same under any noise. ``progress``: the planners' build bars.
    """
    if spec.name in BUILTIN_POLICIES:
        return build_builtin(spec, scenario, noise)
    kwargs = dict(spec.kwargs)
    if planners.is_policy_name(spec.name):
        if noise is not None and is_repush_policy_name(spec.name):
            kwargs.setdefault("noise", noise)
        if not progress:
            kwargs.setdefault("progress", False)
        try:
            policy: Policy = planners.make_policy(spec.name, scenario, **kwargs)
        except TypeError as exc:
            if not spec.kwargs:
                raise
            raise ValueError(f"policy {spec.label!r}: bad keyword arguments {sorted(kwargs)} ({exc})") from exc
        return policy
    family = planners.policy_family(spec.name)
    if family is not None:
        raise ValueError(f"policy {spec.name!r}: not a valid name of the form {family}")
    if spec.name in agents.AGENT_NAMES or _is_model_path(spec.name):
        if not agents_installed():
            raise ValueError(f"policy {spec.name!r}: the agents need stable-baselines3 and torch ({RL_EXTRA})")
        try:
            agent: Any = agents.load_agent(spec.name, scenario, **kwargs)
        except FileNotFoundError as exc:
            raise ValueError(f"policy {spec.name!r}: model not found ({exc})") from exc
        return agent
    raise ValueError(f"unknown policy {spec.name!r}; available: {available_policies()}")


@dataclass(frozen=True)
class ProjectPolicies:
    """The evaluator's builder for every name of the project (picklable, so workers get it).

    ``ProjectPolicies(progress=False)`` silences the planners' build bars too.
    """

    progress: bool = True

    def __call__(self, spec: PolicySpec, scenario: str, noise: NoiseConfig | None = None) -> Policy:
        return build_policy(spec, scenario, noise, self.progress)
