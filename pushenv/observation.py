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
episode, hence the 100 mm of slack in their bounds. One step is at most about 19 mm of wheel
travel with the default physics, but wheel slip is Gaussian and the bodies' sizes are
parameters, so a rare step of large slip, or a long axle turning in place, can travel farther:
the last observation of an ended episode has its positions clipped to the slack
(``position_bounds``, ``_kernels.clip_ended_positions``), so that every observation lies in the
space; the info keeps the exact state.

The observation is float32 (``OBSERVATION_DTYPE``), the dtype of the discrete-action envs of
the ecosystem (CartPole, LunarLander), so that libraries which store observations in their
space's dtype (CleanRL's DQN buffer) work unchanged; the world state behind it stays float64,
and the info's ``robot``, ``object`` and ``goal`` hold it exactly. Every column is the state's
value rounded to the nearest float32 (positions to within 1.6e-5 mm up to 350 mm, the heading to
within 1.2e-7 rad). The bounds are the table's rounded to the nearest float32 too
(``observation_space``): rounding is monotone, so a state within the table's bounds rounds to
an observation within the space's (pi rounds up to 3.1415927). ``float64`` stays available by
an explicit ``observation_dtype=np.float64`` on the envs (``check_dtype``). ``decode`` reads
either dtype and returns float64 arrays of the values it was given.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np
from gymnasium import spaces

APPROACH, PUSH, REPUSH = 0, 1, 2
MODE_NAMES = ("approach", "push", "repush")
POSITION_SLACK = 100.0  # [mm]
OBSERVATION_DTYPE = np.dtype(np.float32)  # the envs' default observation dtype
OBSERVATION_DTYPES = (np.dtype(np.float32), np.dtype(np.float64))  # the dtypes the envs accept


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
POSITION_COLUMNS = [INDEX[name] for name in ("robot_x", "robot_y", "object_x", "object_y")]


def check_dtype(dtype: Any) -> np.dtype[Any]:
    """``dtype`` as a numpy dtype if it is float32 or float64 (the dtypes an observation may
    have); ValueError naming ``observation_dtype`` otherwise."""
    try:
        checked = np.dtype(dtype)
    except TypeError:
        checked = None
    if dtype is None or checked not in OBSERVATION_DTYPES:
        raise ValueError(f"observation_dtype must be numpy.float32 (the default) or numpy.float64, got {dtype!r}")
    return checked


def observation_space(workspace_size: float | None = None, dtype: Any = OBSERVATION_DTYPE) -> spaces.Box:
    """The observation's Box: the table's bounds (``fields``) rounded to the nearest ``dtype``
    (float32 by default; float64 is exact)."""
    dt = check_dtype(dtype)
    table = fields(workspace_size)
    low = np.array([f.low for f in table], dtype=np.float64).astype(dt)
    high = np.array([f.high for f in table], dtype=np.float64).astype(dt)
    return spaces.Box(low=low, high=high, dtype=dt)


def position_bounds(space: spaces.Space[Any]) -> tuple[float, float]:
    """(low, high) [mm] that every position column of ``space`` shares: what the last observation
    of an ended episode is clipped to (``_kernels.clip_ended_positions``), since a failure step of
    extreme slip or geometry may leave the workspace by more than ``POSITION_SLACK``."""
    if not isinstance(space, spaces.Box):
        raise TypeError(f"position_bounds needs the observation's Box, got {space!r}")
    lows, highs = {float(space.low[c]) for c in POSITION_COLUMNS}, {float(space.high[c]) for c in POSITION_COLUMNS}
    if len(lows) != 1 or len(highs) != 1:
        raise ValueError(f"the observation's position columns must share their bounds, got {lows} and {highs}")
    return lows.pop(), highs.pop()


_ONE_HOT = np.eye(len(MODE_NAMES), dtype=np.float64)
_MODE_COLUMNS = slice(INDEX["mode_approach"], INDEX["mode_approach"] + len(MODE_NAMES))


def encode(
    robot_x: Any,
    robot_y: Any,
    robot_theta: Any,
    object_x: Any,
    object_y: Any,
    goal_x: Any,
    goal_y: Any,
    mode: Any,
    dtype: Any = OBSERVATION_DTYPE,
) -> np.ndarray:
    """Observation(s) from state components (floats, or arrays of shape (N,) giving (N, 10)),
    each rounded to the nearest ``dtype`` (float32 by default, as the envs give it; float64 keeps
    the state exactly)."""
    dt = check_dtype(dtype)
    if isinstance(robot_x, np.ndarray):
        obs = np.empty((robot_x.shape[0], OBS_SIZE), dtype=dt)
        obs[:, :7] = np.stack([robot_x, robot_y, robot_theta, object_x, object_y, goal_x, goal_y], axis=1)
        obs[:, 7:] = _ONE_HOT[mode]
        return obs
    m = _ONE_HOT[mode]
    return np.array((robot_x, robot_y, robot_theta, object_x, object_y, goal_x, goal_y, m[0], m[1], m[2]), dtype=dt)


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

    Any real dtype (the envs' float32, or float64); the fields are float64 arrays holding the
    observation's values exactly (a float32 observation gives the state rounded to float32).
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
    from pushenv import _kernels as K  # compiled; imported here: that module imports this one

    mode = np.empty(obs.shape[0], dtype=np.int64)
    problem = K.modes_of(obs, mode)  # one compiled pass: the checks below, and each row's mode
    if problem == K.NOT_FINITE:
        rows = np.flatnonzero(~np.isfinite(obs).all(axis=1))[:10].tolist()
        raise ValueError(f"observation has non-finite values (NaN or inf) in row(s) {rows}")
    if problem == K.NOT_ONE_HOT:
        modes = obs[:, _MODE_COLUMNS]
        bad = ~(((modes == 0.0) | (modes == 1.0)).all(axis=1) & (modes.sum(axis=1) == 1.0))
        raise ValueError(f"observation's mode columns are not one-hot in row(s) {np.flatnonzero(bad)[:10].tolist()}")
    return DecodedState(
        robot_x=obs[:, 0],
        robot_y=obs[:, 1],
        robot_theta=obs[:, 2],
        object_x=obs[:, 3],
        object_y=obs[:, 4],
        goal_x=obs[:, 5],
        goal_y=obs[:, 6],
        mode=mode,
    )
