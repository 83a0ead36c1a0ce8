"""Planners as SB3-style policies: ``predict(observation, state, episode_start, deterministic)``.

Each is a ``pushenv.policies.BasePolicy``: it decodes the world from the observation alone, so
that ``stable_baselines3.common.evaluation.evaluate_policy`` runs it exactly as it runs PPO, on a
batch (N, 10) or one observation (10,), with ``decode``'s ValueError for a malformed one. These
policies are stateless: ``state`` is returned as given (None stays None).

- ``ApproachPolicy``: the approach planner alone.
- ``PushPolicy``: the push planner alone (acts as if in push contact).
- ``ApproachPushPolicy``: the simplest mode machine of Fig. 5 without the re-push decision:
  push while in push contact; at the pre-push pose but not yet touching, drive straight ahead
  (the closing step: the push MDP's states are in contact); approach (again) otherwise.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from pushenv.motions import STRAIGHT
from pushenv.observation import DecodedState
from pushenv.physics import contact_state
from pushenv.policies import BasePolicy
from pushenv_planners.planner import ACT_MODES, ApproachPlanner, PushPlanner

__all__ = ["PlannerPolicy", "ApproachPolicy", "PushPolicy", "ApproachPushPolicy", "state_args"]


def state_args(d: DecodedState) -> tuple[np.ndarray, ...]:
    """The world-state arrays the planners take: robot x, y, theta, object x, y, goal x, y."""
    return (d.robot_x, d.robot_y, d.robot_theta, d.object_x, d.object_y, d.goal_x, d.goal_y)


class PlannerPolicy(BasePolicy):
    """A stateless planner policy: subclasses implement ``choose(decoded) -> actions (N,)``."""

    batched = True  # predict takes a batch: the evaluator calls it once per step for all episodes

    def __init__(self, act: str = "lookahead") -> None:
        if act not in ACT_MODES:
            raise ValueError(f"act must be one of {ACT_MODES}, got {act!r}")
        self.act = act

    def choose(self, d: DecodedState) -> np.ndarray:
        raise NotImplementedError

    def _predict(
        self, decoded: DecodedState, observation: np.ndarray, state: Any, episode_start: Any, deterministic: bool
    ) -> tuple[np.ndarray, Any]:
        return self.choose(decoded), state  # state: as given, as SB3


class ApproachPolicy(PlannerPolicy):
    def __init__(self, approach: ApproachPlanner, act: str = "lookahead") -> None:
        super().__init__(act)
        self.approach = approach

    def choose(self, d: DecodedState) -> np.ndarray:
        return self.approach.action(self.act, *state_args(d))


class PushPolicy(PlannerPolicy):
    def __init__(self, push: PushPlanner, act: str = "lookahead") -> None:
        super().__init__(act)
        self.push = push

    def choose(self, d: DecodedState) -> np.ndarray:
        return self.push.action(self.act, *state_args(d))


class ApproachPushPolicy(PlannerPolicy):
    """Push while in push contact; close the gap at the pre-push pose; approach (again) otherwise."""

    def __init__(self, approach: ApproachPlanner, push: PushPlanner, act: str = "lookahead") -> None:
        super().__init__(act)
        self.approach, self.push = approach, push

    def choose(self, d: DecodedState) -> np.ndarray:
        args = state_args(d)
        _, in_push = contact_state(args[0], args[1], args[2], args[3], args[4], self.push.problem.params)
        in_push = np.asarray(in_push)
        closing = ~in_push & self.approach.at_target(*args)
        use_push = in_push
        actions = np.full(d.robot_x.shape[0], STRAIGHT, dtype=np.int64)  # closing the gap at the target
        use_approach = ~in_push & ~closing
        if use_push.any():
            actions[use_push] = self.push.action(self.act, *(a[use_push] for a in args))
        if use_approach.any():
            actions[use_approach] = self.approach.action(self.act, *(a[use_approach] for a in args))
        return actions
