"""The soak's invariant checker: every transition of the env, as one row, against its contract.

A transition row (one step of one env, or a reset) holds the observations before and after,
the reward, the flags and the info fields (``transition_row``, and ``scripts.soak``'s vector rows);
``check_rows`` counts every violation of the documented contract into a ``SoakReport``. The
constants below are the documented ones, written out here on purpose: the checker is an
independent oracle, so a parameter that drifted in the code is caught instead of copied.

The physics is judged on the exact state: the info's robot, object and goal (float64); the
observation must lie in its space, have the documented dtype (float32) and equal that state
rounded to float32, its positions clipped to the space in the last observation of an ended
episode (where an info is missing, the observation stands in for the state).
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field
from typing import Any

import numpy as np

import pushenv
from pushenv.observation import APPROACH, MODE_NAMES, PUSH, REPUSH, observation_space

PENETRATION_TOLERANCE = 1e-9  # [mm] rounding allowed below the contact distance
EDGE = 1e-9  # [mm] / [1]: rows this close to a flag's threshold are not judged (rounding decides)

# The documented constants the checks hold the env to (docs/model.md, PushEnv docstring).
CONTACT_DISTANCE = 40.0  # robot radius 25 mm + object radius 15 mm
CONTACT_TOLERANCE = 1e-6  # [mm]
PUSH_HALF_ANGLE = math.radians(30.0)
WORKSPACE = 250.0  # [mm]
OBSERVATION_DTYPE = np.float32  # the observation: the state rounded to float32
GOAL_HALF = 10.0  # half the 20 mm goal square [mm]
STEP_LIMIT = pushenv.DEFAULT_MAX_EPISODE_STEPS  # 400: the TimeLimit and the default failure cost
STEP_REWARD = -1.0
FAILURE_REWARD = -1.0 - STEP_LIMIT

VIOLATIONS = (
    "exception",
    "non_finite",
    "outside_observation_space",
    "interpenetration",
    "theta_not_wrapped",
    "info_keys_missing",
    "info_disagrees_with_observation",
    "mode_not_one_hot",
    "contact_inconsistent",
    "push_mode_inconsistent",
    "is_success_inconsistent",
    "termination_inconsistent",
    "truncation_inconsistent",
    "reward_unexpected",
    "mode_transition_forbidden",
    "repush_count_inconsistent",
    "goal_moved",
    "reset_state_inconsistent",
)

# Columns of a transition row (one step of one env), built by ``transition_row`` / ``_vector_rows``.
PREV_OBS = slice(0, 10)  # observation before the step
OBS = slice(10, 20)  # observation after the step (or after the reset)
REWARD, TERM, TRUNC, ELAPSED, IS_RESET = 20, 21, 22, 23, 24
INFO_POSE = slice(25, 32)  # info robot (3), object (2), goal (2)
INFO_MODE, INFO_CONTACT, INFO_SUCCESS, INFO_REPUSH, PREV_REPUSH, INFO_OK = 32, 33, 34, 35, 36, 37
N_COLUMNS = 38


@dataclass
class SoakReport:
    """What a soak counted: violations by kind (all must be zero), coverage, speed."""

    label: str
    steps: int = 0
    episodes: int = 0
    seconds: float = 0.0
    violations: Counter[str] = field(default_factory=Counter)
    coverage: Counter[str] = field(default_factory=Counter)
    examples: dict[str, str] = field(default_factory=dict)  # first offending row per kind

    @property
    def total_violations(self) -> int:
        return sum(self.violations.values())

    def count(self, kind: str, n: int, example: str) -> None:
        if n:
            self.violations[kind] += int(n)
            self.examples.setdefault(kind, example)

    def as_dict(self) -> dict[str, Any]:
        """The report as plain JSON-able data (for ``--json``)."""
        return {
            "label": self.label,
            "steps": self.steps,
            "episodes": self.episodes,
            "seconds": round(self.seconds, 3),
            "steps_per_second": round(self.steps / self.seconds) if self.seconds else None,
            "violations": {kind: self.violations[kind] for kind in VIOLATIONS},
            "coverage": dict(sorted(self.coverage.items())),
            "examples": self.examples,
        }

    def summary(self) -> str:
        rate = self.steps / self.seconds if self.seconds else float("nan")
        lines = [
            f"{self.label}: {self.steps} steps, {self.episodes} episodes, {self.seconds:.1f} s, {rate:,.0f} steps/s"
        ]
        lines += [f"  {kind:34s} {self.violations[kind]}" for kind in VIOLATIONS]
        lines.append("  coverage: " + ", ".join(f"{k} {v}" for k, v in sorted(self.coverage.items())))
        for kind, example in self.examples.items():
            lines.append(f"  first {kind}: {example}")
        return "\n".join(lines)


# -- the invariants, checked on blocks of transition rows -------------------------------------


def check_rows(rows: np.ndarray, report: SoakReport) -> None:
    """Count every invariant violation in ``rows`` (shape (K, N_COLUMNS)) into ``report``."""
    if rows.size == 0:
        return
    space = observation_space(WORKSPACE, OBSERVATION_DTYPE)
    prev, obs = rows[:, PREV_OBS], rows[:, OBS]
    reward, term, trunc = rows[:, REWARD], rows[:, TERM] > 0, rows[:, TRUNC] > 0
    is_reset, stepped = rows[:, IS_RESET] > 0, rows[:, IS_RESET] == 0
    info_ok = rows[:, INFO_OK] > 0
    state = np.where(info_ok[:, None], rows[:, INFO_POSE], obs[:, :7])  # exact where the info gives it
    rx, ry, th, ox, oy, gx, gy = (state[:, i] for i in range(7))
    flags = obs[:, 7:10]
    dist = np.sqrt((ox - rx) ** 2 + (oy - ry) ** 2)

    def count(kind: str, bad: Any) -> None:
        bad = np.asarray(bad, dtype=bool)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            report.count(kind, int(bad.sum()), f"row {np.array2string(rows[i], precision=17, max_line_width=10**6)}")

    finite = np.isfinite(obs).all(axis=1) & np.isfinite(reward)
    count("non_finite", ~finite)
    with np.errstate(invalid="ignore"):
        count("outside_observation_space", ~((obs >= space.low) & (obs <= space.high)).all(axis=1))
        count("interpenetration", dist < CONTACT_DISTANCE - PENETRATION_TOLERANCE)
        count("theta_not_wrapped", ~((th >= -math.pi) & (th < math.pi)))
    one_hot = np.isin(flags, (0.0, 1.0)).all(axis=1) & (flags.sum(axis=1) == 1.0)
    count("mode_not_one_hot", ~one_hot)
    mode = np.where(one_hot, np.argmax(flags, axis=1), -1)
    count("info_keys_missing", ~info_ok)
    rounded = rows[:, INFO_POSE].astype(OBSERVATION_DTYPE)
    ended = (term & stepped)[:, None]  # the last observation of an ended episode: positions clipped to the space
    positions = np.zeros(7, dtype=bool)
    positions[[0, 1, 3, 4]] = True
    clipped = np.clip(rounded, space.low[:7], space.high[:7])
    rounded = np.where(ended & positions, clipped, rounded)
    agrees = (rounded == obs[:, :7]).all(axis=1) & (rows[:, INFO_MODE] == mode)
    count("info_disagrees_with_observation", info_ok & ~agrees)

    contact_limit = CONTACT_DISTANCE + CONTACT_TOLERANCE
    clear = np.abs(dist - contact_limit) > EDGE
    contact = dist <= contact_limit
    count("contact_inconsistent", info_ok & clear & ((rows[:, INFO_CONTACT] > 0) != contact))
    phi = np.arctan2(oy - ry, ox - rx) - th
    phi = np.abs((phi + math.pi) % (2 * math.pi) - math.pi)
    clear_phi = clear & (np.abs(phi - PUSH_HALF_ANGLE) > EDGE)
    pushing = contact & (phi <= PUSH_HALF_ANGLE)
    count("push_mode_inconsistent", one_hot & clear_phi & ((mode == PUSH) != pushing))
    in_goal = (np.abs(ox - gx) <= GOAL_HALF) & (np.abs(oy - gy) <= GOAL_HALF)
    count("is_success_inconsistent", info_ok & ((rows[:, INFO_SUCCESS] > 0) != in_goal))

    outside = ((np.stack((rx, ry, ox, oy)) < 0.0) | (np.stack((rx, ry, ox, oy)) > WORKSPACE)).any(axis=0)
    count("termination_inconsistent", stepped & (term != (in_goal | outside)))
    count("truncation_inconsistent", stepped & (trunc != (rows[:, ELAPSED] >= STEP_LIMIT)))
    expected_reward = np.where(outside & ~in_goal, FAILURE_REWARD, STEP_REWARD)
    count("reward_unexpected", stepped & (reward != expected_reward))
    prev_mode = np.argmax(prev[:, 7:10], axis=1)
    forbidden = (mode == APPROACH) & (prev_mode != APPROACH)
    count("mode_transition_forbidden", stepped & one_hot & forbidden)
    repushes = rows[:, INFO_REPUSH] - rows[:, PREV_REPUSH]
    entered = (prev_mode == PUSH) & (mode == REPUSH) & ~term  # a step that ends the episode counts none
    count("repush_count_inconsistent", stepped & info_ok & (repushes != entered))
    count("goal_moved", stepped & (obs[:, 5:7] != prev[:, 5:7]).any(axis=1))
    bad_reset = (mode == REPUSH) | (rows[:, INFO_REPUSH] != 0) | (rows[:, INFO_SUCCESS] > 0) | in_goal
    bad_reset |= (reward != 0.0) | term | trunc | (rows[:, ELAPSED] != 0)
    count("reset_state_inconsistent", is_reset & bad_reset)

    report.coverage["contact_steps"] += int((stepped & contact).sum())
    report.coverage["push_steps"] += int((stepped & (mode == PUSH)).sum())
    report.coverage["repush_steps"] += int((stepped & (mode == REPUSH)).sum())
    report.coverage["repush_entries"] += int((stepped & entered).sum())
    report.coverage["successes"] += int((stepped & term & in_goal).sum())
    report.coverage["failures"] += int((stepped & term & ~in_goal).sum())
    report.coverage["truncations"] += int((stepped & trunc & ~term).sum())


def info_fields(info: dict[str, Any]) -> tuple[list[float], int, float, float, float, float]:
    """(pose list, mode index, contact, is_success, n_repush, keys ok) of one single-env info."""
    try:
        pose = [*info["robot"], *info["object"], *info["goal"]]
        ok = len(pose) == 7 and isinstance(info["contact"], bool) and isinstance(info["is_success"], bool)
        mode = MODE_NAMES.index(info["mode"]) if info["mode"] in MODE_NAMES else -2
        ok = ok and isinstance(info["n_repush"], int) and mode >= 0
        return pose, mode, float(info["contact"]), float(info["is_success"]), float(info["n_repush"]), float(ok)
    except (KeyError, TypeError, ValueError):
        return [math.nan] * 7, -2, math.nan, math.nan, math.nan, 0.0


def transition_row(
    prev: np.ndarray,
    obs: Any,
    reward: float,
    term: bool,
    trunc: bool,
    elapsed: int,
    is_reset: bool,
    info: dict[str, Any],
    prev_repush: float,
) -> np.ndarray:
    pose, mode, contact, success, repush, ok = info_fields(info)
    obs_arr = np.asarray(obs)
    shape_ok = obs_arr.shape == (10,) and obs_arr.dtype == OBSERVATION_DTYPE
    if not shape_ok:
        obs_arr = np.full(10, np.inf)  # counted as outside the observation space (and non-finite)
    head = (reward, float(term), float(trunc), float(elapsed), float(is_reset))
    tail = (mode, contact, success, repush, prev_repush, ok)
    return np.concatenate((prev, obs_arr, head, pose, tail))
