"""planners: value iteration and the approach and push planners of the paper's §3, as policies.

API summary (everything vectorized over batches of states given as arrays; mm, rad, steps):

- ``make_policy(name, scenario="paper", **kwargs)`` -> an SB3-style policy with
  ``predict(obs, state=None, episode_start=None, deterministic=True)``. Names: ``"approach"``,
  ``"push"``, ``"approach-push"`` (plus those other modules register, e.g. ``planners.repush``).
  kwargs: ``scheme`` ("interp" | "snap"), ``act`` ("lookahead" | "cell"), ``push_grid``,
  ``approach_grid``, ``frame`` ("absolute" for the paper's fixed goal, "goal" for any goal;
  default by scenario), ``costs``, ``params``, ``cache_dir``, ``progress``. The paper's
  discretization is ``scheme="snap", act="cell"``; the default (our best) is
  ``scheme="interp", act="lookahead"``.
- ``load_planners(scenario="paper", scheme=..., ...)`` -> ``(ApproachPlanner, PushPlanner)``,
  solved and cached (memoized in-process).
- ``PushPlanner``: ``value(rx, ry, th, ox, oy, gx, gy)`` = V_push interpolated (robot assumed in
  push contact, phi = the object's bearing); ``q_values(...)`` (N, 20) one-step lookahead by
  ``step_bodies``; ``cell_action(...)``, ``lookahead_action(...)``, ``action(act, ...)``.
- ``ApproachPlanner``: the same methods for V_approach (object's frame, goal along +x; 0 in the
  target box around the pre-push pose), plus ``at_target(...)``.
- ``register_policy(name, factory)``: add a planner name to ``make_policy``; the factory is called
  as ``factory(scenario=..., **kwargs)``.
- Lower levels: ``planners.grid`` (Grid, snapping, multilinear/Kuhn weights), ``planners.mdp``
  (problems and MDP builds, outcome classification), ``planners.value_iteration`` (solvers,
  (P, R) export, scipy baseline), ``planners.cache`` (disk cache).
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from pathlib import Path
from typing import Any

from planners.grid import Axis, Grid, table1_approach_grid, table1_push_grid
from planners.mdp import ApproachProblem, Costs, PushProblem, approach_grid, goal_push_grid
from planners.planner import ACT_MODES, ApproachPlanner, PushPlanner
from planners.policy import ApproachPolicy, ApproachPushPolicy, PlannerPolicy, PushPolicy
from pushenv.physics import PhysicsParams
from pushenv.scenarios import SCENARIOS

__all__ = [
    "ACT_MODES",
    "ApproachPlanner",
    "ApproachPolicy",
    "ApproachProblem",
    "ApproachPushPolicy",
    "Axis",
    "Costs",
    "Grid",
    "PlannerPolicy",
    "PushPlanner",
    "PushPolicy",
    "PushProblem",
    "approach_grid",
    "goal_push_grid",
    "load_planners",
    "make_policy",
    "policy_names",
    "register_policy",
    "table1_approach_grid",
    "table1_push_grid",
]

_PLUGINS = ("planners.repush",)  # modules that register more planner names when imported
_FACTORIES: dict[str, Callable[..., Any]] = {}
_MEMO: dict[tuple[Any, ...], Any] = {}


def register_policy(name: str, factory: Callable[..., Any]) -> None:
    """Make ``make_policy(name, scenario, **kwargs)`` call ``factory(scenario=scenario, **kwargs)``."""
    if not isinstance(name, str) or not name:
        raise ValueError(f"policy name must be a non-empty string, got {name!r}")
    _FACTORIES[name] = factory


def _load_plugins() -> None:
    for module in _PLUGINS:
        try:
            importlib.import_module(module)
        except ModuleNotFoundError as exc:
            if exc.name != module:
                raise


def policy_names() -> list[str]:
    """Every name ``make_policy`` accepts."""
    _load_plugins()
    return sorted(_FACTORIES)


def load_planners(
    scenario: str = "paper",
    scheme: str = "interp",
    push_grid: Grid | None = None,
    approach_grid: Grid | None = None,
    frame: str | None = None,
    costs: Costs | None = None,
    params: PhysicsParams | None = None,
    cache_dir: Path | None = None,
    progress: bool = True,
    interpolation: str = "kuhn",
) -> tuple[ApproachPlanner, PushPlanner]:
    """The solved (approach, push) planners for ``scenario`` (memoized; tables cached on disk).

    The push frame is "absolute" (the paper's goal, Table 1's grid in workspace coordinates) for
    the ``paper`` scenario and "goal" (goal-relative, folded) otherwise, unless ``frame`` says.
    """
    if scenario not in SCENARIOS:
        raise ValueError(f"unknown scenario {scenario!r}; choose one of {sorted(SCENARIOS)}")
    frame = frame or ("absolute" if scenario == "paper" else "goal")
    extra: dict[str, Any] = {}
    if costs is not None:
        extra["costs"] = costs
    if params is not None:
        extra["params"] = params
    if frame == "absolute":
        push_problem = PushProblem(grid=push_grid or table1_push_grid(), frame="absolute", **extra)
    else:
        push_problem = PushProblem(grid=push_grid or goal_push_grid(), frame="goal", **extra)
    approach_problem = ApproachProblem(grid=approach_grid or _default_approach_grid(), **extra)
    key = (repr(push_problem), repr(approach_problem), scheme, interpolation, str(cache_dir))
    if key not in _MEMO:
        approach = ApproachPlanner(approach_problem, scheme, interpolation, cache_dir=cache_dir, progress=progress)
        push = PushPlanner(push_problem, scheme, interpolation, cache_dir=cache_dir, progress=progress)
        _MEMO[key] = (approach, push)
    result: tuple[ApproachPlanner, PushPlanner] = _MEMO[key]
    return result


def _default_approach_grid() -> Grid:
    from planners.mdp import approach_grid as make

    return make()


def _split(kwargs: dict[str, Any]) -> tuple[str, dict[str, Any]]:
    act = kwargs.pop("act", "lookahead")
    if act not in ACT_MODES:
        raise ValueError(f"act must be one of {ACT_MODES}, got {act!r}")
    return act, kwargs


def _approach(scenario: str = "paper", **kwargs: Any) -> ApproachPolicy:
    act, kw = _split(kwargs)
    return ApproachPolicy(load_planners(scenario, **kw)[0], act)


def _push(scenario: str = "paper", **kwargs: Any) -> PushPolicy:
    act, kw = _split(kwargs)
    return PushPolicy(load_planners(scenario, **kw)[1], act)


def _approach_push(scenario: str = "paper", **kwargs: Any) -> ApproachPushPolicy:
    act, kw = _split(kwargs)
    approach, push = load_planners(scenario, **kw)
    return ApproachPushPolicy(approach, push, act)


register_policy("approach", _approach)
register_policy("push", _push)
register_policy("approach-push", _approach_push)


def make_policy(name: str, scenario: str = "paper", **kwargs: Any) -> Any:
    """A planner policy by name (see the module docstring); ValueError listing the names otherwise."""
    if name not in _FACTORIES:
        _load_plugins()
    if name not in _FACTORIES:
        raise ValueError(f"unknown planner {name!r}; choose one of {sorted(_FACTORIES)}")
    return _FACTORIES[name](scenario=scenario, **kwargs)
