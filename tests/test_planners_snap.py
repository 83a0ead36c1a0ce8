"""The paper's discretization (snapped successors, the cell's action): grid offset, ties, self-loops."""

import math

import numpy as np
import pytest

from pushenv.motions import ARC_TURNS, BACKWARD, FORWARD, MIRROR, N_MOTIONS, STRAIGHT, TURN_LEFT, TURN_RIGHT
from pushenv.scenarios import PAPER_ROBOT
from pushenv_planners.grid import PAPER_THETA_OFFSET, table1_push_grid
from pushenv_planners.mdp import PushProblem, build_push_mdp, goal_push_grid
from pushenv_planners.planner import ACTION_PREFERENCE, SNAP_ACTION_PREFERENCE, action_preference
from pushenv_planners.value_iteration import solve

# A Table-1 resolution grid (10 mm, 10 deg, 5 deg) over a small box, so that the build is fast.
SMALL_TABLE1 = table1_push_grid((0.0, 100.0), (0.0, 100.0), xy_divisions=11)
SMALL_PROBLEM = PushProblem(grid=SMALL_TABLE1, goal=(80.0, 80.0))


def _half_cell(motion: int) -> bool:
    """True for the arcs whose heading change is an odd multiple of 5 deg (half a theta cell)."""
    if motion in (TURN_LEFT, TURN_RIGHT):
        return False
    k = (FORWARD.index(motion) if motion in FORWARD else BACKWARD.index(motion)) % len(ARC_TURNS)
    return round(math.degrees(abs(ARC_TURNS[k]))) % 10 == 5


def test_paper_start_heading_is_a_theta_node():
    theta = table1_push_grid().axes[2]
    assert theta.step == pytest.approx(math.radians(10.0))
    assert np.min(np.abs(theta.nodes - PAPER_ROBOT[2])) < 1e-12
    assert theta.nodes[0] == pytest.approx(PAPER_THETA_OFFSET)
    # The goal frame (any goal direction) keeps nodes at 0, 10, ... deg.
    assert goal_push_grid().axes[2].nodes[0] == 0.0
    assert table1_push_grid(theta_offset=0.0).axes[2].nodes[0] == 0.0
    with pytest.raises(ValueError, match="theta_offset"):
        table1_push_grid(theta_offset=float("nan"))


def test_snap_preference_puts_half_cell_arcs_last_and_is_mirror_symmetric():
    order = SNAP_ACTION_PREFERENCE
    assert sorted(order.tolist()) == list(range(N_MOTIONS))
    half = np.array([_half_cell(int(a)) for a in order])
    assert half.sum() == 8 and not half[:12].any() and half[12:].all()
    assert order[0] == STRAIGHT
    # Pairs of mirror motions are adjacent after straight, so the order favours neither side.
    assert {int(MIRROR[order[1]]), int(order[1])} == {int(order[1]), int(order[2])}
    assert action_preference("snap") is SNAP_ACTION_PREFERENCE
    assert action_preference("interp") is ACTION_PREFERENCE


def test_snapped_push_mdp_has_no_self_loops():
    """Every motion leaves its cell (a 10 mm step moves >= 7.07 mm along x or y; a turn is 10 deg)."""
    built = build_push_mdp(SMALL_PROBLEM, "snap", progress=False)
    succ = built.mdp.successors[0]
    assert not np.any(succ == np.arange(SMALL_TABLE1.size)[:, None])


def test_snapped_policy_takes_a_half_cell_arc_only_when_it_is_strictly_better():
    built = build_push_mdp(SMALL_PROBLEM, "snap", progress=False)
    sol = solve(built.mdp, action_order=SNAP_ACTION_PREFERENCE)
    v = np.append(sol.values, 0.0)
    q = built.mdp.costs.astype(np.float64) + v[built.mdp.successors[0]]
    chosen = q[np.arange(q.shape[0]), sol.policy]
    whole = [a for a in range(N_MOTIONS) if not _half_cell(a)]
    best_whole = q[:, whole].min(axis=1)
    half_chosen = np.array([_half_cell(int(a)) for a in sol.policy])
    assert half_chosen.any()  # sometimes a half-cell arc is really better in the model
    assert np.all(chosen[half_chosen] < best_whole[half_chosen] - 1e-9)
    assert np.allclose(chosen, q.min(axis=1))
