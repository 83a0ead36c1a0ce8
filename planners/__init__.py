"""planners: value iteration and the approach and push planners of the paper's §3, as policies.

API summary (everything vectorized over batches of states given as arrays; mm, rad, steps):

- ``make_policy(name, scenario="paper", **kwargs)`` -> an SB3-style policy with
  ``predict(obs, state=None, episode_start=None, deterministic=True)``. Names: ``"approach"``,
  ``"push"``, ``"approach-push"`` (plus those other modules register, e.g. ``planners.repush``,
  whose ``fixed-<deg>[-best]`` family ``is_policy_name`` also knows).
  kwargs: ``scheme`` ("interp" | "snap"), ``act`` ("lookahead" | "cell"), ``push_grid``,
  ``approach_grid``, ``frame`` ("absolute" for the paper's fixed goal, "goal" for any goal;
  default by scenario), ``costs``, ``params``, ``cache_dir``, ``progress``. The paper's
  discretization is ``scheme="snap", act="cell"``; the default (our best) is
  ``scheme="interp", act="lookahead"``.
- ``load_planners(scenario="paper", scheme=..., ...)`` -> ``(ApproachPlanner, PushPlanner)``,
  solved and cached (memoized in-process); ``load_push_planner`` / ``load_approach_planner``
  solve one of them only.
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
    "load_approach_planner",
    "load_planners",
    "load_push_planner",
    "make_policy",
    "policy_families",
    "policy_family",
    "policy_names",
    "is_policy_name",
    "register_policy",
    "register_policy_family",
    "table1_approach_grid",
    "table1_push_grid",
]

_PLUGINS = ("planners.repush",)  # modules that register more planner names when imported
_FACTORIES: dict[str, Callable[..., Any]] = {}
_FAMILIES: dict[str, tuple[str, Callable[[str], bool], Callable[..., Any]]] = {}  # prefix -> family
_MEMO: dict[tuple[Any, ...], Any] = {}


def register_policy(name: str, factory: Callable[..., Any]) -> None:
    """Make ``make_policy(name, scenario, **kwargs)`` call ``factory(scenario=scenario, **kwargs)``."""
    if not isinstance(name, str) or not name:
        raise ValueError(f"policy name must be a non-empty string, got {name!r}")
    _FACTORIES[name] = factory


def register_policy_family(
    prefix: str, describe: str, matches: Callable[[str], bool], factory: Callable[..., Any]
) -> None:
    """Names a list cannot hold (``planners.repush``'s ``fixed-<deg>[-best]``).

    ``make_policy(name, ...)`` calls ``factory(name, scenario=scenario, **kwargs)`` for a name
    that ``matches(name)``. Names starting with ``prefix`` belong to the family: one that does
    not match gets the family's ``describe`` (how its names look) in the error.
    """
    _FAMILIES[prefix] = (describe, matches, factory)


def policy_families() -> list[str]:
    """How the registered families' names look (e.g. ``"fixed-<deg>[-best]"``)."""
    _load_plugins()
    return [describe for describe, _, _ in _FAMILIES.values()]


def policy_family(name: str) -> str | None:
    """The ``describe`` of the family whose prefix ``name`` has (valid name or not), else None."""
    _load_plugins()
    return next((family[0] for prefix, family in _FAMILIES.items() if name.startswith(prefix)), None)


def is_policy_name(name: str) -> bool:
    """Whether ``make_policy`` knows ``name`` (a listed name or one of a registered family)."""
    _load_plugins()
    return name in _FACTORIES or any(matches(name) for _, matches, _ in _FAMILIES.values())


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


def _problems(
    scenario: str,
    push_grid: Grid | None = None,
    approach_grid: Grid | None = None,
    frame: str | None = None,
    costs: Costs | None = None,
    params: PhysicsParams | None = None,
) -> tuple[ApproachProblem, PushProblem]:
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
    return ApproachProblem(grid=approach_grid or _default_approach_grid(), **extra), push_problem


def _memo(kind: str, problem: Any, scheme: str, interpolation: str, cache_dir: Path | None, progress: bool) -> Any:
    key = (kind, repr(problem), scheme, interpolation, str(cache_dir))
    if key not in _MEMO:
        cls = PushPlanner if kind == "push" else ApproachPlanner
        _MEMO[key] = cls(problem, scheme, interpolation, cache_dir=cache_dir, progress=progress)
    return _MEMO[key]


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
    approach_problem, push_problem = _problems(scenario, push_grid, approach_grid, frame, costs, params)
    return (
        _memo("approach", approach_problem, scheme, interpolation, cache_dir, progress),
        _memo("push", push_problem, scheme, interpolation, cache_dir, progress),
    )


def load_push_planner(scenario: str = "paper", scheme: str = "interp", **kwargs: Any) -> PushPlanner:
    """The push planner alone (``load_planners``'s keywords, without solving the approach)."""
    cache_dir, progress = kwargs.pop("cache_dir", None), kwargs.pop("progress", True)
    interpolation = kwargs.pop("interpolation", "kuhn")
    kwargs.pop("approach_grid", None)
    _, push_problem = _problems(scenario, approach_grid=None, **_problem_kwargs(kwargs))
    planner: PushPlanner = _memo("push", push_problem, scheme, interpolation, cache_dir, progress)
    return planner


def load_approach_planner(scenario: str = "paper", scheme: str = "interp", **kwargs: Any) -> ApproachPlanner:
    """The approach planner alone (``load_planners``'s keywords, without solving the push)."""
    cache_dir, progress = kwargs.pop("cache_dir", None), kwargs.pop("progress", True)
    interpolation = kwargs.pop("interpolation", "kuhn")
    grid = kwargs.pop("approach_grid", None)
    kwargs.pop("push_grid", None)
    approach_problem, _ = _problems(scenario, push_grid=None, approach_grid=grid, **_problem_kwargs(kwargs))
    planner: ApproachPlanner = _memo("approach", approach_problem, scheme, interpolation, cache_dir, progress)
    return planner


def _problem_kwargs(kwargs: dict[str, Any]) -> dict[str, Any]:
    allowed = {"push_grid", "frame", "costs", "params"}
    unknown = set(kwargs) - allowed
    if unknown:
        raise TypeError(f"unexpected keyword(s) {sorted(unknown)}")
    out = {k: kwargs.get(k) for k in ("frame", "costs", "params")}
    if "push_grid" in kwargs:
        out["push_grid"] = kwargs["push_grid"]
    return out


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
    return ApproachPolicy(load_approach_planner(scenario, **kw), act)


def _push(scenario: str = "paper", **kwargs: Any) -> PushPolicy:
    act, kw = _split(kwargs)
    return PushPolicy(load_push_planner(scenario, **kw), act)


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
    if name in _FACTORIES:
        return _FACTORIES[name](scenario=scenario, **kwargs)
    for _, matches, factory in _FAMILIES.values():
        if matches(name):
            return factory(name, scenario=scenario, **kwargs)
    families = "".join(f" or {describe}" for describe, _, _ in _FAMILIES.values())
    raise ValueError(f"unknown planner {name!r}; choose one of {sorted(_FACTORIES)}{families}")
