"""The paper-frame planners: the approach DP over (x, y, theta) of the workspace per target cell
(``pushenv_planners.workspace``) and the paper's re-push rows built on it."""

import math

import gymnasium as gym
import numpy as np
import pytest

import pushenv
from pushenv.motions import STRAIGHT, make_motions
from pushenv.physics import PhysicsParams, outside_workspace, step_bodies
from pushenv.scenarios import paper_start
from pushenv_planners.grid import table1_push_grid
from pushenv_planners.mdp import FAILURE, approach_grid
from pushenv_planners.workspace import (
    WorkspaceApproachPlanner,
    WorkspaceApproachPolicy,
    WorkspaceApproachProblem,
    build_workspace_approach_mdp,
    workspace_approach_grid,
)

PARAMS = PhysicsParams()
MOTIONS = make_motions(PARAMS)
GOAL = (200.0, 200.0)
# A small grid on which the snapped 10 mm / 10 deg motions still leave their node (nodes 16.7 mm,
# 15 deg apart; with 25 mm / 30 deg every motion would snap back to its own node).
SMALL = table1_push_grid(xy_divisions=16, theta_divisions=24, phi_divisions=7)


@pytest.fixture(scope="module")
def table1(tmp_path_factory):
    """The approach planner on Table 1's grid, its tables cached for this module."""
    return WorkspaceApproachPlanner(cache_dir=tmp_path_factory.mktemp("ws-cache"), progress=False)


def approach_rollout(planner, robot, obj, steps=150):
    """Cell actions from robots (N, 3) towards objects (N, 2), the env's physics: (reached, left
    the workspace, object moved) per row; a row stops at its target."""
    rx, ry, th = (np.array(robot[:, i], dtype=float) for i in range(3))
    ox, oy = (np.array(obj[:, i], dtype=float) for i in range(2))
    ox0, oy0 = ox.copy(), oy.copy()
    gx, gy = np.full(rx.shape, GOAL[0]), np.full(rx.shape, GOAL[1])
    done = np.zeros(rx.shape, dtype=bool)
    left = np.zeros(rx.shape, dtype=bool)
    for _ in range(steps):
        done |= planner.at_target(rx, ry, th, ox, oy, gx, gy)
        if done.all():
            break
        a = planner.cell_action(rx, ry, th, ox, oy, gx, gy)
        new = step_bodies(rx, ry, th, ox, oy, MOTIONS[a, 0], MOTIONS[a, 1], PARAMS)
        rx, ry, th, ox, oy = (np.where(done, old, n) for old, n in zip((rx, ry, th, ox, oy), new))
        left |= np.asarray(outside_workspace(rx, ry, PARAMS)) | np.asarray(outside_workspace(ox, oy, PARAMS))
    return done, left, np.hypot(ox - ox0, oy - oy0) > 1e-6


def test_the_approach_grid_is_table1_in_the_workspace():
    grid = workspace_approach_grid()
    assert grid.shape == (26, 26, 36) and grid.axes[:3] == table1_push_grid().axes[:3]
    assert grid.axes[0].nodes[[0, -1]].tolist() == [0.0, 250.0]
    assert math.isclose(grid.axes[2].nodes[4], math.radians(45))  # the start heading is a node
    with pytest.raises(ValueError, match="must span the workspace"):
        WorkspaceApproachProblem(grid=approach_grid())  # the object-frame grid is no workspace grid


def test_leaving_the_workspace_and_shoving_are_failures_of_the_model():
    problem = WorkspaceApproachProblem(grid=workspace_approach_grid(SMALL))
    cell = int(problem.target_cell(125.0, 125.0, *GOAL)[0])
    built = build_workspace_approach_mdp(problem, cell)
    nodes = problem.grid.node_coords()
    ox, oy = problem.modelled_object(cell)
    for a in range(MOTIONS.shape[0]):
        rx, ry, _, ox1, oy1 = step_bodies(
            nodes[:, 0],
            nodes[:, 1],
            nodes[:, 2],
            np.full(len(nodes), ox),
            np.full(len(nodes), oy),
            MOTIONS[a, 0],
            MOTIONS[a, 1],
            PARAMS,
        )
        expected = np.asarray(outside_workspace(rx, ry, PARAMS)) | (np.hypot(ox1 - ox, oy1 - oy) > 1e-6)
        expected[cell] = False  # the target is terminal
        assert np.array_equal(built.status[:, a] == FAILURE, expected), a
        assert np.all(built.mdp.costs[expected, a] == 401.0)
    assert built.terminal_states.sum() == 1 and built.terminal_states[cell]


def test_the_approach_near_a_wall_never_leaves_the_workspace(table1):
    """Robots 10 mm from each wall, facing it, with a path to the target (value below a failure):
    acting by the cell's action they never leave the workspace (the approach knows the walls)."""
    robots = []
    for c in (40.0, 125.0, 210.0):
        robots += [(10.0, c, math.pi), (240.0, c, 0.0), (c, 10.0, -math.pi / 2), (c, 240.0, math.pi / 2)]
    robot = np.array(robots)
    obj = np.tile([125.0, 125.0], (len(robot), 1))
    value = table1.value(robot[:, 0], robot[:, 1], robot[:, 2], obj[:, 0], obj[:, 1], *GOAL)
    assert np.all(value < 100), "a path exists from every start"
    reached, left, _ = approach_rollout(table1, robot, obj)
    assert not left.any()
    # The cell action may loop (the snapped scheme) or nudge the real object, which lies up to half a
    # cell from the modelled one (the target then moves with it), but never takes the robot out.
    assert reached.sum() >= len(robot) // 2


@pytest.mark.parametrize("deg", [-10.0, 10.0])
def test_the_approach_reaches_the_pre_push_target_from_the_paper_start(table1, deg):
    """From the paper's start (70, 70) mm, 45 deg with the object touching at phi_0 = +-10 deg,
    whose pre-push cell is another one, the approach arrives there without leaving the workspace."""
    start = paper_start(math.radians(deg))
    robot = np.array([start["robot"]])
    obj = np.array([start["object"]])
    assert not table1.at_target(*robot.T, *obj.T, *GOAL)[0]
    reached, left, _ = approach_rollout(table1, robot, obj, steps=80)
    assert reached[0] and not left[0]


def test_a_changed_target_cell_replans(tmp_path):
    """When the object moves to another target cell mid-episode the planner acts on that cell's DP."""
    grid = workspace_approach_grid(SMALL)
    planner = WorkspaceApproachPlanner(WorkspaceApproachProblem(grid=grid), cache_dir=tmp_path, progress=False)
    robot = (30.0, 200.0, 0.0)
    first, second = (150.0, 100.0), (100.0, 150.0)
    cells = [int(planner.problem.target_cell(*o, *GOAL)[0]) for o in (first, second)]
    assert cells[0] != cells[1]
    a1 = planner.cell_action(*robot, *first, *GOAL)
    a2 = planner.cell_action(*robot, *second, *GOAL)
    assert planner.tables_solved == 2
    node = int(grid.snap(np.array([robot]))[0])
    assert a1[0] == planner.table(cells[0])[1][node] and a2[0] == planner.table(cells[1])[1][node]
    assert a1[0] != a2[0]  # another target, another plan from the same pose
    v1 = planner.value(*robot, *first, *GOAL)[0]
    v2 = planner.value(*robot, *second, *GOAL)[0]
    assert v1 != v2
    # A second planner on the same cache loads the tables (same values), and a corrupt file is rebuilt.
    files = sorted(tmp_path.glob("approach-ws-*.npz"))
    assert len(files) == 2
    files[0].write_bytes(b"not an npz")
    again = WorkspaceApproachPlanner(WorkspaceApproachProblem(grid=grid), cache_dir=tmp_path, progress=False)
    assert again.value(*robot, *first, *GOAL)[0] == v1 and again.value(*robot, *second, *GOAL)[0] == v2


def test_the_repush_policy_replans_when_its_target_cell_moves(tmp_path):
    """The re-push policy's approach phase follows the object: shoved to another target cell, the
    next action is that cell's plan."""
    kwargs = {"push_grid": SMALL}
    policy = pushenv.policies.make("push-only", "paper", cache_dir=tmp_path, progress=False, **kwargs)
    assert isinstance(policy.approach, WorkspaceApproachPolicy)
    planner = policy.approach.approach
    from pushenv.observation import APPROACH, encode

    robot = (30.0, 200.0, 0.0)
    state = None
    actions = []
    for obj in ((150.0, 100.0), (100.0, 150.0)):
        obs = encode(*(np.array([v]) for v in (*robot, *obj, *GOAL)), np.array([APPROACH]), np.float32)
        a, state = policy.predict(obs, state=state, episode_start=np.array([state is None]))
        actions.append(int(a[0]))
        assert actions[-1] == int(planner.cell_action(*robot, *obj, *GOAL)[0])
    assert actions[0] != actions[1] and planner.tables_solved == 2


def test_the_push_dp_delivers_from_phi0_zero(tmp_path):
    """push-only (the paper's push DP on Table 1's grid, walls as failures) from phi_0 = 0."""
    policy = pushenv.policies.make("push-only", "paper", cache_dir=tmp_path, progress=False)
    env = gym.make(pushenv.ENV_ID, scenario="paper")
    obs, _ = env.reset(seed=0, options=paper_start(0.0))
    state, start, steps = None, np.array([True]), 0
    for _ in range(60):
        steps += 1
        a, state = policy.predict(obs, state=state, episode_start=start)
        start = np.array([False])
        obs, _, terminated, truncated, info = env.step(int(a))
        if terminated or truncated:
            break
    assert terminated and info["is_success"] and steps <= 20
    assert int(a) == STRAIGHT  # straight on the goal line to the end


def test_the_translated_build_equals_the_physics_on_every_node():
    """The build steps far robots by translated arcs (``free_arcs``): the same successors, to the
    last bit, as ``step_bodies`` on every node with the modelled object."""
    from pushenv_planners.workspace import step_near_object

    problem = WorkspaceApproachProblem()
    cell = int(problem.target_cell(120.0, 140.0, *GOAL)[0])
    built = build_workspace_approach_mdp(problem, cell)
    g = problem.grid
    nodes = g.node_coords()
    ox, oy = problem.modelled_object(cell)
    for a in (0, 6, 9, 13, 19):  # a turn, straight, arcs both ways, backward
        x1, y1, th1, moved = step_near_object(PARAMS, nodes[:, 0], nodes[:, 1], nodes[:, 2], ox, oy, np.full(g.size, a))
        out = np.asarray(outside_workspace(x1, y1, PARAMS))
        ok = ~(out | moved)
        ok[cell] = False
        expected = g.snap(np.stack([x1[ok], y1[ok], th1[ok]], axis=1))
        assert np.array_equal(built.mdp.successors[0, ok, a], expected), a
        assert np.array_equal(built.status[:, a] == FAILURE, (out | moved) & (np.arange(g.size) != cell)), a


def test_the_tables_in_memory_stay_bounded_and_each_lookup_is_its_cells(tmp_path, monkeypatch):
    """Rows of the in-memory store are reused least recently used first, never for a cell of the
    same batch (a batch with more cells than rows grows the store), and a gather is the table of
    the row's own cell."""
    import pushenv_planners.workspace as ws

    monkeypatch.setattr(ws, "MEMO_TABLES", 4)
    planner = WorkspaceApproachPlanner(cache_dir=tmp_path, progress=False)
    rng = np.random.default_rng(3)
    cells = rng.choice(planner.grid.size, 8, replace=False)
    own = {int(c): WorkspaceApproachPlanner(cache_dir=tmp_path, progress=False)._solved(int(c)) for c in cells}
    nodes = rng.integers(0, planner.grid.size, 12)
    widest = 4  # rows: MEMO_TABLES, or the most distinct cells of one batch so far
    for batch in (cells[:3], cells[3:6], cells[:2], cells[2:8], cells[5:7]):
        rows = np.resize(batch, 12)
        slots = planner._slots(rows)
        assert np.array_equal(planner._values[slots, nodes], [own[int(c)][0][n] for c, n in zip(rows, nodes)])
        assert np.array_equal(planner._policy[slots, nodes], [own[int(c)][1][n] for c, n in zip(rows, nodes)])
        assert len(set(slots.tolist())) == len(set(batch.tolist()))  # one row per cell of the batch
        widest = max(widest, len(batch))
        assert planner._values.shape[0] <= widest
    assert planner.tables_solved > len(cells)  # rows were reused: evicted cells loaded again
    values, policy = planner.table(int(cells[0]))
    assert np.array_equal(values, own[int(cells[0])][0]) and np.array_equal(policy, own[int(cells[0])][1])


def test_a_table_that_half_precision_cannot_hold_widens_the_store_and_every_lookup_stays_exact(tmp_path, monkeypatch):
    """The store keeps values as float16 (whole steps up to 2048 exactly); a table with other
    values (costs that are not whole steps) turns it to float32, the tables already in it kept."""
    planner = WorkspaceApproachPlanner(cache_dir=tmp_path, progress=False)
    size = planner.grid.size
    rng = np.random.default_rng(5)
    whole = {
        c: (rng.integers(0, 414, size).astype(np.float32), rng.integers(0, 20, size).astype(np.int8)) for c in (1, 2)
    }
    whole[1][0][:3] = np.inf  # unreachable nodes
    fine = (rng.integers(0, 414, size) + 0.1).astype(np.float32), rng.integers(0, 20, size).astype(np.int8)
    tables = {**whole, 3: fine}
    monkeypatch.setattr(planner, "_solved", lambda cell: tables[cell])
    nodes = np.arange(size)
    slots = planner._slots(np.array([1, 2]))
    assert planner._values.dtype == np.float16
    for cell, slot in zip((1, 2), slots):
        assert np.array_equal(planner._values[slot, nodes].astype(np.float64), whole[cell][0])
    planner._slots(np.array([3]))
    assert planner._values.dtype == np.float32
    for cell in (1, 2, 3):
        values, policy = planner.table(cell)
        assert values.dtype == np.float32 and np.array_equal(values, tables[cell][0])
        assert np.array_equal(policy, tables[cell][1])


def test_a_cached_table_is_stored_deflated_and_read_back_equal(tmp_path):
    import zipfile

    from pushenv.io import CorruptFileError, load_arrays

    planner = WorkspaceApproachPlanner(cache_dir=tmp_path, progress=False)
    values, policy = planner.table(4321)
    (path,) = tmp_path.glob("approach-ws-*.npz")
    with zipfile.ZipFile(path) as archive:
        assert {info.compress_type for info in archive.infolist()} == {zipfile.ZIP_DEFLATED}
    assert path.stat().st_size < values.nbytes / 4
    again = WorkspaceApproachPlanner(cache_dir=tmp_path, progress=False)
    loaded = again.table(4321)
    assert again.build_seconds == 0.0  # read, not built
    assert np.array_equal(loaded[0], values) and np.array_equal(loaded[1], policy)
    path.write_bytes(path.read_bytes()[:-30])
    with pytest.raises(CorruptFileError):
        load_arrays(path)
    rebuilt = WorkspaceApproachPlanner(cache_dir=tmp_path, progress=False)
    assert np.array_equal(rebuilt.table(4321)[0], values) and rebuilt.build_seconds > 0
    # A file stored uncompressed (as ``save_arrays`` does by default) is read as well.
    from pushenv_planners.cache import cached_arrays

    description = {**rebuilt.describe(), "target_cell": 4321}
    path.unlink()
    cached_arrays("approach-ws", description, lambda: {"values": values, "policy": policy}, tmp_path)
    with zipfile.ZipFile(path) as archive:
        assert {info.compress_type for info in archive.infolist()} == {zipfile.ZIP_STORED}
    plain = WorkspaceApproachPlanner(cache_dir=tmp_path, progress=False)
    assert np.array_equal(plain.table(4321)[1], policy) and plain.build_seconds == 0.0
