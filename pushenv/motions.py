"""The 20 discrete motions of the paper's §5.1 as wheel-speed pairs.

Each motion is held for one step of ``dt`` [s] and is chosen so that one step moves the robot
about one cell of the paper's grid (Table 1: 10 mm, 10 deg):

=====  ===========================  ==============================================
index  motion                       per step
=====  ===========================  ==============================================
0      turn left in place           +10 deg, no translation
1      turn right in place          -10 deg, no translation
2-10   forward arcs                 10 mm of arc, heading change -20, -15, ..., +20 deg
                                    (index 6 is straight ahead; 2 is the hardest right)
11-19  backward arcs                the forward ones reversed: motion 11 + k is motion
                                    2 + k with both wheel speeds negated (10 mm back,
                                    heading change +20, +15, ..., -20 deg)
=====  ===========================  ==============================================

With the default constants (R = 20 mm, L = 50 mm, dt = 1 s) straight ahead is
omega_l = omega_r = 0.5 rad/s; the full table is ``make_motions()``, printed in the env
docstring.
"""

from __future__ import annotations

import math

import numpy as np

from pushenv.params import PhysicsParams

STEP_LENGTH = 10.0  # robot-centre path length of a forward/backward motion [mm]
TURN_STEP = math.radians(10.0)  # heading change of a turn in place [rad]
ARC_TURNS = tuple(math.radians(d) for d in (-20.0, -15.0, -10.0, -5.0, 0.0, 5.0, 10.0, 15.0, 20.0))
N_MOTIONS = 2 + 2 * len(ARC_TURNS)
TURN_LEFT, TURN_RIGHT = 0, 1
FORWARD = tuple(range(2, 2 + len(ARC_TURNS)))
BACKWARD = tuple(range(2 + len(ARC_TURNS), N_MOTIONS))
STRAIGHT = FORWARD[len(ARC_TURNS) // 2]


def wheel_speeds(path_length: float, heading_change: float, params: PhysicsParams) -> tuple[float, float]:
    """(omega_l, omega_r) [rad/s] that move the centre ``path_length`` [mm] and turn by
    ``heading_change`` [rad] in one step of ``params.dt``."""
    v = path_length / params.dt
    w = heading_change / params.dt
    r, half_axle = params.wheel_radius, 0.5 * params.axle_length
    return (v - w * half_axle) / r, (v + w * half_axle) / r


def make_motions(params: PhysicsParams | None = None) -> np.ndarray:
    """The (20, 2) table of (omega_l, omega_r) [rad/s], indexed as in the module docstring."""
    params = params or PhysicsParams()
    rows = [wheel_speeds(0.0, TURN_STEP, params), wheel_speeds(0.0, -TURN_STEP, params)]
    forward = [wheel_speeds(STEP_LENGTH, turn, params) for turn in ARC_TURNS]
    rows += forward
    rows += [(-wl, -wr) for wl, wr in forward]
    table = np.array(rows, dtype=np.float64)
    table.setflags(write=False)
    return table


def mirror_motion(index: int) -> int:
    """The motion that is ``index`` reflected left-right (used by symmetry tests and planners)."""
    if index == TURN_LEFT:
        return TURN_RIGHT
    if index == TURN_RIGHT:
        return TURN_LEFT
    if index in FORWARD:
        return FORWARD[-1 - FORWARD.index(index)]
    return BACKWARD[-1 - BACKWARD.index(index)]


MIRROR = np.array([mirror_motion(i) for i in range(N_MOTIONS)], dtype=np.int64)
