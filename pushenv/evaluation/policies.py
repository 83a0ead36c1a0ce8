"""What the evaluator knows of a policy: the ``predict`` seam, a picklable request, a builder.

A *policy* is anything with stable-baselines3's ``predict(observation, state, episode_start,
deterministic) -> (actions, state)`` on batched raw observations (N, 10), exactly as
``stable_baselines3.common.evaluation.evaluate_policy`` drives it: a planner, an SB3 model, a
baseline, a user's factory. The evaluator never looks inside one; it names policies by
``PolicyRequest`` (an id of ``pushenv.policies`` and keyword arguments), which is what travels to
worker processes. Each worker builds a policy once per (request, scenario, noise) with a
*builder*: ``RegistryBuilder`` (the default) builds every id of the registry, handing a factory
the evaluation's context that its spec declares (the world's noise, progress bars, the agents'
model folder).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from pushenv import policies
from pushenv.policies import StraightPolicy
from pushenv.scenarios import NoiseConfig

__all__ = [
    "Policy",
    "PolicyBuilder",
    "PolicyRequest",
    "RegistryBuilder",
    "StraightPolicy",
    "parse_policy",
]


class Policy(Protocol):
    """SB3's ``PolicyPredictor``: batched observations in, batched actions out."""

    def predict(
        self, observation: Any, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> tuple[np.ndarray, Any]: ...


@dataclass(frozen=True)
class PolicyRequest:
    """A policy by name and keyword arguments (a hashable, picklable factory)."""

    name: str
    kwargs: tuple[tuple[str, Any], ...] = ()

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"PolicyRequest.name must be a non-empty string, got {self.name!r}")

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


PolicyBuilder = Callable[[PolicyRequest, str, "NoiseConfig | None"], Policy]
"""``build(spec, scenario, noise)`` -> a policy; a module-level function, so that it pickles.

``noise`` (None: the scenario's) is the world's noise where a protocol changes it, for the
policies that model it."""


@dataclass(frozen=True)
class RegistryBuilder:
    """The evaluator's builder of every id in ``pushenv.policies`` (picklable, so workers get it).

    ``progress``: the planners' build bars; ``models_dir``: the one folder the agents' models
    are taken from (None: the shipped folder, then the user's). The world's ``noise`` (when a
    protocol changes it), ``progress`` and ``models_dir`` reach the factories whose spec declares
    them (``PolicySpec.context``).
    """

    progress: bool = True
    models_dir: Path | None = None
    # Resolved here, so that workers need not know them; not part of the builder's identity (a
    # process's registry gives the same specs), so that its built policies are found again
    # (``runner.get_policy``) whether or not they were resolved.
    specs: tuple[policies.PolicySpec, ...] = field(default=(), compare=False)

    def resolving(self, requests: Iterable[PolicyRequest]) -> RegistryBuilder:
        """This builder with the specs of ``requests`` resolved now, in this process: a worker
        process then builds them even if they were registered at run time here (not by a plugin)."""
        resolved = {request.name: policies.spec(request.name) for request in requests}
        return replace(self, specs=tuple(resolved.values()))

    def __call__(self, request: PolicyRequest, scenario: str, noise: NoiseConfig | None = None) -> Policy:
        spec = next((s for s in self.specs if s.id == request.name), None) or policies.spec(request.name)
        kwargs = dict(request.kwargs)
        offered = {"noise": noise, "models_dir": self.models_dir, "progress": None if self.progress else False}
        for key, value in offered.items():  # None: the factory's default
            if key in spec.context and value is not None:
                kwargs.setdefault(key, value)
        policy: Policy = spec.make(scenario, **kwargs)
        return policy


def parse_policy(text: str) -> PolicyRequest:
    """``"id"`` or ``"id:key=value,key=value"`` (values parsed as int, float, bool or str).

    ``id`` is a registered id, a model file (``.zip``) or ``module:attr`` (a factory of one's own,
    ``mymod:make``; ``mymod:make:hidden=64`` gives it keyword arguments): what follows the last
    ``:`` is keyword arguments only if it holds ``=``."""
    name, sep, rest = text.rpartition(":")
    if not sep or "=" not in rest:
        name, rest = text, ""
    kwargs = []
    for item in filter(None, rest.split(",")):
        key, sep, raw = item.partition("=")
        if not sep or not key.strip():
            raise ValueError(f"policy {text!r}: keyword arguments must look like key=value, got {item!r}")
        kwargs.append((key.strip(), _parse_value(raw.strip())))
    return PolicyRequest(name.strip(), tuple(kwargs))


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
