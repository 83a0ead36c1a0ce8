"""The re-push policy: Fig. 5's mode machine over an approach and a push planner, SB3's ``predict``.

Approach (the approach planner) until push contact; push (the push planner) while |psi| is within
the rule's threshold phi_a (``pushenv_planners.repush.rules``); else back off straight back and approach
again. The memory per environment lives in ``state`` (an (N, 6) array, see ``RepushPolicy``),
reset where ``episode_start``.

Units: mm, rad.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from pushenv.motions import STEP_LENGTH, STRAIGHT
from pushenv.observation import PUSH as ENV_PUSH
from pushenv.observation import DecodedState
from pushenv.physics import PhysicsParams
from pushenv.policies import BasePolicy
from pushenv_planners.particles import deviation, in_push_reach
from pushenv_planners.repush.tables import BACKWARD_STRAIGHT

__all__ = ["PLAN_MODE_NAMES", "RepushPolicy", "STATE_SIZE"]

PLAN_APPROACH, PLAN_PUSH, PLAN_BACKOFF = 0, 1, 2
PLAN_MODE_NAMES = ("approach", "push", "back-off")
# Columns of the state: plan mode, back-off steps left, spread index, threshold phi_a [rad],
# voluntary re-pushes, push contact made in this push phase.
MODE, BACKOFF_LEFT, SPREAD, THRESHOLD, REPUSHES, TOUCHED = range(6)
STATE_SIZE = 6
ANGLE_TOLERANCE = 1e-6  # |psi| must exceed phi_a by this much [rad]: phi_0 = 10 deg is not above 10 deg
MAX_CLOSING_GAP = STEP_LENGTH  # a push phase that starts short of contact may close at most one step [mm]


class RepushPolicy(BasePolicy):
    """Fig. 5's mode machine over an approach and a push planner, with SB3's ``predict``.

    state: (N, 6) float array per environment: plan mode (0 approach, 1 push, 2 back-off),
    back-off steps left, spread index, current threshold phi_a [rad], voluntary re-pushes, and
    whether push contact was made in this push phase (an approach may stop just short of it).

    ``arrived(observations) -> bool (N,)`` ends an approach (default: the env's push flag, i.e.
    the robot touches the object with it ahead); a push phase that has made contact ends when
    the push is lost (the object out of reach: ``in_push_reach``), or when |psi| exceeds the
    rule's threshold (a voluntary re-push). ``params``: the bodies of the world it acts in.

    ``predict`` as SB3's recurrent policies: ``state=None`` starts every row's episode;
    with a state, the rows where ``episode_start`` is true start one, and without an
    ``episode_start`` none does. Hand the returned state back at the next step.
    """


    def __init__(
        self,
        approach: Any,
        push: Any,
        rule: Any,
        backoff_steps: int = 1,
        name: str = "repush",
        arrived: Callable[[np.ndarray], np.ndarray] | None = None,
        params: PhysicsParams | None = None,
    ) -> None:
        self.approach = approach
        self.push = push
        self.rule = rule
        self.backoff_steps = int(backoff_steps)
        self.name = name
        self.arrived = arrived
        self.params = PhysicsParams() if params is None else params

    def __repr__(self) -> str:
        return f"RepushPolicy({self.name!r})"

    def initial_state(self, n: int) -> np.ndarray:
        state = np.zeros((n, STATE_SIZE))
        state[:, SPREAD] = self.rule.phi0_index
        return state

    def describe_state(self, state: np.ndarray) -> list[str]:
        """The plan mode of each environment, by name (the evaluator records it with trajectories)."""
        return [PLAN_MODE_NAMES[int(m)] for m in np.asarray(state)[:, MODE]]

    def _predict(
        self, d: DecodedState, batch: np.ndarray, state: Any, episode_start: Any, deterministic: bool
    ) -> tuple[np.ndarray, np.ndarray]:
        """Actions (N,) for the decoded observations; the new state (N, 6)."""
        n = d.robot_x.shape[0]
        pushing = d.mode == ENV_PUSH
        state = self._begin(n, pushing, state, episode_start)
        r_idx = self.rule.r_index(d.robot_x, d.robot_y, d.object_x, d.object_y, d.goal_x, d.goal_y)
        psi = np.abs(deviation(d.robot_x, d.robot_y, d.object_x, d.object_y, d.goal_x, d.goal_y))
        self._arrive(state, batch, pushing, r_idx, psi)
        spread = self._leave(state, d, pushing, r_idx, psi)
        actions = self._act(state, batch, pushing)
        rows = state[:, MODE] == PLAN_PUSH
        state[rows, SPREAD] = self.rule.spread_after(r_idx[rows], spread[rows])
        return actions, state

    def _begin(self, n: int, pushing: np.ndarray, state: Any, episode_start: Any) -> np.ndarray:
        """A copy of ``state`` (checked), with the environments that start an episode reset:
        they push if the episode starts in push contact, else approach."""
        if state is None:
            state = self.initial_state(n)
            starting = np.ones(n, dtype=bool)
        else:
            try:
                state = np.array(state, dtype=np.float64, copy=True)
            except (TypeError, ValueError) as exc:
                raise ValueError(f"RepushPolicy state must be a numeric ({n}, {STATE_SIZE}) array: {exc}") from None
            if state.shape != (n, STATE_SIZE) or np.isnan(state).any():  # phi_a may be inf (never)
                raise ValueError(
                    f"RepushPolicy state must be a ({n}, {STATE_SIZE}) array without NaN, got shape {state.shape}"
                )
            # SB3's recurrent contract (sb3_contrib's predict): no episode_start with a state goes on
            starting = np.zeros(n, dtype=bool) if episode_start is None else np.asarray(episode_start, dtype=bool)
            if starting.size != n:
                raise ValueError(f"episode_start must have {n} entries, got shape {starting.shape}")
            starting = starting.reshape(n)
        if starting.any():
            state[starting] = self.initial_state(int(starting.sum()))
            state[starting, MODE] = np.where(pushing[starting], PLAN_PUSH, PLAN_APPROACH)
        return state

    def _arrive(self, state: np.ndarray, batch: np.ndarray, pushing: np.ndarray, r_idx: Any, psi: Any) -> None:
        """approach -> push on arrival: at the approach planner's target, or in push contact with
        |psi| within the threshold (so that touching the object off-line is no arrival to leave at
        once again); the spread is then what an approach leaves, widened to the observed |psi|."""
        approaching = state[:, MODE] == PLAN_APPROACH
        if not approaching.any():
            return
        phi0 = np.full(state.shape[0], self.rule.phi0_index, dtype=np.int64)
        spread0 = np.maximum(phi0, self.rule.spread_index(psi))
        done = pushing & (psi <= self.rule.threshold(r_idx, spread0) + ANGLE_TOLERANCE)
        if self.arrived is not None:
            done[approaching] |= np.asarray(self.arrived(batch[approaching]), dtype=bool).reshape(-1)
        arrived = approaching & done
        state[arrived, MODE] = PLAN_PUSH
        state[arrived, SPREAD] = self.rule.phi0_index
        state[arrived, TOUCHED] = 0.0

    def _leave(self, state: np.ndarray, d: DecodedState, pushing: np.ndarray, r_idx: Any, psi: Any) -> np.ndarray:
        """push -> back-off when the push is lost, or when |psi| exceeds the threshold; back-off ->
        approach when its steps are used up. Returns the belief's spread, widened to include the
        deviation observed."""
        spread = np.maximum(state[:, SPREAD].astype(np.int64), self.rule.spread_index(psi))
        threshold = self.rule.threshold(r_idx, spread)
        gap = np.hypot(d.object_x - d.robot_x, d.object_y - d.robot_y) - self.params.contact_distance
        in_push = state[:, MODE] == PLAN_PUSH
        state[in_push & pushing, TOUCHED] = 1.0
        touched = state[:, TOUCHED] > 0
        state[in_push, THRESHOLD] = threshold[in_push]
        exceeded = psi > threshold + ANGLE_TOLERANCE
        # Once touched, the push is lost when the object is out of reach (not merely micrometres
        # off contact after a deflected step: ``in_push_reach``); before, when the gap is too wide.
        reach = in_push_reach(d.robot_x, d.robot_y, d.robot_theta, d.object_x, d.object_y, self.params)
        lost = np.where(touched, ~reach, gap > MAX_CLOSING_GAP)
        leave = in_push & (lost | exceeded)
        state[leave & ~lost, REPUSHES] += 1
        state[leave, MODE] = PLAN_BACKOFF
        state[leave, BACKOFF_LEFT] = self.backoff_steps
        backed = (state[:, MODE] == PLAN_BACKOFF) & (state[:, BACKOFF_LEFT] <= 0)
        state[backed, MODE] = PLAN_APPROACH
        return spread

    def _act(self, state: np.ndarray, batch: np.ndarray, pushing: np.ndarray) -> np.ndarray:
        """The action of each plan mode: straight back, closing the gap, or the planner's."""
        actions = np.empty(state.shape[0], dtype=np.int64)
        mode = state[:, MODE]
        rows = mode == PLAN_BACKOFF
        actions[rows] = BACKWARD_STRAIGHT
        state[rows, BACKOFF_LEFT] -= 1
        # A push phase that starts short of contact first closes the gap straight ahead (the push
        # planner's states are all in contact).
        closing = (mode == PLAN_PUSH) & (state[:, TOUCHED] == 0) & ~pushing
        actions[closing] = STRAIGHT
        for rows, planner in ((mode == PLAN_APPROACH, self.approach), ((mode == PLAN_PUSH) & ~closing, self.push)):
            if rows.any():
                acts, _ = planner.predict(batch[rows], state=None, episode_start=None, deterministic=True)
                actions[rows] = np.asarray(acts, dtype=np.int64).reshape(-1)
        return actions
