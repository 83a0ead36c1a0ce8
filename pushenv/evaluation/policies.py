"""Policies by name: a picklable spec that each worker process turns into an SB3-style policy.

A *policy* is anything with stable-baselines3's ``predict(observation, state, episode_start,
deterministic) -> (actions, state)`` on batched observations (N, 10). Three sources of names:

- built-in baselines of this module (``"straight"``: always drive straight ahead);
- the planners (``planners.make_policy(name, scenario, **kwargs)``: "approach-push", "repush", ...);
- the agents (``agents.load_agent(name_or_path, scenario)``: "ppo", "dqn", or a path to a model).

``PolicySpec`` (name + keyword arguments) is what travels to worker processes; each worker
builds the policy once per (spec, scenario) and reuses it for its episodes.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pushenv.motions import STRAIGHT
from pushenv.observation import decode
from pushenv.scenarios import NoiseConfig

__all__ = [
    "PolicySpec",
    "StraightPolicy",
    "BUILTIN_POLICIES",
    "AGENT_NAMES",
    "planner_names",
    "agent_names",
    "available_policies",
    "check_policy_names",
    "build_policy",
    "parse_policy",
]


class StraightPolicy:
    """Baseline: always motion 6 (straight ahead, 10 mm per step), whatever it observes.

    A sanity floor: on ``paper`` it succeeds only where the object sits dead ahead (phi_0 = 0,
    the goal lies on the robot's heading), since pushing is unstable; elsewhere it fails.
    """

    def predict(
        self,
        observation: Any,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        n = decode(observation).robot_x.shape[0]
        return np.full(n, STRAIGHT, dtype=np.int64), state


BUILTIN_POLICIES: dict[str, Callable[..., Any]] = {"straight": StraightPolicy}
AGENT_NAMES = ("ppo", "dqn")


@dataclass(frozen=True)
class PolicySpec:
    """A policy by name and keyword arguments (a hashable, picklable factory)."""

    name: str
    kwargs: tuple[tuple[str, Any], ...] = ()

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"PolicySpec.name must be a non-empty string, got {self.name!r}")

    @property
    def label(self) -> str:
        """Name shown in tables: the name, with its keyword arguments if any."""
        if not self.kwargs:
            return self.name
        shown = [
            f"{k}={v}" if isinstance(v, (bool, int, float, str)) else f"{k}=<{type(v).__name__}>"
            for k, v in self.kwargs
        ]
        return self.name + "(" + ", ".join(shown) + ")"


def _optional_module(name: str) -> Any | None:
    try:
        return importlib.import_module(name)
    except ImportError:
        return None


def planner_names() -> list[str]:
    """Policy names that ``planners.make_policy`` knows (empty if the planners are absent)."""
    planners = _optional_module("planners")
    if planners is None:
        return []
    for attr in ("policy_names", "POLICY_NAMES", "available_policies"):
        value = getattr(planners, attr, None)
        if value is None:
            continue
        names = value() if callable(value) else value
        return [str(n) for n in names]
    return []


def _is_planner_name(name: str) -> bool:
    """A name ``planners.make_policy`` builds: listed, or of a family such as ``fixed-<deg>[-best]``."""
    planners = _optional_module("planners")
    check = getattr(planners, "is_policy_name", None)
    return bool(check(name)) if callable(check) else name in planner_names()


def _planner_family(name: str) -> str | None:
    """The planner family whose prefix ``name`` has (``fixed-``), valid or not: such a name is no model path."""
    planners = _optional_module("planners")
    family = getattr(planners, "policy_family", None)
    return family(name) if callable(family) else None


def _is_model_path(name: str) -> bool:
    return name.endswith(".zip") or "/" in name or Path(name).suffix != ""


def agent_names(scenario: str | None = None) -> list[str]:
    """Shipped agents ("ppo", "dqn") with a model for ``scenario`` (any scenario if None)."""
    agents = _optional_module("agents")
    if agents is None or not hasattr(agents, "load_agent"):
        return []
    scenarios = [scenario] if scenario is not None else ["paper", "random", "noisy"]
    return [n for n in AGENT_NAMES if any(_agent_model_exists(agents, n, s) for s in scenarios)]


def missing_agent_model(name: str, scenario: str) -> str | None:
    """Where the shipped model of agent ``name`` for ``scenario`` should be, if it is missing."""
    agents = _optional_module("agents")
    if agents is None or not hasattr(agents, "load_agent"):
        return "the agents package is not available"
    if _agent_model_exists(agents, name, scenario):
        return None
    finder = getattr(agents, "shipped_model_path", None)
    where = str(finder(name, scenario)) if callable(finder) else f"agents/models/{name}-{scenario}.zip"
    return f"no shipped {name} model for scenario {scenario!r} ({where}; train one with `python -m scripts.train`)"


def _agent_model_exists(agents: Any, name: str, scenario: str) -> bool:
    finder = getattr(agents, "shipped_model_path", None)
    if not callable(finder):
        return False
    try:
        return Path(finder(name, scenario)).exists()
    except (FileNotFoundError, ValueError, KeyError):
        return False


def available_policies(scenario: str | None = None) -> list[str]:
    """Every policy name that would build now: built-ins, planners, shipped agents (for ``scenario``)."""
    return list(BUILTIN_POLICIES) + planner_names() + agent_names(scenario)


def check_policy_names(names: list[str], scenarios: tuple[str, ...] = ()) -> None:
    """ValueError naming every unknown policy or missing model (for any of ``scenarios``), before any work."""
    problems = []
    for name in names:
        if name in BUILTIN_POLICIES or _is_planner_name(name):
            continue
        family = _planner_family(name)
        if family is not None:
            problems.append(f"{name!r}: not a valid name of the form {family}")
        elif name in AGENT_NAMES:
            for scenario in scenarios or ("paper",):
                missing = missing_agent_model(name, scenario)
                if missing:
                    problems.append(f"{name!r}: {missing}")
        elif _is_model_path(name):
            if not Path(name).exists():
                problems.append(f"{name!r}: model file not found")
            elif _optional_module("agents") is None:
                problems.append(f"{name!r}: loading a model needs the agents package")
        else:
            problems.append(f"{name!r}: unknown policy")
    if problems:
        planners = _optional_module("planners")
        families = list(getattr(planners, "policy_families", list)())
        more = "".join(f", and any {f}" for f in families)
        raise ValueError("bad policy name(s): " + "; ".join(problems) + f". Available: {available_policies()}{more}")


def parse_policy(text: str) -> PolicySpec:
    """``"name"`` or ``"name:key=value,key=value"`` (values parsed as int, float, bool or str)."""
    name, _, rest = text.partition(":")
    kwargs = []
    for item in filter(None, rest.split(",")):
        key, sep, raw = item.partition("=")
        if not sep or not key:
            raise ValueError(f"policy {text!r}: keyword arguments must look like key=value, got {item!r}")
        kwargs.append((key.strip(), _parse_value(raw.strip())))
    return PolicySpec(name.strip(), tuple(kwargs))


def _parse_value(raw: str) -> Any:
    lowered = raw.lower()
    if lowered in ("true", "false"):
        return lowered == "true"
    for convert in (int, float):
        try:
            return convert(raw)
        except ValueError:
            pass
    return raw


def build_policy(spec: PolicySpec, scenario: str, noise: NoiseConfig | None = None) -> Any:
    """The policy object for ``spec`` on ``scenario`` (built-in, planner or agent).

    ``noise`` (None: the scenario's) is the world's noise where it differs from the scenario's
    (a noise-sweep protocol); it is handed to the re-push planners, of which the ``-best``
    variants model it (their particles are pushed under it). The agents and the other planners
    act the same under any noise.
    """
    kwargs = dict(spec.kwargs)
    try:
        if spec.name in BUILTIN_POLICIES:
            return BUILTIN_POLICIES[spec.name](**kwargs)
        if _is_planner_name(spec.name):
            planners = importlib.import_module("planners")
            repush = _optional_module("planners.repush")
            if noise is not None and repush is not None and repush.is_repush_policy_name(spec.name):
                kwargs.setdefault("noise", noise)
            return planners.make_policy(spec.name, scenario, **kwargs)
    except TypeError as exc:
        if not kwargs:
            raise
        raise ValueError(f"policy {spec.label!r}: bad keyword arguments {sorted(kwargs)} ({exc})") from exc
    family = _planner_family(spec.name)
    if family is not None:
        raise ValueError(f"policy {spec.name!r}: not a valid name of the form {family}")
    agents = _optional_module("agents")
    if agents is not None and hasattr(agents, "load_agent") and (spec.name in AGENT_NAMES or _is_model_path(spec.name)):
        try:
            return agents.load_agent(spec.name, scenario, **kwargs)
        except FileNotFoundError as exc:
            raise ValueError(f"policy {spec.name!r}: model not found ({exc})") from exc
    raise ValueError(f"unknown policy {spec.name!r}; available: {available_policies()}")
