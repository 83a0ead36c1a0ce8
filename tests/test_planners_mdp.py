"""Model consistency: the planners' tables are the simulator's steps (one physics)."""

import math

import numpy as np
import pytest

from pushenv.motions import MIRROR, make_motions
from pushenv.physics import PhysicsParams, contact_state, step_bodies
from pushenv_planners.grid import table1_push_grid
from pushenv_planners.mdp import (
    CONTACT_LOST,
    FAILURE,
    INTERIOR,
    SUCCESS,
    ApproachProblem,
    PushProblem,
    approach_grid,
    build_approach_mdp,
    build_push_mdp,
    classify_approach,
    classify_push,
    goal_push_grid,
    push_coords,
)

P = PhysicsParams()
MOTIONS = make_motions(P)
PUSH_PROBLEMS = {
    "absolute": PushProblem(grid=table1_push_grid(xy_divisions=14, theta_divisions=12, phi_divisions=7)),
    "goal": PushProblem(grid=goal_push_grid(xy_divisions=14, theta_divisions=12, phi_divisions=7), frame="goal"),
}


def _push_states(problem, idx):
    """World states of push-grid nodes: robot pose, object touching at bearing phi, goal."""
    c = problem.grid.node_coords()[idx]
    rx, ry, th, phi = c.T
    d = P.contact_distance
    gx, gy = problem.goal if problem.frame == "absolute" else (0.0, 0.0)
    return rx, ry, th, rx + d * np.cos(th + phi), ry + d * np.sin(th + phi), np.full_like(rx, gx), np.full_like(rx, gy)


@pytest.mark.parametrize("frame", sorted(PUSH_PROBLEMS))
@pytest.mark.parametrize("scheme", ["snap", "interp"])
def test_push_table_equals_the_simulator_step(frame, scheme):
    problem = PUSH_PROBLEMS[frame]
    built = build_push_mdp(problem, scheme, progress=False)
    rng = np.random.default_rng(0)
    idx = rng.choice(problem.grid.size, 400, replace=False)
    rx, ry, th, ox, oy, gx, gy = _push_states(problem, idx)
    seen = set()
    for a in range(len(MOTIONS)):
        r = step_bodies(rx, ry, th, ox, oy, MOTIONS[a, 0], MOTIONS[a, 1], P)  # the env's own step
        _, pushing = contact_state(*r, P)
        status, cost, coords, _ = classify_push(problem, *r, gx, gy, pushing)
        # The table steps one representative per (theta, phi, motion) and translates it, so it
        # may round differently on a tie: a successor exactly on the push-mode edge |phi| = 30 deg.
        edge = np.abs(np.abs(coords[:, 3]) - P.push_half_angle) < 1e-9
        np.testing.assert_array_equal(built.status[idx, a][~edge], status[~edge])
        np.testing.assert_allclose(built.mdp.costs[idx, a][~edge], cost[~edge])
        status[edge] = built.status[idx, a][edge]
        seen.update(status.tolist())
        live = (status == INTERIOR) & ~edge
        succ = built.mdp.successors[:, idx, a]
        assert np.all(succ[:, (status != INTERIOR) & ~edge] == problem.grid.size)  # terminal: the sink
        if scheme == "snap":
            # Equal nearest nodes, except where a coordinate sits on a rounding tie.
            pos = np.stack([ax.position(coords[live, i]) for i, ax in enumerate(problem.grid.axes)], 1)
            tie = (np.abs(pos - np.floor(pos) - 0.5) < 1e-6).any(axis=1)
            np.testing.assert_array_equal(succ[0, live][~tie], problem.grid.snap(coords[live])[~tie])
        else:
            corners, weights = problem.grid.interpolation(coords[live], "kuhn")
            v = np.random.default_rng(a).normal(size=problem.grid.size + 1)
            table = (v[succ[:, live]] * built.mdp.weights[:, idx, a][:, live]).sum(axis=0)
            np.testing.assert_allclose(table, (v[corners] * weights).sum(axis=1), atol=1e-5)
    assert {INTERIOR, CONTACT_LOST, FAILURE} <= seen


def test_paper_goal_is_reachable_in_the_table():
    built = build_push_mdp(PUSH_PROBLEMS["absolute"], "snap", progress=False)
    assert (built.status == SUCCESS).any()


@pytest.mark.parametrize("scheme", ["snap", "interp"])
def test_approach_table_equals_the_simulator_step(scheme):
    problem = ApproachProblem(grid=approach_grid(extent=120.0, xy_divisions=25, theta_divisions=12))
    built = build_approach_mdp(problem, scheme, progress=False)
    rng = np.random.default_rng(1)
    idx = rng.choice(problem.grid.size, 600, replace=False)
    x, y, th = problem.grid.node_coords()[idx].T
    zero = np.zeros_like(x)
    for a in range(len(MOTIONS)):
        rx, ry, th1, ox, oy = step_bodies(x, y, th, zero, zero, MOTIONS[a, 0], MOTIONS[a, 1], P)
        coords = np.stack([rx, ry, np.mod(th1, 2 * math.pi)], 1)
        status, cost = classify_approach(problem, coords, np.hypot(ox, oy) > 1e-6)
        terminal = built.terminal_states[idx]
        np.testing.assert_array_equal(built.status[idx, a][~terminal], status[~terminal])
        np.testing.assert_allclose(built.mdp.costs[idx, a][~terminal], cost[~terminal])
    # Shoving exists (states overlapping or driving into the object) and so does the target.
    assert (built.status == FAILURE).any() and built.terminal_states.sum() == 2  # touching and 10 mm short


def test_motions_are_mirror_symmetric_which_the_goal_frame_fold_relies_on():
    rng = np.random.default_rng(3)
    n = 200
    rx, ry = rng.uniform(-100, 0, n), rng.uniform(-100, 0, n)
    th, phi = rng.uniform(-math.pi, math.pi, n), rng.uniform(-0.5, 0.5, n)
    ox, oy = rx + 40 * np.cos(th + phi), ry + 40 * np.sin(th + phi)
    for a in range(len(MOTIONS)):
        m = MIRROR[a]
        r = step_bodies(rx, ry, th, ox, oy, MOTIONS[a, 0], MOTIONS[a, 1], P)
        # Reflect across the x axis (y -> -y, theta -> -theta) and take the mirrored motion.
        s = step_bodies(rx, -ry, -th, ox, -oy, MOTIONS[m, 0], MOTIONS[m, 1], P)
        np.testing.assert_allclose(s[0], r[0], atol=1e-9)
        np.testing.assert_allclose(s[1], -r[1], atol=1e-9)
        np.testing.assert_allclose(np.cos(s[2]), np.cos(-r[2]), atol=1e-9)
        np.testing.assert_allclose(np.sin(s[2]), np.sin(-r[2]), atol=1e-9)
        np.testing.assert_allclose(s[3], r[3], atol=1e-9)
        np.testing.assert_allclose(s[4], -r[4], atol=1e-9)


def test_goal_frame_folds_into_the_quadrant_with_parity():
    problem = PUSH_PROBLEMS["goal"]
    c, parity = push_coords(
        problem, [130.0, 70.0], [120.0, 70.0], [0.3, 0.3], [170.0, 110.0], [120.0, 70.0], [100.0, 100.0], [100.0, 100.0]
    )
    assert np.all(c[:, :2] <= 0)
    assert parity.tolist() == [False, False]  # two reflections, then none
    c1, p1 = push_coords(problem, [130.0], [70.0], [0.3], [170.0], [70.0], [100.0], [100.0])
    assert c1[0, 0] == pytest.approx(-30.0) and p1.tolist() == [True]
    assert c1[0, 2] == pytest.approx(math.pi - 0.3)
