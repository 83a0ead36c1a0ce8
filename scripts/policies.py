"""Every policy name of the project, in the one layer that knows both planners and agents.

Three sources of names, each asked through its own package's API (no probing):

- the evaluator's built-in baseline (``"straight"``: ``pushenv.evaluation.policies``);
- the planners (``pushenv_planners.make_policy(name, scenario, **kwargs)``: ``"approach-push"``,
  ``"repush-best"``, ``"fixed-12.5"``, ...);
- the agents (``pushenv_agents.load_agent(name_or_path, scenario, seed=k)``: ``"ppo"``, ``"dqn"``,
  ``"ppo@3"`` (training seed 3), or the path of a model file).

``build_policy`` is the builder handed to ``pushenv.evaluation.evaluate``; ``check_policy_names``
names every bad policy before any work starts.
"""

from __future__ import annotations

import importlib.util
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pushenv_agents
import pushenv_agents.paths
import pushenv_planners
from pushenv.evaluation.policies import BUILTIN_POLICIES, Policy, PolicyRequest, build_builtin
from pushenv.scenarios import NoiseConfig
from pushenv_planners.repush import is_repush_policy_name

__all__ = [
    "RL_EXTRA",
    "ProjectPolicies",
    "agent_names",
    "agent_seed",
    "agent_seeds",
    "agents_installed",
    "available_policies",
    "build_policy",
    "check_policy_names",
    "expand_agents",
    "missing_agent_model",
    "refuse_repeats",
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


def agent_seed(name: str) -> tuple[str, int | None] | None:
    """``(algo, seed)`` for an agent's policy name: ``"ppo"`` -> ("ppo", None) (the lowest seed, or
    in the comparison every seed), ``"ppo@3"`` -> ("ppo", 3); None for a name of no agent.
    ValueError for ``<agent>@<not a seed>``."""
    if name in pushenv_agents.AGENT_NAMES:
        return name, None
    if name.endswith(".zip") or "/" in name:  # a model file
        return None
    algo, at, seed = name.partition("@")
    if not at or algo not in pushenv_agents.AGENT_NAMES:
        return None
    if not (seed.isascii() and seed.isdigit()) or (len(seed) > 1 and seed[0] == "0"):
        raise ValueError(f"policy {name!r}: not a valid name of the form {algo}@<seed> (a seed is an integer >= 0)")
    return algo, int(seed)


def missing_agent_model(name: str, scenario: str, models_dir: str | Path | None = None) -> str | None:
    """Why agent ``name`` (``ppo``, ``ppo@3``) cannot run on ``scenario`` (no learning libraries, no
    model for it or for that seed), else None."""
    parsed = agent_seed(name)
    if parsed is None:
        raise ValueError(f"{name!r} is no agent name: {list(pushenv_agents.AGENT_NAMES)}, optionally with @<seed>")
    algo, seed = parsed
    if not agents_installed():
        return f"the agents need stable-baselines3 and torch ({RL_EXTRA})"
    seeds = pushenv_agents.available_seeds(algo, scenario, models_dir)
    if seed is None and seeds:
        return None
    if seed is not None and seed in seeds:
        return None
    folders = ", ".join(map(str, pushenv_agents.paths.model_dirs(models_dir)))
    stem = pushenv_agents.paths.model_stem(algo, scenario, 0 if seed is None else seed)
    command = (
        f"`python -m scripts.train --algo {algo} --scenario {pushenv_agents.paths.MODEL_SCENARIO[scenario]} "
        f"--seed {0 if seed is None else seed} --ship-as {stem}`"
    )
    if seed is None:
        return f"no {algo} model for scenario {scenario!r} (no {stem}.zip nor other seed in {folders}; train {command})"
    return (
        f"no {algo} model of seed {seed} for scenario {scenario!r} ({stem}.zip is in none of {folders}); "
        f"available seeds: {seeds or 'none'}"
    )


def agent_seeds(name: str, scenario: str, models_dir: str | Path | None = None) -> list[int]:
    """The training seeds agent ``name`` (``ppo``, ``dqn``) has a model of for ``scenario``."""
    return pushenv_agents.available_seeds(name, scenario, models_dir) if agents_installed() else []


def expand_agents(
    specs: Sequence[PolicyRequest], scenario: str, models_dir: Path | None = None
) -> tuple[list[PolicyRequest], list[str]]:
    """``specs`` with each agent name (``ppo``, ``dqn``) replaced by one spec per training seed it
    has a model of for ``scenario`` (``ppo@0``, ``ppo@1``, ...), and the names so expanded."""
    out: list[PolicyRequest] = []
    expanded: list[str] = []
    for spec in specs:
        if spec.name in pushenv_agents.AGENT_NAMES:
            seeds = agent_seeds(spec.name, scenario, models_dir)
            out += [PolicyRequest(f"{spec.name}@{k}", spec.kwargs) for k in seeds]
            expanded.append(spec.name)
        else:
            out.append(spec)
    return out, expanded


def refuse_repeats(labels: list[str], when: str = "") -> None:
    """ValueError naming the policies that ``labels`` lists more than once (``when``: where)."""
    repeated = sorted({label for label in labels if labels.count(label) > 1})
    if repeated:
        raise ValueError(f"policy list repeats a policy{when}: {repeated} in {labels}; give each policy once")


def agent_names(scenario: str | None = None, models_dir: str | Path | None = None) -> list[str]:
    """Agents that can run now, on ``scenario`` (on any scenario if None): a model of some seed exists."""
    scenarios = [scenario] if scenario is not None else list(pushenv_agents.paths.MODEL_SCENARIO)
    return [
        n for n in pushenv_agents.AGENT_NAMES if any(missing_agent_model(n, s, models_dir) is None for s in scenarios)
    ]


def available_policies(
    scenario: str | None = None, models_dir: str | Path | None = None, seeds: bool = False
) -> list[str]:
    """Every policy name that would build now: built-ins, planners, agents (for ``scenario``).

    ``seeds``: also every agent's ``<agent>@<seed>`` names (on ``scenario``, or on any scenario)."""
    names = list(BUILTIN_POLICIES) + pushenv_planners.policy_names() + agent_names(scenario, models_dir)
    if seeds:
        scenarios = [scenario] if scenario is not None else list(pushenv_agents.paths.MODEL_SCENARIO)
        for algo in agent_names(scenario, models_dir):
            found = sorted({k for s in scenarios for k in agent_seeds(algo, s, models_dir)})
            names += [f"{algo}@{k}" for k in found]
    return names


def check_policy_names(names: list[str], scenarios: tuple[str, ...] = (), models_dir: str | Path | None = None) -> None:
    """ValueError naming every unknown policy or missing model (for any of ``scenarios``), before any work."""
    problems = []
    for name in names:
        if name in BUILTIN_POLICIES or pushenv_planners.is_policy_name(name):
            continue
        family = pushenv_planners.policy_family(name)
        try:
            agent = agent_seed(name)
        except ValueError as exc:
            problems.append(str(exc).removeprefix("policy "))
            continue
        if family is not None:
            problems.append(f"{name!r}: not a valid name of the form {family}")
        elif agent is not None:
            for scenario in scenarios or ("paper",):
                missing = missing_agent_model(name, scenario, models_dir)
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
        more = "".join(f", and any {f}" for f in pushenv_planners.policy_families())
        more += ", and <agent>@<seed> for an agent's training seed"
        available = available_policies(models_dir=models_dir, seeds=True)
        raise ValueError("bad policy name(s): " + "; ".join(problems) + f". Available: {available}{more}")


def build_policy(
    spec: PolicyRequest,
    scenario: str,
    noise: NoiseConfig | None = None,
    progress: bool = True,
    models_dir: str | Path | None = None,
) -> Policy:
    """The policy object for ``spec`` on ``scenario`` (built-in, planner or agent).

    ``noise`` (None: the scenario's) is the world's noise where it differs from the scenario's
    (a noise-sweep protocol); it is handed to the re-push planners, of which the ``-best``
    variants model it (their particles are pushed under it). The agents and the other planners
    act the same under any noise. ``progress``: the planners' build bars. An agent is ``ppo``
    (its lowest training seed), ``ppo@3`` (seed 3; ValueError naming the seeds there are if it
    is missing) or a model file; ``models_dir``: the one folder its models are taken from
    (None: the shipped folder, then the user's).
    """
    if spec.name in BUILTIN_POLICIES:
        return build_builtin(spec, scenario, noise)
    kwargs = dict(spec.kwargs)
    if pushenv_planners.is_policy_name(spec.name):
        if noise is not None and is_repush_policy_name(spec.name):
            kwargs.setdefault("noise", noise)
        if not progress:
            kwargs.setdefault("progress", False)
        try:
            policy: Policy = pushenv_planners.make_policy(spec.name, scenario, **kwargs)
        except TypeError as exc:
            if not spec.kwargs:
                raise
            raise ValueError(f"policy {spec.label!r}: bad keyword arguments {sorted(kwargs)} ({exc})") from exc
        return policy
    family = pushenv_planners.policy_family(spec.name)
    if family is not None:
        raise ValueError(f"policy {spec.name!r}: not a valid name of the form {family}")
    agent = agent_seed(spec.name)
    if agent is not None or _is_model_path(spec.name):
        if not agents_installed():
            raise ValueError(f"policy {spec.name!r}: the agents need stable-baselines3 and torch ({RL_EXTRA})")
        if agent is not None:
            algo, seed = agent
            missing = missing_agent_model(spec.name, scenario, models_dir)
            if missing:
                raise ValueError(f"policy {spec.name!r}: {missing}")
            agent_policy: Any = pushenv_agents.load_agent(algo, scenario, seed=seed, models_dir=models_dir, **kwargs)
            return agent_policy
        try:
            agent_policy = pushenv_agents.load_agent(spec.name, scenario, **kwargs)
        except FileNotFoundError as exc:
            raise ValueError(f"policy {spec.name!r}: model not found ({exc})") from exc
        return agent_policy
    raise ValueError(f"unknown policy {spec.name!r}; available: {available_policies()}")


@dataclass(frozen=True)
class ProjectPolicies:
    """The evaluator's builder for every name of the project (picklable, so workers get it).

    ``ProjectPolicies(progress=False)`` silences the planners' build bars too;
    ``ProjectPolicies(models_dir=DIR)`` takes the agents' models from ``DIR`` alone
    (``scripts.compare --agent-models DIR``).
    """

    progress: bool = True
    models_dir: Path | None = None

    def __call__(self, spec: PolicyRequest, scenario: str, noise: NoiseConfig | None = None) -> Policy:
        return build_policy(spec, scenario, noise, self.progress, self.models_dir)
