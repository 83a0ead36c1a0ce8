"""The renderer: the picture of a state is exactly its definition, drawn fast.

The definition: a pixel takes a shape's colour when its centre (world mm) lies in the shape,
shapes drawn goal, robot, heading, object, on a white workspace inside a grey margin. The
oracle below evaluates that on every pixel of the frame; ``draw_state`` must match it bit for
bit on states in the middle, at the walls, across the margin, off the canvas and on pixel
boundaries, for the default and for other ``PhysicsParams``.
"""

import math

import gymnasium as gym
import numpy as np
import pytest

import pushenv
from pushenv.physics import PhysicsParams
from pushenv.render import (
    BACKGROUND,
    GOAL,
    HEADING,
    MARGIN_MM,
    MODE_COLOURS,
    OBJECT,
    OUTSIDE,
    PIXELS_PER_MM,
    draw_state,
)


def oracle(robot, obj, goal, mode, params):
    """Every pixel tested against every shape (the definition, slowly)."""
    side = int(round((params.workspace_size + 2 * MARGIN_MM) * PIXELS_PER_MM))
    c = (np.arange(side) + 0.5) / PIXELS_PER_MM - MARGIN_MM
    wx, wy = c[None, :], c[::-1][:, None]
    img = np.empty((side, side, 3), dtype=np.uint8)
    img[:] = OUTSIDE
    size = params.workspace_size
    img[(wx >= 0) & (wx <= size) & (wy >= 0) & (wy <= size)] = BACKGROUND
    half = 0.5 * params.goal_size
    img[(np.abs(wx - goal[0]) <= half) & (np.abs(wy - goal[1]) <= half)] = GOAL
    x, y, th = robot
    img[(wx - x) ** 2 + (wy - y) ** 2 <= params.robot_radius**2] = MODE_COLOURS.get(mode, MODE_COLOURS[0])
    tip = 0.9 * params.robot_radius
    dx, dy = (x + tip * math.cos(th)) - x, (y + tip * math.sin(th)) - y  # the tip's offset as drawn
    t = np.clip(((wx - x) * dx + (wy - y) * dy) / (dx * dx + dy * dy), 0.0, 1.0)
    img[(wx - x - t * dx) ** 2 + (wy - y - t * dy) ** 2 <= 1.5**2] = HEADING
    img[(wx - obj[0]) ** 2 + (wy - obj[1]) ** 2 <= params.object_radius**2] = OBJECT
    return img


def sample_states(seed, n, size):
    rng = np.random.default_rng(seed)
    states = []
    for k in range(n):
        r = rng.uniform(-30, size + 30, 2)
        o = rng.uniform(-30, size + 30, 2)
        g = rng.uniform(-30, size + 30, 2)
        theta = float(rng.uniform(-7, 7))
        states.append(
            ((float(r[0]), float(r[1]), theta), (float(o[0]), float(o[1])), (float(g[0]), float(g[1])), k % 4)
        )
    # Centres on pixel boundaries and pixel centres: the <= ties of the masks.
    for k in range(n):
        x, y = 0.5 * int(rng.integers(-10, 2 * size + 10)), 0.25 + 0.5 * int(rng.integers(0, 2 * size))
        th = float(rng.choice([0.0, math.pi / 2, math.pi / 4, -math.pi]))
        states.append(((x, y, th), (y, x), (x + 0.05 * size, y), k % 3))
    # Walls, corners and far off the canvas.
    for x, y in [(0, 0), (size, size), (0, size), (size, 0), (-MARGIN_MM, 0.5 * size), (size + 40, -40), (1e6, -1e6)]:
        states.append(((float(x), float(y), 1.0), (float(x) + 20, float(y) - 30), (float(x), float(y)), 1))
    return states


@pytest.mark.parametrize(
    "params",
    [PhysicsParams(), PhysicsParams(workspace_size=100.0, robot_radius=10.0, object_radius=7.5, goal_size=13.0)],
    ids=["default", "small"],
)
def test_frames_match_the_per_pixel_definition(params):
    for robot, obj, goal, mode in sample_states(0, 40, params.workspace_size):
        frame = draw_state(robot, obj, goal, mode, params)
        expected = oracle(robot, obj, goal, mode, params)
        assert frame.shape == expected.shape and frame.dtype == np.uint8
        assert np.array_equal(frame, expected), (robot, obj, goal, mode)


def test_frames_of_real_episodes_match_the_definition():
    env = gym.make(pushenv.ENV_ID, scenario="noisy", render_mode="rgb_array")
    env.reset(seed=3)
    rng = np.random.default_rng(3)
    for _ in range(40):
        _, _, terminated, truncated, info = env.step(int(rng.integers(0, pushenv.N_MOTIONS)))
        u = env.unwrapped
        mode = pushenv.MODE_NAMES.index(info["mode"])
        expected = oracle(info["robot"], info["object"], info["goal"], mode, u.params)
        assert np.array_equal(env.render(), expected)
        if terminated or truncated:
            env.reset()


def test_each_frame_is_a_new_array_and_leaves_no_trace():
    params = PhysicsParams()
    empty = draw_state((-1e6, -1e6, 0.0), (-1e6, -1e6), (-1e6, -1e6), 0, params)
    assert {tuple(c) for c in empty.reshape(-1, 3)} == {BACKGROUND, OUTSIDE}
    first = draw_state((100.0, 100.0, 0.5), (150.0, 150.0), (200.0, 200.0), 1, params)
    kept = first.copy()
    first[:] = 0  # a caller may write into its frame
    second = draw_state((100.0, 100.0, 0.5), (150.0, 150.0), (200.0, 200.0), 1, params)
    assert np.array_equal(second, kept)
    assert np.array_equal(draw_state((-1e6, -1e6, 0.0), (-1e6, -1e6), (-1e6, -1e6), 0, params), empty)


def test_non_finite_positions_draw_nothing():
    params = PhysicsParams()
    frame = draw_state((math.nan, 10.0, 0.0), (math.inf, 0.0), (100.0, math.nan), 1, params)
    assert {tuple(c) for c in frame.reshape(-1, 3)} == {BACKGROUND, OUTSIDE}


def test_bench_measures_render_fps_against_cartpole():
    pytest.importorskip("pygame")  # CartPole-v1 draws with pygame
    import argparse

    from scripts.bench import render_fps

    (row,) = render_fps(argparse.Namespace(quick=True, scenario="random", repeats=1))
    assert row.target == 1.0 and row.ratio is not None and row.ratio > 0
    assert float(row.ours.replace(",", "")) > 0 and float(row.baseline.replace(",", "")) > 0
