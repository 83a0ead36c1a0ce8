"""The agents' observation transform: egocentric, normalized features from the env's raw state.

The env observes the absolute state (``pushenv.observation``: robot x, y, theta [mm, rad],
object x, y, goal x, y [mm], 3 mode flags). A network learns far faster from what matters to a
pusher: where the object and the goal are *relative to the robot's heading*, scaled to about
[-1, 1]. This function is the features extractor of the agents' SB3 policies
(``agents.extractor``): the models observe the env's own observation, in training, in
``agents.load_agent`` and in plain SB3 alike.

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
exceed them slightly (the box is declared with slack, [-2, 2] for positions). The features are
float32, SB3's network dtype.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces

from pushenv.observation import decode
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
FEATURE_BOUND = 2.0  # declared |feature| bound, with slack for a failed episode's last step (see above)


def egocentric_features(observation: Any, params: PhysicsParams | None = None) -> np.ndarray:
    """Features (N, 23) float32 from raw observations (N, 10), or (23,) from one (10,)."""
    params = params or PhysicsParams()
    single = np.ndim(observation) == 1
    s = decode(observation)
    w = params.workspace_size
    c, sn = np.cos(s.robot_theta), np.sin(s.robot_theta)

    def to_robot_frame(dx: np.ndarray, dy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return c * dx + sn * dy, -sn * dx + c * dy

    ro_x, ro_y = s.object_x - s.robot_x, s.object_y - s.robot_y
    og_x, og_y = s.goal_x - s.object_x, s.goal_y - s.object_y
    obj_a, obj_l = to_robot_frame(ro_x, ro_y)
    goal_a, goal_l = to_robot_frame(s.goal_x - s.robot_x, s.goal_y - s.robot_y)
    push_a, push_l = to_robot_frame(og_x, og_y)
    phi = np.arctan2(obj_l, obj_a)
    psi = np.arctan2(push_l, push_a)
    centre_distance = np.hypot(ro_x, ro_y)
    og_dist = np.hypot(og_x, og_y)
    back = params.contact_distance / np.maximum(og_dist, 1e-9)  # pre-push point: object - 40 mm x unit(goal - object)
    pre_a, pre_l = obj_a - back * push_a, obj_l - back * push_l
    mode_flags = np.eye(3)[s.mode]
    feats = np.column_stack(
        [
            obj_a / w,
            obj_l / w,
            goal_a / w,
            goal_l / w,
            push_a / w,
            push_l / w,
            np.cos(phi),
            np.sin(phi),
            np.cos(psi),
            np.sin(psi),
            (centre_distance - params.contact_distance) / w,
            og_dist / w,
            pre_a / w,
            pre_l / w,
            2 * s.robot_x / w - 1,
            2 * s.robot_y / w - 1,
            c,
            sn,
            2 * s.object_x / w - 1,
            2 * s.object_y / w - 1,
            mode_flags,
        ]
    ).astype(np.float32)
    np.clip(feats, -FEATURE_BOUND, FEATURE_BOUND, out=feats)
    return feats[0] if single else feats


def feature_space() -> spaces.Box:
    """The Box the features live in (float32, [-2, 2]^23)."""
    return spaces.Box(-FEATURE_BOUND, FEATURE_BOUND, shape=(N_FEATURES,), dtype=np.float32)
