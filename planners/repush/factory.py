"""Building a re-push policy: its planners, its config, its (cached) tables, its threshold rule."""

from __future__ import annotations

import hashlib
import math
from collections.abc import Callable
from typing import Any

import numpy as np

from pushenv.observation import decode
from pushenv.physics import PhysicsParams
from pushenv.scenarios import NoiseConfig
from pushenv_planners.cache import CODE_VERSION as PLANNERS_CODE_VERSION
from pushenv_planners.loading import make_planner_policy
from pushenv_planners.policy import ApproachPolicy, PushPolicy
from pushenv_planners.repush.config import RepushConfig, default_config
from pushenv_planners.repush.names import MAX_FIXED_DEG, fixed_degrees, planner_kwargs, rule_name
from pushenv_planners.repush.policy import RepushPolicy
from pushenv_planners.repush.rules import FixedThreshold, ValueThreshold
from pushenv_planners.repush.tables import CACHE_VERSION, build_tables, cached_tables
from pushenv_planners.repush.walls import WallAwareApproach
from pushenv_planners.workspace import WorkspaceApproachPolicy

__all__ = ["RULES", "make_repush_policy", "repush_policy"]

# Keywords of the planners that do not shape their tables (left out of the re-push cache key).
NOT_IN_KEY = ("cache_dir", "progress")


def _planner_of(policy: Any) -> Any:
    """The solved planner under one of our planner policies (None for any other policy)."""
    if isinstance(policy, (WallAwareApproach, WorkspaceApproachPolicy, ApproachPolicy)):
        return policy.approach
    if isinstance(policy, PushPolicy):
        return policy.push
    return None


def _planner_identity(planner_policy: Any) -> dict[str, Any]:
    """What a planner policy's solved table is: its problem, scheme, act and hashes of its values
    and stored policy (for the workspace approach: its planner's description)."""
    ident: dict[str, Any] = {"type": type(planner_policy).__name__}
    planner = _planner_of(planner_policy)
    if isinstance(planner_policy, WorkspaceApproachPolicy):
        # One table per target cell, each a function of this description (and the code version).
        ident["act"] = planner_policy.act
        ident["planner"] = planner_policy.approach.describe()
    elif planner is not None:
        ident["act"] = planner_policy.act
        ident["problem"] = planner.problem.describe()
        ident["scheme"] = planner.scheme
        ident["values_sha256"] = hashlib.sha256(np.ascontiguousarray(planner.values).tobytes()).hexdigest()
        # The particles are pushed by the policy, which equal values leave to the tie order.
        ident["policy_sha256"] = hashlib.sha256(np.ascontiguousarray(planner.policy).tobytes()).hexdigest()
    return ident


def _arrival_test(approach: Any) -> Callable[[np.ndarray], np.ndarray] | None:
    """The approach planner's own target test on observations (None for a policy without one)."""
    planner = _planner_of(approach)
    if planner is None:
        return None

    def arrived(observations: np.ndarray) -> np.ndarray:
        d = decode(observations)
        args = (d.robot_x, d.robot_y, d.robot_theta, d.object_x, d.object_y, d.goal_x, d.goal_y)
        return np.asarray(planner.at_target(*args), dtype=bool)

    return arrived


def _value_rule(
    approach: Any,
    push: Any,
    config: RepushConfig,
    params: PhysicsParams,
    scenario: str,
    kwargs: dict[str, Any],
    arrived: Callable[[np.ndarray], np.ndarray] | None,
) -> ValueThreshold:
    """Eq. 9's rule: its tables from the cache, or built, keyed by everything that shapes them."""
    key = {
        "version": CACHE_VERSION,
        "planners_code_version": PLANNERS_CODE_VERSION,
        "config": config.describe(),
        "params": params.as_dict(),
        "planner_kwargs": {k: repr(v) for k, v in sorted(kwargs.items()) if k not in NOT_IN_KEY},
        "scenario": scenario,
        "approach": _planner_identity(approach),
        "push": _planner_identity(push),
    }
    planner = _planner_of(approach)

    def build() -> Any:
        return build_tables(approach, push, config, params, arrived=arrived, approach_planner=planner)

    return ValueThreshold(cached_tables(key, build, kwargs.get("cache_dir")), config)


RULES = ("repush", "fixed", "push-only")  # eq. 9's threshold, a fixed phi_a, never
APPROACH_FRAMES = ("workspace", "object")  # the paper-frame approach of Table 1's grid, or the object's frame


def repush_policy(
    scenario: str = "paper",
    *,
    rule: str = "repush",
    best: bool = False,
    deg: float | None = None,
    approach_frame: str | None = None,
    make_planner: Callable[..., Any] | None = None,
    config: RepushConfig | None = None,
    noise: NoiseConfig | None = None,
    **planner_overrides: Any,
) -> RepushPolicy:
    """The re-push policy of threshold ``rule`` on ``scenario`` (what every re-push id registers).

    ``rule``: ``"repush"`` (eq. 9's threshold), ``"fixed"`` (the fixed threshold ``deg`` [deg],
    0 < deg <= ``MAX_FIXED_DEG``) or ``"push-only"`` (never re-push); ``best``: our planners'
    settings (``BEST_SETTINGS``: interpolated values, one-step lookahead, a wall-aware approach)
    instead of the paper's discretization (``PAPER_SETTINGS``). ``approach_frame``: ``"workspace"``
    (the paper's frame: the approach DP over (x, y, theta) of the workspace, walls included,
    ``pushenv_planners.workspace``; the default of the paper's discretization) or ``"object"``
    (the approach in the object's frame; the ``-object-frame`` ids, and always with ``best``).
    ``make_planner(kind, scenario, **kwargs)`` builds the approach (kind ``"approach"``, or
    ``"workspace-approach"``) and push planner policies
    (default: ``pushenv_planners.loading.make_planner_policy``); ``planner_overrides`` override the
    variant's planner settings (``scheme``, ``act``, grids, ``params``: see ``pushenv_planners``).
    ``noise``: the world's noise when it is not the scenario's (a noise sweep); the ``-best``
    variants push their particles under it. The eq. 9 tables are cached on disk, keyed by the
    re-push settings and by the planners' problems and solved values.
    """
    if rule not in RULES:
        raise ValueError(f"rule must be one of {RULES}, got {rule!r}")
    if (rule == "fixed") != (deg is not None):
        raise ValueError(f"a fixed threshold needs deg (and only it does): rule={rule!r}, deg={deg!r}")
    if deg is not None and not (isinstance(deg, (int, float)) and 0.0 < deg <= MAX_FIXED_DEG):
        raise ValueError(f"deg must be a threshold in (0, {MAX_FIXED_DEG:g}] degrees, got {deg!r}")
    if config is not None and noise is not None:
        raise ValueError("repush_policy: give the noise in config, or noise without config, not both")
    if noise is not None and not isinstance(noise, NoiseConfig):
        raise TypeError(f"repush_policy: noise must be a NoiseConfig or None, got {noise!r}")
    frame = approach_frame if approach_frame is not None else ("object" if best else "workspace")
    if frame not in APPROACH_FRAMES:
        raise ValueError(f"approach_frame must be one of {APPROACH_FRAMES}, got {approach_frame!r}")
    if best and frame != "object":
        raise ValueError("the -best planners approach in the object's frame (approach_frame='object')")
    suffix = "-best" if best else ("-object-frame" if frame == "object" else "")
    name = (f"fixed-{deg:g}" if rule == "fixed" else rule) + suffix
    make = make_planner_policy if make_planner is None else make_planner
    kwargs = planner_kwargs(best, planner_overrides)
    params = kwargs.get("params") or PhysicsParams()
    approach = make("workspace-approach" if frame == "workspace" else "approach", scenario, **kwargs)
    if best and isinstance(approach, ApproachPolicy) and approach.act == "lookahead":
        approach = WallAwareApproach(approach)
    push = make("push", scenario, **kwargs)
    push_problem = push.push.problem if isinstance(push, PushPolicy) else None
    config = config or default_config(best, push_problem, scenario, noise)
    arrived = _arrival_test(approach)
    threshold_rule: Any
    if rule == "repush":
        threshold_rule = _value_rule(approach, push, config, params, scenario, kwargs, arrived)
    elif rule == "push-only":
        threshold_rule = FixedThreshold(math.inf)
    else:
        assert deg is not None
        threshold_rule = FixedThreshold(math.radians(deg))
    return RepushPolicy(approach, push, threshold_rule, config.backoff_steps, name, arrived=arrived, params=params)


def make_repush_policy(
    name: str, scenario: str = "paper", make_planner: Callable[..., Any] | None = None, **kwargs: Any
) -> RepushPolicy:
    """The re-push policy called ``name`` (``REPUSH_POLICY_NAMES``, or ``fixed-<deg>[-object-frame|-best]``):
    ``repush_policy`` with the settings the name stands for (``repush_policy``'s keywords)."""
    rule, variant = rule_name(name)
    settings: dict[str, Any] = {
        "best": variant == "best",
        "approach_frame": "workspace" if variant == "paper" else "object",
        "make_planner": make_planner,
    }
    if rule in ("repush", "push-only"):
        return repush_policy(scenario, rule=rule, **settings, **kwargs)
    return repush_policy(scenario, rule="fixed", deg=fixed_degrees(rule.removeprefix("fixed-")), **settings, **kwargs)
