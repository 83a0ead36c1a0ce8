"""The observation vector: the full world state, so that a planner can act from it alone.

=====  ================  ======  ===================  ===========================================
index  name              unit    bounds               meaning
=====  ================  ======  ===================  ===========================================
0      robot_x           mm      [-100, 350]          robot centre (axle midpoint P)
1      robot_y           mm      [-100, 350]
2      robot_theta       rad     [-pi, pi]            heading, to the x axis
3      object_x          mm      [-100, 350]          object centre
4      object_y          mm      [-100, 350]
5      goal_x            mm      [0, 250]             goal square centre
6      goal_y            mm      [0, 250]
7      mode_approach     1       {0, 1}               one-hot mode flags (docs/model.md)
8      mode_push         1       {0, 1}
9      mode_repush       1       {0, 1}
=====  ================  ======  ===================  ===========================================

Positions may leave the workspace [0, 250] by up to one step in the last observation of a failed
episode, hence the 100 mm of slack in their bounds. The vector is float64 so that planners decode
the exact state.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np
from gymnasium import spaces

APPROACH, PUSH, REPUSH = 0, 1, 2
MODE_NAMES = ("approach", "push", "repush")
POSITION_SLACK = 100.0  # [mm]


class Field(NamedTuple):
    name: str
    unit: str
    low: float
    high: float


# (name, unit, kind) of each column; the kind gives the bounds (``fields``).
_LAYOUT = (
    ("robot_x", "mm", "position"),
    ("robot_y", "mm", "position"),
    ("robot_theta", "rad", "angle"),
    ("object_x", "mm", "position"),
    ("object_y", "mm", "position"),
    ("goal_x", "mm", "goal"),
    ("goal_y", "mm", "goal"),
    *((f"mode_{m}", "1", "flag") for m in MODE_NAMES),
)


def fields(workspace_size: float | None = None) -> tuple[Field, ...]:
    """The table above for a workspace of ``workspace_size`` [mm] (default: PhysicsParams')."""
    if workspace_size is None:
        from pushenv.params import PhysicsParams  # here: pushenv.params' kernels import this module

        workspace_size = float(PhysicsParams().workspace_size)
    bounds = {
        "position": (-POSITION_SLACK, workspace_size + POSITION_SLACK),
        "angle": (-math.pi, math.pi),
        "goal": (0.0, workspace_size),
        "flag": (0.0, 1.0),
    }
    return tuple(Field(name, unit, *bounds[kind]) for name, unit, kind in _LAYOUT)


FIELD_NAMES = tuple(name for name, _, _ in _LAYOUT)
INDEX = {name: i for i, name in enumerate(FIELD_NAMES)}
OBS_SIZE = len(FIELD_NAMES)


def observation_space(workspace_size: float | None = None) -> spaces.Box:
    table = fields(workspace_size)
    low = np.array([f.low for f in table], dtype=np.float64)
    high = np.array([f.high for f in table], dtype=np.float64)
    return spaces.Box(low=low, high=high, dtype=np.float64)


_ONE_HOT = np.eye(len(MODE_NAMES), dtype=np.float64)
_MODE_COLUMNS = slice(INDEX["mode_approach"], INDEX["mode_approach"] + len(MODE_NAMES))


def encode(
    robot_x: Any, robot_y: Any, robot_theta: Any, object_x: Any, object_y: Any, goal_x: Any, goal_y: Any, mode: Any
) -> np.ndarray:
    """Observation(s) from state components (floats, or arrays of shape (N,) giving (N, 10))."""
    if isinstance(robot_x, np.ndarray):
        obs = np.empty((robot_x.shape[0], OBS_SIZE), dtype=np.float64)
        obs[:, :7] = np.stack([robot_x, robot_y, robot_theta, object_x, object_y, goal_x, goal_y], axis=1)
        obs[:, 7:] = _ONE_HOT[mode]
        return obs
    m = _ONE_HOT[mode]
    return np.array(
        (robot_x, robot_y, robot_theta, object_x, object_y, goal_x, goal_y, m[0], m[1], m[2]), dtype=np.float64
    )


class DecodedState(NamedTuple):
    """World state decoded from a batch of observations; every field has shape (N,)."""

    robot_x: np.ndarray
    robot_y: np.ndarray
    robot_theta: np.ndarray
    object_x: np.ndarray
    object_y: np.ndarray
    goal_x: np.ndarray
    goal_y: np.ndarray
    mode: np.ndarray  # int64: APPROACH, PUSH or REPUSH


def decode(observation: Any) -> DecodedState:
    """Decode one observation (10,) or a batch (N, 10), N >= 0, as every policy reads it.

    ValueError, the same for every policy, on a wrong shape, a non-numeric or non-finite value,
    or mode columns that are not one-hot.
    """
    try:
        obs = np.asarray(observation, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"observation must be numeric, of shape ({OBS_SIZE},) or (N, {OBS_SIZE}): {exc}") from None
    if obs.ndim == 1:
        obs = obs[None, :]
    if obs.ndim != 2 or obs.shape[1] != OBS_SIZE:
        raise ValueError(f"observation must have shape ({OBS_SIZE},) or (N, {OBS_SIZE}), got {np.shape(observation)}")
    bad = ~np.isfinite(obs).all(axis=1)
    if bad.any():
        rows = np.flatnonzero(bad)[:10].tolist()
        raise ValueError(f"observation has non-finite values (NaN or inf) in row(s) {rows}")
    modes = obs[:, _MODE_COLUMNS]
    bad = ~(((modes == 0.0) | (modes == 1.0)).all(axis=1) & (modes.sum(axis=1) == 1.0))
    if bad.any():
        raise ValueError(f"observation's mode columns are not one-hot in row(s) {np.flatnonzero(bad)[:10].tolist()}")
    return DecodedState(
        robot_x=obs[:, 0],
        robot_y=obs[:, 1],
        robot_theta=obs[:, 2],
        object_x=obs[:, 3],
        object_y=obs[:, 4],
        goal_x=obs[:, 5],
        goal_y=obs[:, 6],
        mode=np.argmax(modes, axis=1).astype(np.int64),
    )
