"""Planners as SB3-style policies: ``predict(observation, state, episode_start, deterministic)``.

Each is a ``pushenv.policies.BasePolicy``: it decodes the world from the observation alone, so
that ``stable_baselines3.common.evaluation.evaluate_policy`` runs it exactly as it runs PPO, on a
batch (N, 10) or one observation (10,), with ``decode``'s ValueError for a malformed one. These
policies are stateless: ``state`` is returned as given (None stays None).

- ``ApproachPolicy``: the approach planner alone.
- ``PushPolicy``: the push planner alone (acts as if in push contact).
- ``ApproachPushPolicy``: the simplest mode machine of Fig. 5 without the re-push decision:
  push while in push contact; at the pre-push pose but not yet touching, drive straight ahead
  (the closing step: the push MDP's states are in contact); approach (again) otherwise. "In push
  contact" is the observation's push flag.

Contact in a float32 observation: the env's push flag tests contact within 1e-6 mm on the exact
state, but positions rounded to float32 (within 1.5e-5 mm) may put touching bodies a few
micrometres apart (a planner's lookahead would then count every turn in place as leaving the
push), or bodies a micrometre apart (as a noise-deflected push leaves them) in contact. So
``predict`` first makes the decoded positions agree with the push flag (``restore_contact``),
moving the object along the line of centres by at most ``ROUNDED_GAP``: to the contact distance
where the flag is set, to just beyond the contact tolerance where it is not but the rounded
bodies push; a float64 observation, whose push flag always agrees with its positions, is
unchanged.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from pushenv.motions import STRAIGHT
from pushenv.observation import PUSH, DecodedState
from pushenv.params import PhysicsParams
from pushenv.physics import contact_state
from pushenv.policies import BasePolicy
from pushenv_planners.planner import ACT_MODES, ApproachPlanner, PushPlanner

__all__ = [
    "PlannerPolicy",
    "ApproachPlannerPolicy",
    "ApproachPolicy",
    "PushPolicy",
    "ApproachPushPolicy",
    "restore_contact",
    "state_args",
]

ROUNDED_GAP = 1e-4  # [mm]: the most float32 rounding of two positions can open between touching bodies (4.3e-5)


def state_args(d: DecodedState) -> tuple[np.ndarray, ...]:
    """The world-state arrays the planners take: robot x, y, theta, object x, y, goal x, y."""
    return (d.robot_x, d.robot_y, d.robot_theta, d.object_x, d.object_y, d.goal_x, d.goal_y)


def restore_contact(d: DecodedState, params: PhysicsParams) -> DecodedState:
    """``d`` with the object moved along the line of centres, by at most ``ROUNDED_GAP`` [mm], so
    that ``contact_state`` of the positions agrees with the observation's push flag (see the
    module docstring): to the contact distance in rows whose push flag is set but whose bodies
    are apart; to twice the contact tolerance beyond it in rows whose flag is not set but whose
    bodies push. Other rows, and every row of a float64 observation from the env, are unchanged."""
    dx, dy = d.object_x - d.robot_x, d.object_y - d.robot_y
    dist = np.hypot(dx, dy)
    contact, pushing = contact_state(d.robot_x, d.robot_y, d.robot_theta, d.object_x, d.object_y, params)
    flag = d.mode == PUSH
    near = np.abs(dist - params.contact_distance) <= params.contact_tolerance + ROUNDED_GAP
    closer = flag & ~np.asarray(contact) & near  # touching bodies the rounding set apart
    apart = ~flag & np.asarray(pushing) & near  # bodies just apart the rounding set touching
    if not (closer.any() or apart.any()):
        return d
    target = np.where(closer, params.contact_distance, params.contact_distance + 2.0 * params.contact_tolerance)
    rows = closer | apart
    scale = np.where(rows, target / np.where(rows, dist, 1.0), 1.0)
    return d._replace(
        object_x=np.where(rows, d.robot_x + dx * scale, d.object_x),
        object_y=np.where(rows, d.robot_y + dy * scale, d.object_y),
    )


class PlannerPolicy(BasePolicy):
    """A stateless planner policy: subclasses implement ``choose(decoded) -> actions (N,)`` and
    ``params``; the decoded state reaches ``choose`` with ``restore_contact`` applied."""

    def __init__(self, act: str = "lookahead") -> None:
        if act not in ACT_MODES:
            raise ValueError(f"act must be one of {ACT_MODES}, got {act!r}")
        self.act = act

    def choose(self, d: DecodedState) -> np.ndarray:
        raise NotImplementedError

    @property
    def params(self) -> PhysicsParams:
        """The bodies the planner was solved for."""
        raise NotImplementedError

    def _predict(
        self, decoded: DecodedState, observation: np.ndarray, state: Any, episode_start: Any, deterministic: bool
    ) -> tuple[np.ndarray, Any]:
        return self.choose(restore_contact(decoded, self.params)), state  # state: as given, as SB3


class ApproachPlannerPolicy(PlannerPolicy):
    """A policy that acts by one approach planner's ``action(act, ...)`` (the object-frame
    ``ApproachPlanner`` or the workspace's ``WorkspaceApproachPlanner``), in ``self.approach``."""

    approach: Any

    @property
    def params(self) -> PhysicsParams:
        return self.approach.problem.params

    def choose(self, d: DecodedState) -> np.ndarray:
        return self.approach.action(self.act, *state_args(d))


class ApproachPolicy(ApproachPlannerPolicy):
    def __init__(self, approach: ApproachPlanner, act: str = "lookahead") -> None:
        super().__init__(act)
        self.approach = approach


class PushPolicy(PlannerPolicy):
    def __init__(self, push: PushPlanner, act: str = "lookahead") -> None:
        super().__init__(act)
        self.push = push

    @property
    def params(self) -> PhysicsParams:
        return self.push.problem.params

    def choose(self, d: DecodedState) -> np.ndarray:
        return self.push.action(self.act, *state_args(d))


class ApproachPushPolicy(PlannerPolicy):
    """Push while in push contact; close the gap at the pre-push pose; approach (again) otherwise."""

    def __init__(self, approach: ApproachPlanner, push: PushPlanner, act: str = "lookahead") -> None:
        super().__init__(act)
        self.approach, self.push = approach, push

    @property
    def params(self) -> PhysicsParams:
        return self.push.problem.params

    def choose(self, d: DecodedState) -> np.ndarray:
        args = state_args(d)
        in_push = d.mode == PUSH  # the env's push flag (see the module docstring)
        closing = ~in_push & self.approach.at_target(*args)
        use_push = in_push
        actions = np.full(d.robot_x.shape[0], STRAIGHT, dtype=np.int64)  # closing the gap at the target
        use_approach = ~in_push & ~closing
        if use_push.any():
            actions[use_push] = self.push.action(self.act, *(a[use_push] for a in args))
        if use_approach.any():
            actions[use_approach] = self.approach.action(self.act, *(a[use_approach] for a in args))
        return actions
