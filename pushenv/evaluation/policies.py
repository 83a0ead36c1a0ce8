"""What the evaluator knows of a policy: the ``predict`` seam, a picklable spec, a builder.

A *policy* is anything with stable-baselines3's ``predict(observation, state, episode_start,
deterministic) -> (actions, state)`` on batched raw observations (N, 10), exactly as
``stable_baselines3.common.evaluation.evaluate_policy`` drives it: a planner, an SB3 model, a
baseline. The evaluator never looks inside one, and knows no names but its own baseline
(``"straight"``): the registry of every policy name (planners, agents) sits in the layer above,
``scripts.policies``, and is handed to the runner as a *builder*.

``PolicyRequest`` (name + keyword arguments) is what travels to worker processes; each worker
calls the builder once per (spec, scenario, noise) and reuses the policy for its episodes.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from pushenv.motions import STRAIGHT
from pushenv.observation import decode
from pushenv.scenarios import NoiseConfig

__all__ = [
    "BUILTIN_POLICIES",
    "Policy",
    "PolicyBuilder",
    "PolicyRequest",
    "StraightPolicy",
    "build_builtin",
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


class StraightPolicy:
    """Baseline: always motion 6 (straight ahead, 10 mm per step), whatever it observes.

    A sanity floor: on ``paper`` it succeeds only where the object sits dead ahead (phi_0 = 0,
    the goal lies on the robot's heading), since pushing is unstable; elsewhere it fails.
    """

    batched = True  # predict takes a batch: the evaluator calls it once per step for all episodes

    def predict(
        self,
        observation: Any,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        n = decode(observation).robot_x.shape[0]
        if np.ndim(observation) == 1:
            return np.asarray(STRAIGHT, dtype=np.int64), state
        return np.full(n, STRAIGHT, dtype=np.int64), state


BUILTIN_POLICIES: dict[str, Callable[..., Policy]] = {"straight": StraightPolicy}


def build_builtin(spec: PolicyRequest, scenario: str, noise: NoiseConfig | None = None) -> Policy:
    """The builder that knows the built-in baselines only (the evaluator's default)."""
    if spec.name not in BUILTIN_POLICIES:
        raise ValueError(f"unknown policy {spec.name!r}: this builder knows {sorted(BUILTIN_POLICIES)}")
    try:
        return BUILTIN_POLICIES[spec.name](**dict(spec.kwargs))
    except TypeError as exc:
        raise ValueError(f"policy {spec.label!r}: bad keyword arguments ({exc})") from exc


def parse_policy(text: str) -> PolicyRequest:
    """``"name"`` or ``"name:key=value,key=value"`` (values parsed as int, float, bool or str)."""
    name, _, rest = text.partition(":")
    kwargs = []
    for item in filter(None, rest.split(",")):
        key, sep, raw = item.partition("=")
        if not sep or not key:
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
