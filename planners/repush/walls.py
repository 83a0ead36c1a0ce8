"""The wall-aware approach of the ``-best`` re-push variants.

The approach planner works in the object's frame and does not see the walls: near them its best
move can take the robot out of the workspace, a failure of the episode. ``WallAwareApproach``
acts by the planner's one-step lookahead with those moves ruled out.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from pushenv.motions import make_motions
from pushenv.observation import DecodedState
from pushenv.physics import outside_workspace, step_bodies
from pushenv.policies import BasePolicy

__all__ = ["WallAwareApproach", "WALL_PENALTY"]

WALL_PENALTY = 1e6  # [steps]: a move out of the workspace ends the episode
PREFERENCE_TIEBREAK = 1e-9  # equal values: the lower motion index


class WallAwareApproach(BasePolicy):
    """An approach policy's lookahead with moves that take the robot centre out of the workspace
    ruled out; the same ``predict`` API (stateless: ``state`` passes through).

    ``approach_policy.approach`` is the planner: its ``q_values``, ``at_target`` and
    ``problem.params`` (the bodies and workspace) are used."""


    def __init__(self, approach_policy: Any) -> None:
        self.policy = approach_policy
        self.approach = approach_policy.approach
        self.params = self.approach.problem.params
        self.motions = make_motions(self.params)
        self.act = "lookahead-walls"

    def __repr__(self) -> str:
        return f"WallAwareApproach({self.policy!r})"

    def _predict(
        self, d: DecodedState, observation: np.ndarray, state: Any, episode_start: Any, deterministic: bool
    ) -> tuple[np.ndarray, Any]:
        args = (d.robot_x, d.robot_y, d.robot_theta, d.object_x, d.object_y, d.goal_x, d.goal_y)
        params, motions = self.params, self.motions
        n, na = d.robot_x.shape[0], motions.shape[0]
        q = np.array(self.approach.q_values(*args), dtype=np.float64).reshape(n, na)
        rep = [np.repeat(v, na) for v in args[:5]]
        acts = np.tile(np.arange(na), n)
        rx1, ry1, _, _, _ = step_bodies(
            rep[0], rep[1], rep[2], rep[3], rep[4], motions[acts, 0], motions[acts, 1], params
        )
        leaves = np.asarray(outside_workspace(rx1, ry1, params)).reshape(n, na)
        q[leaves] += WALL_PENALTY
        return np.argmin(q + PREFERENCE_TIEBREAK * np.arange(na)[None, :], axis=1).astype(np.int64), state
