"""The agents' observation transform: egocentric, normalized features from the env's raw state.

The env observes the absolute state (``pushenv.observation``: robot x, y, theta [mm, rad],
object x, y, goal x, y [mm], 3 mode flags). A network learns far faster from what matters to a
pusher: where the object and the goal are *relative to the robot's heading*, scaled to about
[-1, 1]. This function is the features extractor of the agents' SB3 policies
(``pushenv_agents.extractor``): the models observe the env's own observation, in training, in
``pushenv_agents.load_agent`` and in plain SB3 alike.

=====  ==============  =============================================================  ========
index  name            definition (W = workspace size, 250 mm; robot frame: x ahead)   range
=====  ==============  =============================================================  ========
0      object_ahead    object - robot, along the heading / W                          [-1.4, 1.4]
1      object_left     object - robot, to the left of the heading / W                 [-1.4, 1.4]
2      goal_ahead      goal - robot, along the heading / W                            [-1.4, 1.4]
3      goal_left       goal - robot, to the left / W                                  [-1.4, 1.4]
4      push_ahead      goal - object, along the heading / W                           [-1.4, 1.4]
5      push_left       goal - object, to the left / W                                 [-1.4, 1.4]
6      cos_phi         cos of the object's bearing phi from the heading               [-1, 1]
7      sin_phi         sin of phi                                                     [-1, 1]
8      cos_psi         cos of the object-to-goal direction psi from the heading       [-1, 1]
9      sin_psi         sin of psi                                                     [-1, 1]
10     gap             robot-object surface gap (centre distance - 40 mm) / W         [-0.2, 1.6]
11     object_to_goal  object-goal centre distance / W                                [0, 1.6]
12     prepush_ahead   pre-push point - robot, along the heading / W                  [-1.6, 1.6]
13     prepush_left    pre-push point - robot, to the left / W                        [-1.6, 1.6]
14     robot_x         2 robot_x / W - 1 (absolute: distance to the walls)            [-1, 1]
15     robot_y         2 robot_y / W - 1                                              [-1, 1]
16     cos_theta       cos of the robot heading                                       [-1, 1]
17     sin_theta       sin of the robot heading                                       [-1, 1]
18     object_x        2 object_x / W - 1                                             [-1, 1]
19     object_y        2 object_y / W - 1                                             [-1, 1]
20     mode_approach   the env's mode flags, unchanged                                {0, 1}
21     mode_push                                                                      {0, 1}
22     mode_repush                                                                    {0, 1}
=====  ==============  =============================================================  ========

The pre-push point is where the robot centre sits touching the object from behind,
40 mm from the object centre on the goal-object line, on the far side from the goal.

Ranges are those of states inside the workspace; the last observation of a failed episode may
exceed them slightly (the box is declared with slack, [-2, 2] for positions). They are
computed in float64 from the observation as given (the env's float32 observation is cast to
float64 first, exactly), then rounded to float32, SB3's network dtype.
"""

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np
from gymnasium import spaces

from pushenv.observation import INDEX, OBS_SIZE, decode
from pushenv.physics import PhysicsParams

FEATURE_NAMES = (
    "object_ahead",
    "object_left",
    "goal_ahead",
    "goal_left",
    "push_ahead",
    "push_left",
    "cos_phi",
    "sin_phi",
    "cos_psi",
    "sin_psi",
    "gap",
    "object_to_goal",
    "prepush_ahead",
    "prepush_left",
    "robot_x",
    "robot_y",
    "cos_theta",
    "sin_theta",
    "object_x",
    "object_y",
    "mode_approach",
    "mode_push",
    "mode_repush",
)
N_FEATURES = len(FEATURE_NAMES)
MODE0 = INDEX["mode_approach"]  # the first of the three mode columns
assert [INDEX[k] for k in ("robot_x", "robot_y", "robot_theta", "object_x", "object_y", "goal_x", "goal_y")] == [
    *range(7)
], "the kernel reads the observation's first seven columns as robot x, y, theta, object x, y, goal x, y"
DEFAULT_PARAMS = PhysicsParams()  # built once: the networks call egocentric_features on every batch
FEATURE_BOUND = 2.0  # declared |feature| bound, with slack for a failed episode's last step (see above)


def egocentric_features(observation: Any, params: PhysicsParams | None = None) -> np.ndarray:
    """Features (N, 23) float32 from raw observations (N, 10), or (23,) from one (10,), of any
    real dtype (cast to float64, exactly, before computing).

    One compiled pass over the rows (``_features``: the networks call this on every batch, and
    ~30 numpy calls cost ~1 ms a batch). A malformed observation gets ``decode``'s ValueError,
    the same as every policy's.
    """
    params = params or DEFAULT_PARAMS
    obs = np.asarray(observation, dtype=np.float64) if isinstance(observation, np.ndarray) else None
    if obs is None or obs.ndim not in (1, 2) or obs.shape[-1] != OBS_SIZE:
        decode(observation)  # raises for what cannot be an observation
        obs = np.asarray(observation, dtype=np.float64)
    single = obs.ndim == 1
    rows = np.ascontiguousarray(obs.reshape(-1, OBS_SIZE))
    feats = np.empty((rows.shape[0], N_FEATURES), dtype=np.float32)
    if _features(rows, float(params.workspace_size), float(params.contact_distance), FEATURE_BOUND, feats) >= 0:
        decode(rows)  # a non-finite value or mode flags that are not one-hot: decode's error
        raise AssertionError("the feature kernel and decode disagree on an observation")  # pragma: no cover
    return feats[0] if single else feats


@numba.njit(cache=True, fastmath=False, nogil=True)
def _features(obs: np.ndarray, w: float, d: float, bound: float, out: np.ndarray) -> int:  # pragma: no cover
    """Fill ``out`` (N, 23) from ``obs`` (N, 10); the first malformed row's index, or -1."""
    for i in range(obs.shape[0]):
        for j in range(OBS_SIZE):
            if not math.isfinite(obs[i, j]):
                return i
        m0, m1, m2 = obs[i, MODE0], obs[i, MODE0 + 1], obs[i, MODE0 + 2]
        for m in (m0, m1, m2):
            if m != 0.0 and m != 1.0:
                return i
        if m0 + m1 + m2 != 1.0:
            return i
        rx, ry, th = obs[i, 0], obs[i, 1], obs[i, 2]
        ox, oy, gx, gy = obs[i, 3], obs[i, 4], obs[i, 5], obs[i, 6]
        c, sn = math.cos(th), math.sin(th)
        ro_x, ro_y = ox - rx, oy - ry
        og_x, og_y = gx - ox, gy - oy
        obj_a, obj_l = c * ro_x + sn * ro_y, -sn * ro_x + c * ro_y
        goal_a, goal_l = c * (gx - rx) + sn * (gy - ry), -sn * (gx - rx) + c * (gy - ry)
        push_a, push_l = c * og_x + sn * og_y, -sn * og_x + c * og_y
        phi = math.atan2(obj_l, obj_a)
        psi = math.atan2(push_l, push_a)
        centre_distance = math.hypot(ro_x, ro_y)
        og_dist = math.hypot(og_x, og_y)
        back = d / max(og_dist, 1e-9)  # pre-push point: object - 40 mm x unit(goal - object)
        values = (
            obj_a / w, obj_l / w, goal_a / w, goal_l / w, push_a / w, push_l / w,
            math.cos(phi), math.sin(phi), math.cos(psi), math.sin(psi),
            (centre_distance - d) / w, og_dist / w,
            (obj_a - back * push_a) / w, (obj_l - back * push_l) / w,
            2 * rx / w - 1, 2 * ry / w - 1, c, sn, 2 * ox / w - 1, 2 * oy / w - 1,
            m0, m1, m2,
        )  # fmt: skip
        for j in range(N_FEATURES):
            v = np.float32(values[j])
            out[i, j] = min(max(v, np.float32(-bound)), np.float32(bound))
    return -1


def feature_space() -> spaces.Box:
    """The Box the features live in (float32, [-2, 2]^23)."""
    return spaces.Box(-FEATURE_BOUND, FEATURE_BOUND, shape=(N_FEATURES,), dtype=np.float32)
