"""The compiled physics (numba): one scalar kernel per operation, the same on floats and arrays.

``tests/test_physics.py`` and ``tests/test_vector.py`` check the physics and the float/array
identity of ``step_bodies``; these check what compiling added: ``world_step`` and
``initial_state`` as one kernel, large arrays processed in chunks, broadcasting, Python ints,
spawned processes, no fastmath, and the loud failure without numba.
"""

import math
import multiprocessing
import subprocess
import sys

import numpy as np
import pytest

from pushenv import _kernels, physics
from pushenv.motions import make_motions
from pushenv.physics import PhysicsParams, contact_state, integrate_arc, step_bodies, wrap_angle
from pushenv.scenarios import Start
from pushenv.world import initial_state, world_step

P = PhysicsParams()
MOTIONS = make_motions(P)


def random_worlds(n: int, seed: int) -> tuple[np.ndarray, ...]:
    """States with the object mostly within reach (contact substeps), wheel speeds with slip, slides."""
    rng = np.random.default_rng(seed)
    rx, ry, th = rng.uniform(-5, 255, n), rng.uniform(-5, 255, n), rng.uniform(-4, 4, n)
    ang, dist = rng.uniform(-math.pi, math.pi, n), rng.uniform(38, 60, n)
    ox, oy = rx + dist * np.cos(ang), ry + dist * np.sin(ang)
    gx, gy = ox + rng.uniform(-15, 15, n), oy + rng.uniform(-15, 15, n)
    mode = rng.integers(0, 3, n)
    a = rng.integers(0, len(MOTIONS), n)
    wl, wr = MOTIONS[a, 0] * rng.normal(1, 0.05, n), MOTIONS[a, 1] * rng.normal(1, 0.05, n)
    slide = np.tan(rng.normal(0, 0.1, n))
    return rx, ry, th, ox, oy, gx, gy, mode, wl, wr, slide


def test_world_step_on_arrays_is_world_step_on_each_element():
    rx, ry, th, ox, oy, gx, gy, mode, wl, wr, slide = worlds = random_worlds(2000, 0)
    batch = world_step(rx, ry, th, ox, oy, gx, gy, mode, wl, wr, P, slide)
    assert [v.dtype for v in batch] == [np.float64] * 5 + [np.int64] + [np.bool_] * 4
    assert batch.contact.any() and batch.success.any() and batch.entered_repush.any()
    for i in range(0, 2000, 7):
        alone = world_step(*(v[i].item() for v in worlds[:10]), P, float(slide[i]))
        assert [type(v) for v in alone] == [float] * 5 + [int] + [bool] * 4
        assert tuple(alone) == tuple(v[i].item() for v in batch), i
    # and world_step is its documented composition of the public functions
    bodies = step_bodies(rx, ry, th, ox, oy, wl, wr, P, slide)
    contact, pushing = contact_state(*bodies, P)
    for got, want in zip(batch[:5], bodies):
        assert got.tobytes() == want.tobytes()
    assert np.array_equal(batch.contact, contact)
    assert np.array_equal(batch.mode == 1, pushing)  # PUSH exactly when in push contact
    assert np.array_equal(batch.success, physics.object_in_goal(bodies[3], bodies[4], gx, gy, P))


def test_large_arrays_go_through_the_chunks_element_by_element():
    """More elements than LOOP_CHUNK (the planners step millions of states): chunk edges are exact."""
    n = 2 * physics.LOOP_CHUNK + 123
    rx, ry, th, ox, oy, _, _, _, wl, wr, slide = random_worlds(n, 1)
    batch = step_bodies(rx, ry, th, ox, oy, wl, wr, P, slide)
    assert all(v.shape == (n,) for v in batch)
    edges = [0, physics.LOOP_CHUNK - 1, physics.LOOP_CHUNK, 2 * physics.LOOP_CHUNK, n - 1]
    for i in edges + list(range(5, n, 4999)):
        alone = step_bodies(*(float(v[i]) for v in (rx, ry, th, ox, oy, wl, wr)), P, float(slide[i]))
        assert alone == tuple(float(v[i]) for v in batch), i


def test_scalars_broadcast_against_arrays_without_changing_a_bit():
    """A scalar robot pose against many objects (as the planners' models), in 1-d, 2-d and chunks."""
    n = physics.LOOP_CHUNK + 5
    _, _, _, ox, oy, _, _, _, _, _, _ = random_worlds(n, 2)
    ox, oy = ox - ox.mean() + 100.0, oy - oy.mean() + 100.0
    wl, wr = float(MOTIONS[6, 0]), float(MOTIONS[6, 1])
    mixed = step_bodies(100.0, 100.0, 0.3, ox, oy, wl, wr, P)
    full = step_bodies(*(np.full(n, v) for v in (100.0, 100.0, 0.3)), ox, oy, np.full(n, wl), np.full(n, wr), P)
    for a, b in zip(mixed, full):
        assert a.tobytes() == b.tobytes()
    grid = step_bodies(100.0, 100.0, 0.3, ox[:12].reshape(3, 4), oy[:12].reshape(3, 1, 4)[:, 0], wl, wr, P)
    assert all(v.shape == (3, 4) for v in grid)
    for a, b in zip(grid, full):
        assert a.reshape(-1).tobytes() == b[:12].tobytes()
    r = world_step(np.array(100.0), 100.0, 0.3, 141.0, 100.0, 200.0, 200.0, 0, wl, wr, P)
    assert all(np.shape(v) == () for v in r)
    assert tuple(v.item() for v in r) == tuple(world_step(100.0, 100.0, 0.3, 141.0, 100.0, 200.0, 200.0, 0, wl, wr, P))


def test_empty_arrays_and_python_ints():
    empty = np.empty(0)
    assert all(v.shape == (0,) for v in step_bodies(empty, empty, empty, empty, empty, 0.5, 0.5, P))
    assert wrap_angle(np.empty((0, 3))).shape == (0, 3)
    assert step_bodies(100, 100, 0, 141, 100, 0.5, 0.5, P) == step_bodies(100.0, 100.0, 0.0, 141.0, 100.0, 0.5, 0.5, P)
    assert integrate_arc(0, 0, 0, 1, 1, 2, P) == integrate_arc(0.0, 0.0, 0.0, 1.0, 1.0, 2.0, P)


def test_initial_state_is_its_documented_composition():
    rx, ry, th, ox, oy, gx, gy, *_ = random_worlds(300, 3)
    for i in range(300):
        start = Start((float(rx[i]), float(ry[i]), 3 * float(th[i])), (float(ox[i]), float(oy[i])), (0.0, 0.0))
        s = initial_state(start, P)
        theta = wrap_angle(3 * float(th[i]))
        contact, pushing = contact_state(float(rx[i]), float(ry[i]), theta, float(ox[i]), float(oy[i]), P)
        assert s.robot_theta == theta and s.contact is contact and s.mode == (1 if pushing else 0)
        assert s.success is physics.object_in_goal(float(ox[i]), float(oy[i]), 0.0, 0.0, P)


def _step_in_child(args: tuple[float, ...]) -> tuple[float, ...]:
    return tuple(step_bodies(*args, PhysicsParams()))


def test_spawned_processes_run_the_compiled_physics():
    """The evaluator's workers are spawned: they import (the cached kernels) and step the same."""
    args = (100.0, 100.0, 0.1, 141.0, 101.0, 0.5, 0.52)
    with multiprocessing.get_context("spawn").Pool(1) as pool:
        assert pool.apply(_step_in_child, (args,)) == tuple(step_bodies(*args, P))


def test_kernels_are_ieee_compiled_and_cached():
    for kernel in (_kernels.step_one, _kernels.step_many, _kernels.contact_one, _kernels.wrap_one):
        assert kernel.targetoptions.get("fastmath") in (None, False)  # no FMA contraction, no reordering
        assert kernel._cache.__class__.__name__ == "FunctionCache"  # cache=True


def test_without_numba_the_import_fails_naming_the_pip_command():
    code = "import sys; sys.modules['numba'] = None\ntry:\n import pushenv.physics\nexcept ImportError as e: print(e)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert "pip install" in out and "numba" in out


@pytest.mark.parametrize("shape", [(7,), (2, 3), ()])
def test_contact_state_and_wrap_keep_shapes_and_dtypes(shape):
    x = np.full(shape, 100.0)
    contact, pushing = contact_state(x, 100.0, 0.0, x + 40.0, 100.0, P)
    assert contact.shape == shape and contact.dtype == np.bool_ and contact.all() and pushing.all()
    assert wrap_angle(np.full(shape, 4.0)).shape == shape
