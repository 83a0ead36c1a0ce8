"""The random scenario's compiled sampler against the Python rejection sampler it replaced.

``_sample_random`` and the vector env's ``_random_rows`` run the compiled rejection sampler,
which draws from each generator through its bit generator's ``next_double``; the reference
below is the Python code of commit 6128f30 (``rng.random(k)`` per try). The same generator must
give the same starts and be left at the same position.
"""

from __future__ import annotations

import math
from collections.abc import Iterator

import numpy as np
import pytest

from pushenv.env import check_start
from pushenv.physics import PhysicsParams
from pushenv.scenarios import (
    GOAL_MARGIN,
    MAX_TRIES,
    MIN_GAP,
    MIN_OBJECT_GOAL,
    OBJECT_MARGIN,
    ROBOT_MARGIN,
    SCENARIOS,
    Start,
    _random_rows,
    _sample_random,
    pre_push_pose,
)

PARAMS = PhysicsParams()


def reference_pre_push_pose(obj, goal, params, standoff=0.0):
    ux, uy = goal[0] - obj[0], goal[1] - obj[1]
    norm = math.sqrt(ux * ux + uy * uy)
    ux, uy = ux / norm, uy / norm
    back = params.contact_distance + standoff
    return (obj[0] - back * ux, obj[1] - back * uy, math.atan2(uy, ux))


def reference_sample_random(rng, fixed, params):
    def inside(point, margin):
        hi = params.workspace_size - margin
        return margin <= point[0] <= hi and margin <= point[1] <= hi

    def uniform_point(draws: Iterator[float], margin):
        lo, hi = margin, params.workspace_size - margin
        return (lo + (hi - lo) * next(draws), lo + (hi - lo) * next(draws))

    def distance(a, b):
        return math.sqrt((a[0] - b[0]) ** 2 + (a[1] - b[1]) ** 2)

    free = {name for name in ("robot", "object", "goal") if name not in fixed}
    n_draws = 2 * ("goal" in free) + 2 * ("object" in free) + 3 * ("robot" in free)
    for _ in range(MAX_TRIES):
        draws = iter(rng.random(n_draws).tolist())
        goal = fixed["goal"] if "goal" in fixed else uniform_point(draws, GOAL_MARGIN)
        obj = fixed["object"] if "object" in fixed else uniform_point(draws, OBJECT_MARGIN)
        if "robot" in fixed:
            robot = fixed["robot"]
        else:
            rx, ry = uniform_point(draws, ROBOT_MARGIN)
            robot = (rx, ry, -math.pi + (math.pi - -math.pi) * next(draws))
        if free & {"object", "goal"}:
            if distance(obj, goal) < MIN_OBJECT_GOAL:
                continue
            if not inside(reference_pre_push_pose(obj, goal, params)[:2], ROBOT_MARGIN):
                continue
        if free & {"robot", "object"} and distance(robot, obj) < params.contact_distance + MIN_GAP:
            continue
        return Start(robot=robot, object=obj, goal=goal)
    raise ValueError("no start")


FIXED = [
    {},
    {"goal": (200.0, 200.0)},
    {"robot": (70.0, 70.0, 0.7)},
    {"object": (120.0, 130.0)},
    {"goal": (30.0, 40.0), "object": (100.0, 100.0)},
    {"robot": (125.0, 125.0, 3.5), "goal": (200.0, 50.0)},
    {"robot": (10.0, 10.0, 0.0), "object": (180.0, 170.0)},
    {"robot": (10.0, 10.0, 0.0), "object": (180.0, 170.0), "goal": (20.0, 30.0)},
]


@pytest.mark.parametrize("fixed", FIXED, ids=lambda f: "+".join(sorted(f)) or "none")
def test_compiled_sampler_gives_the_python_samplers_starts_and_generator_position(fixed):
    for seed in range(300):
        ours, theirs = np.random.default_rng(seed), np.random.default_rng(seed)
        for _ in range(4):
            assert _sample_random(ours, fixed, PARAMS) == reference_sample_random(theirs, fixed, PARAMS)
        assert ours.random() == theirs.random()


BIT_GENERATORS = (np.random.PCG64, np.random.PCG64DXSM, np.random.MT19937, np.random.Philox, np.random.SFC64)


@pytest.mark.parametrize("fixed", FIXED[:4], ids=lambda f: "+".join(sorted(f)) or "none")
def test_one_call_for_many_generators_draws_each_as_the_python_sampler(fixed):
    """Row j from generator j, each of any numpy bit generator, left where the reference leaves it."""
    ours = [np.random.Generator(BIT_GENERATORS[j % 5](j)) for j in range(40)]
    theirs = [np.random.Generator(BIT_GENERATORS[j % 5](j)) for j in range(40)]
    rows = _random_rows(ours, fixed, PARAMS)
    assert rows.shape == (40, 7)
    for row, rng in zip(rows.tolist(), theirs):
        start = reference_sample_random(rng, fixed, PARAMS)
        assert tuple(row) == (*start.robot, *start.object, *start.goal)
    assert [g.random() for g in ours] == [g.random() for g in theirs]
    assert np.array_equal(
        SCENARIOS["random"].sample_many(theirs[:3], fixed, PARAMS), _random_rows(ours[:3], fixed, PARAMS)
    )


def test_a_row_without_a_start_stops_the_batch_before_the_next_generator_draws():
    impossible = {"robot": (10.0, 10.0, 0.0), "object": (200.0, 200.0)}  # the robot cannot be behind it
    rngs = [np.random.default_rng(s) for s in range(3)]
    with pytest.raises(ValueError, match="no solvable random start"):
        _random_rows(rngs, impossible, PARAMS)
    first = np.random.default_rng(0)
    first.random(2 * MAX_TRIES)  # each try draws the goal's two coordinates
    assert rngs[0].random() == first.random()
    assert rngs[1].random() == np.random.default_rng(1).random()  # not drawn from


def test_pre_push_pose_matches_the_python_formula():
    rng = np.random.default_rng(0)
    for _ in range(2000):
        obj, goal = tuple(rng.uniform(0, 250, 2)), tuple(rng.uniform(0, 250, 2))
        standoff = float(rng.uniform(0, 5))
        assert pre_push_pose(obj, goal, PARAMS, standoff) == reference_pre_push_pose(obj, goal, PARAMS, standoff)


def test_impossible_fixed_options_are_rejected_with_the_constraints_named():
    with pytest.raises(ValueError, match="no solvable random start"):
        _sample_random(np.random.default_rng(0), {"robot": (10.0, 10.0, 0.0), "object": (200.0, 200.0)}, PARAMS)


def test_check_start_rejects_overlaps_and_objects_in_the_goal_at_the_same_bounds():
    d = PARAMS.contact_distance
    check_start(Start((100.0, 100.0, 0.0), (100.0 + d - 0.9e-6, 100.0), (200.0, 200.0)), PARAMS)  # tolerated
    with pytest.raises(ValueError, match=r"overlap: centres 39\.000 mm apart"):
        check_start(Start((100.0, 100.0, 0.0), (139.0, 100.0), (200.0, 200.0)), PARAMS)
    check_start(Start((100.0, 100.0, 0.0), (210.0 + 1e-9, 200.0), (200.0, 200.0)), PARAMS)  # just outside
    with pytest.raises(ValueError, match="inside the goal square"):
        check_start(Start((100.0, 100.0, 0.0), (210.0, 190.0), (200.0, 200.0)), PARAMS)  # on the boundary
