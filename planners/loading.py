"""Solved planners by scenario, memoized in-process, and the policies built on them.

``load_planners`` / ``load_push_planner`` / ``load_approach_planner`` choose the problems of a
scenario (the push frame "absolute" for ``paper``, "goal" otherwise), solve them or load them
from the disk cache (``pushenv_planners.cache``), and keep them for the process. ``approach_policy``,
``push_policy`` and ``approach_push_policy`` are the factories of the names ``"approach"``,
``"push"`` and ``"approach-push"`` (``pushenv_planners.registry``). ``load_workspace_approach_planner``
and ``workspace_approach_policy`` give the paper-frame approach (``pushenv_planners.workspace``) that
the paper's re-push rows use.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from pushenv.physics import PhysicsParams
from pushenv.scenarios import SCENARIOS
from pushenv_planners.grid import Grid, table1_push_grid
from pushenv_planners.mdp import ApproachProblem, Costs, PushProblem, approach_grid, goal_push_grid
from pushenv_planners.planner import ACT_MODES, ApproachPlanner, PushPlanner
from pushenv_planners.policy import ApproachPolicy, ApproachPushPolicy, PushPolicy
from pushenv_planners.workspace import (
    WorkspaceApproachPlanner,
    WorkspaceApproachPolicy,
    WorkspaceApproachProblem,
    workspace_approach_grid,
)

__all__ = [
    "BASIC_POLICIES",
    "approach_policy",
    "approach_push_policy",
    "load_approach_planner",
    "load_planners",
    "load_push_planner",
    "make_planner_policy",
    "push_policy",
    "load_workspace_approach_planner",
    "workspace_approach_policy",
]

_MEMO: dict[tuple[Any, ...], Any] = {}


def _problems(
    scenario: str,
    push_grid: Grid | None = None,
    approach_grid_: Grid | None = None,
    frame: str | None = None,
    costs: Costs | None = None,
    params: PhysicsParams | None = None,
) -> tuple[ApproachProblem, PushProblem]:
    if scenario not in SCENARIOS:
        raise ValueError(f"unknown scenario {scenario!r}; choose one of {sorted(SCENARIOS)}")
    frame = frame or ("absolute" if scenario == "paper" else "goal")
    costs = Costs() if costs is None else costs
    params = PhysicsParams() if params is None else params
    if frame == "absolute":
        grid = push_grid or table1_push_grid()
    else:
        grid = push_grid or goal_push_grid()
    push_problem = PushProblem(grid=grid, frame=frame, params=params, costs=costs)
    approach_problem = ApproachProblem(grid=approach_grid_ or approach_grid(), params=params, costs=costs)
    return approach_problem, push_problem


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
    ``params``: the bodies (default ``PhysicsParams()``, the env's); ``costs``: default ``Costs()``.
    """
    approach_problem, push_problem = _problems(scenario, push_grid, approach_grid, frame, costs, params)
    return (
        _memo("approach", approach_problem, scheme, interpolation, cache_dir, progress),
        _memo("push", push_problem, scheme, interpolation, cache_dir, progress),
    )


def _split_load(kwargs: dict[str, Any], drop: str) -> tuple[dict[str, Any], dict[str, Any]]:
    """(the cache and solver keywords, the problem keywords) of ``load_planners``'s keywords,
    without ``drop`` (the grid of the planner not built)."""
    run = {
        "cache_dir": kwargs.pop("cache_dir", None),
        "progress": kwargs.pop("progress", True),
        "interpolation": kwargs.pop("interpolation", "kuhn"),
    }
    kwargs.pop(drop, None)
    allowed = {"push_grid", "approach_grid", "frame", "costs", "params"}
    unknown = set(kwargs) - allowed
    if unknown:
        raise TypeError(f"unexpected keyword argument(s) {sorted(unknown)}")
    return run, kwargs


def load_push_planner(scenario: str = "paper", scheme: str = "interp", **kwargs: Any) -> PushPlanner:
    """The push planner alone (``load_planners``'s keywords, without solving the approach)."""
    run, problem = _split_load(kwargs, "approach_grid")
    _, push_problem = _problems(
        scenario, problem.get("push_grid"), None, problem.get("frame"), problem.get("costs"), problem.get("params")
    )
    planner: PushPlanner = _memo("push", push_problem, scheme, run["interpolation"], run["cache_dir"], run["progress"])
    return planner


def load_approach_planner(scenario: str = "paper", scheme: str = "interp", **kwargs: Any) -> ApproachPlanner:
    """The approach planner alone (``load_planners``'s keywords, without solving the push)."""
    run, problem = _split_load(kwargs, "push_grid")
    approach_problem, _ = _problems(
        scenario, None, problem.get("approach_grid"), problem.get("frame"), problem.get("costs"), problem.get("params")
    )
    planner: ApproachPlanner = _memo(
        "approach", approach_problem, scheme, run["interpolation"], run["cache_dir"], run["progress"]
    )
    return planner


def _act(kwargs: dict[str, Any]) -> str:
    act = kwargs.pop("act", "lookahead")
    if act not in ACT_MODES:
        raise ValueError(f"act must be one of {ACT_MODES}, got {act!r}")
    return str(act)


def approach_policy(scenario: str = "paper", **kwargs: Any) -> ApproachPolicy:
    """``"approach"``: the approach planner alone (``act`` and ``load_planners``'s keywords)."""
    act = _act(kwargs)
    return ApproachPolicy(load_approach_planner(scenario, **kwargs), act)


def push_policy(scenario: str = "paper", **kwargs: Any) -> PushPolicy:
    """``"push"``: the push planner alone (acts as if in push contact)."""
    act = _act(kwargs)
    return PushPolicy(load_push_planner(scenario, **kwargs), act)


def approach_push_policy(scenario: str = "paper", **kwargs: Any) -> ApproachPushPolicy:
    """``"approach-push"``: push in contact, approach (again) otherwise."""
    act = _act(kwargs)
    approach, push = load_planners(scenario, **kwargs)
    return ApproachPushPolicy(approach, push, act)


def load_workspace_approach_planner(
    scenario: str = "paper", scheme: str = "snap", **kwargs: Any
) -> WorkspaceApproachPlanner:
    """The paper-frame approach planner (memoized). Its grid: ``approach_grid``, which must then be a
    workspace grid (x, y over [0, workspace size], theta); by default the push grid's divisions
    of x, y and its theta axis over the workspace (Table 1: one grid for both modes; for the
    ``paper`` scenario exactly the push grid's (x, y, theta) nodes). Only the snapped scheme
    exists for it. ``load_planners``'s keywords (``interpolation`` does not apply)."""
    if scenario not in SCENARIOS:
        raise ValueError(f"unknown scenario {scenario!r}; choose one of {sorted(SCENARIOS)}")
    if scheme != "snap":
        raise ValueError(f"the workspace approach planner is snapped only (scheme='snap'), got scheme={scheme!r}")
    run, problem = _split_load(kwargs, "")
    params = problem.get("params") or PhysicsParams()
    costs = problem.get("costs") or Costs()
    grid = problem.get("approach_grid")
    if grid is None:
        _, push_problem = _problems(scenario, problem.get("push_grid"), None, problem.get("frame"), costs, params)
        grid = workspace_approach_grid(push_problem.grid, params.workspace_size)
    ws_problem = WorkspaceApproachProblem(grid=grid, params=params, costs=costs)
    key = ("workspace-approach", repr(ws_problem), str(run["cache_dir"]))
    if key not in _MEMO:
        _MEMO[key] = WorkspaceApproachPlanner(ws_problem, cache_dir=run["cache_dir"], progress=run["progress"])
    planner: WorkspaceApproachPlanner = _MEMO[key]
    return planner


def workspace_approach_policy(scenario: str = "paper", **kwargs: Any) -> WorkspaceApproachPolicy:
    """The paper-frame approach planner as a policy (``act`` "cell" by default, the paper's)."""
    kwargs.setdefault("act", "cell")
    act = _act(kwargs)
    return WorkspaceApproachPolicy(load_workspace_approach_planner(scenario, **kwargs), act)


BASIC_POLICIES = {
    "approach": approach_policy,
    "push": push_policy,
    "approach-push": approach_push_policy,
    "workspace-approach": workspace_approach_policy,
}


def make_planner_policy(kind: str, scenario: str = "paper", **kwargs: Any) -> Any:
    """One of ``BASIC_POLICIES`` by name (what the re-push policies are built from)."""
    if kind not in BASIC_POLICIES:
        raise ValueError(f"unknown planner policy {kind!r}; choose one of {sorted(BASIC_POLICIES)}")
    return BASIC_POLICIES[kind](scenario, **kwargs)
