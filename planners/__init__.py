"""pushenv_planners (the planners/ folder): value iteration, the approach and push planners of §3, as policies.

API summary (everything vectorized over batches of states given as arrays; mm, rad, steps):

- Policies by id through ``pushenv.policies`` (``pushenv.policies.make("repush-best", "paper")``):
  ``"approach"``, ``"push"``, ``"approach-push"``, the re-push policies of ``pushenv_planners.repush``
  (``"repush"``, ``"push-only"``, ``"fixed-10"``, ...: the paper's planners in the paper's frame;
  ``"repush-object-frame"``, ...: the approach in the object's frame; ``"repush-best"``, ...: ours;
  and the ``fixed-<deg>[-object-frame|-best]`` families), registered by ``pushenv_planners.registration``;
  each an SB3-style policy (``pushenv.policies.BasePolicy``) with
  ``predict(obs, state=None, episode_start=None, deterministic=True)``.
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
- ``WorkspaceApproachPlanner`` (``pushenv_planners.workspace``): the paper-frame approach, one snapped
  DP over (x, y, theta) of the workspace per target cell (the pre-push pose's node), walls and
  shoving as failures, solved on demand and cached; the same methods (``load_workspace_approach_planner``).
- From ``pushenv_planners.repush``: ``MAX_FIXED_DEG``, ``fixed_threshold``, ``fixed_threshold_name``,
  ``is_repush_policy_name``.
- Lower levels: ``pushenv_planners.grid`` (Grid, snapping, multilinear/Kuhn weights), ``pushenv_planners.mdp``
  (problems and MDP builds, outcome classification), ``pushenv_planners.value_iteration`` (solvers,
  (P, R) export, scipy baseline), ``pushenv_planners.cache`` (the disk cache of every table),
  ``pushenv_planners.loading`` (planners by scenario), ``pushenv_planners.particles``, ``pushenv_planners.repush``.
"""

from __future__ import annotations

from pushenv_planners.grid import Axis, Grid, table1_approach_grid, table1_push_grid
from pushenv_planners.loading import (
    load_approach_planner,
    load_planners,
    load_push_planner,
    load_workspace_approach_planner,
)
from pushenv_planners.mdp import ApproachProblem, Costs, PushProblem, approach_grid, goal_push_grid
from pushenv_planners.planner import ACT_MODES, ApproachPlanner, PushPlanner
from pushenv_planners.policy import ApproachPolicy, ApproachPushPolicy, PlannerPolicy, PushPolicy
from pushenv_planners.repush import MAX_FIXED_DEG, fixed_threshold, fixed_threshold_name, is_repush_policy_name
from pushenv_planners.workspace import WorkspaceApproachPlanner, WorkspaceApproachPolicy, WorkspaceApproachProblem

__all__ = [
    "ACT_MODES",
    "MAX_FIXED_DEG",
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
    "WorkspaceApproachPlanner",
    "WorkspaceApproachPolicy",
    "WorkspaceApproachProblem",
    "approach_grid",
    "fixed_threshold",
    "fixed_threshold_name",
    "goal_push_grid",
    "is_repush_policy_name",
    "load_approach_planner",
    "load_planners",
    "load_push_planner",
    "load_workspace_approach_planner",
    "table1_approach_grid",
    "table1_push_grid",
]
