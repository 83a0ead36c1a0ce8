"""Property-based tests (hypothesis) of the physics and of one world step.

For any valid state (robot and object centres inside the workspace, bodies not overlapping, any
heading), any of the 20 motions and any slide ratio in the range the noise can produce
(|tan(deflection)| <= tan(60 deg)), these hold exactly (up to float rounding, stated per test):

- no interpenetration after the step;
- the object moves only if the robot centre's path came within contact distance of it;
- with slide ratio 0, one contact resolution moves the object exactly along the line of centres
  by the overlap, and a whole step is the composition of its substeps (so a step is a sequence
  of such pushes); the object never moves farther than the robot travels;
- the robot's motion does not depend on where the object is;
- mirror symmetry: the state reflected about the x axis with the mirrored motion and the
  opposite slide gives the reflected result;
- angles stay wrapped in [-pi, pi); nothing becomes NaN or infinite.

Runs are derandomized (the same examples every run, no flaky CI) with bounded example counts so
the whole file stays within a few seconds.
"""

import math

import gymnasium as gym
import numpy as np
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

import pushenv
from pushenv.motions import MIRROR, N_MOTIONS, TURN_LEFT, TURN_RIGHT, make_motions
from pushenv.observation import APPROACH, OBS_SIZE, PUSH, REPUSH, decode, encode, observation_space
from pushenv.physics import (
    PhysicsParams,
    contact_state,
    integrate_arc,
    resolve_contact,
    step_bodies,
    wrap_angle,
)
from pushenv.scenarios import SCENARIOS, NoiseConfig
from pushenv.world import MAX_DEFLECTION, draw_noise, next_mode, world_step

P = PhysicsParams()
MOTIONS = make_motions(P)
SIZE = P.workspace_size
CONTACT = P.contact_distance
MAX_SLIDE = math.tan(MAX_DEFLECTION)  # the largest |slide ratio| the env's noise produces
ROUNDING = 1e-9  # [mm] / [rad]: allowance for float rounding accumulated over a step's substeps

_ENVS = {name: gym.make(pushenv.ENV_ID, scenario=name) for name in SCENARIOS}

PROPERTY = settings(
    deadline=None,
    max_examples=200,
    derandomize=True,
    database=None,  # no example replay from a local .hypothesis/: every run tests the same examples
    suppress_health_check=[HealthCheck.filter_too_much, HealthCheck.too_slow],
)

coordinate = st.floats(0.0, SIZE, allow_nan=False)
heading = st.floats(-math.pi, math.pi, exclude_max=True, allow_nan=False)
motion = st.integers(0, N_MOTIONS - 1)
slide = st.one_of(st.just(0.0), st.floats(-MAX_SLIDE, MAX_SLIDE, allow_nan=False))


@st.composite
def states(draw: st.DrawFn) -> tuple[float, float, float, float, float]:
    """(robot_x, robot_y, robot_theta, object_x, object_y), both centres in the workspace, no overlap.

    Most objects are drawn near the robot (gap 0-15 mm, touching included) so that contact is
    common; the rest anywhere in the workspace.
    """
    rx, ry, th = draw(coordinate), draw(coordinate), draw(heading)
    if draw(st.booleans()):
        gap = draw(st.one_of(st.just(0.0), st.floats(0.0, 15.0)))
        bearing = draw(st.floats(-math.pi, math.pi))
        ox, oy = rx + (CONTACT + gap) * math.cos(bearing), ry + (CONTACT + gap) * math.sin(bearing)
    else:
        ox, oy = draw(coordinate), draw(coordinate)
    assume(0.0 <= ox <= SIZE and 0.0 <= oy <= SIZE)
    assume(math.dist((rx, ry), (ox, oy)) >= CONTACT - 1e-12)  # touching to rounding counts as valid
    return rx, ry, th, ox, oy


def step(state, a, slide_ratio=0.0, params=P):
    wl, wr = (float(w) for w in make_motions(params)[a])
    return step_bodies(*state, wl, wr, params, slide_ratio)


def travel(a, params=P) -> float:
    """Path length of the robot centre during one step of motion ``a`` [mm]."""
    wl, wr = make_motions(params)[a]
    return abs(params.wheel_radius * (wl + wr) / 2) * params.dt


def angle_difference(a: float, b: float) -> float:
    return abs(wrap_angle(a - b))


@PROPERTY
@given(states(), motion, slide)
def test_no_interpenetration_nothing_non_finite_and_theta_wrapped(state, a, s):
    rx, ry, th, ox, oy = step(state, a, s)
    assert all(math.isfinite(v) for v in (rx, ry, th, ox, oy))
    assert math.dist((rx, ry), (ox, oy)) >= CONTACT - ROUNDING
    assert -math.pi <= th < math.pi


@PROPERTY
@given(states(), motion, slide)
def test_object_out_of_reach_of_the_step_is_untouched(state, a, s):
    """If the initial gap exceeds the robot centre's travel, the object stays exactly where it was."""
    rx, ry, _, ox, oy = state
    assume(math.dist((rx, ry), (ox, oy)) - CONTACT > travel(a))
    assert step(state, a, s)[3:] == (ox, oy)


@PROPERTY
@given(states(), motion, slide)
def test_object_moves_only_if_the_robot_path_came_within_contact(state, a, s):
    """Sharper: sample the robot centre's exact arc; a moved object was within contact of it.

    The object is pushed only at a substep end where the bodies overlap, and before its first push
    it sits at its initial position; so if it moved, some point of the path was closer than
    40 mm to the initial object centre. The path is sampled every travel/2000 <= 0.005 mm.
    """
    rx, ry, th, ox, oy = state
    wl, wr = (float(w) for w in MOTIONS[a])
    t = np.linspace(0.0, P.dt, 2001)
    px, py, _ = integrate_arc(np.full_like(t, rx), np.full_like(t, ry), np.full_like(t, th), wl, wr, t, P)
    closest = float(np.min(np.hypot(px - ox, py - oy)))
    spacing = travel(a) / 2000
    moved = step(state, a, s)[3:] != (ox, oy)
    if moved:
        assert closest < CONTACT + spacing + ROUNDING
    if closest > CONTACT + spacing + ROUNDING:
        assert not moved


@PROPERTY
@given(coordinate, coordinate, st.floats(0.0, CONTACT), st.floats(-math.pi, math.pi), slide)
def test_one_contact_resolution_moves_along_the_line_of_centres_by_the_overlap(rx, ry, dist, bearing, s):
    """resolve_contact: displacement = d (n + s n_perp), n the unit line of centres, d the overlap."""
    assume(dist > 1e-3)
    nx, ny = math.cos(bearing), math.sin(bearing)
    ox, oy = rx + dist * nx, ry + dist * ny
    nx, ny = (ox - rx) / math.dist((rx, ry), (ox, oy)), (oy - ry) / math.dist((rx, ry), (ox, oy))
    depth = CONTACT - math.dist((rx, ry), (ox, oy))
    ox1, oy1 = resolve_contact(rx, ry, ox, oy, P, s)
    dx, dy = ox1 - ox, oy1 - oy
    along, across = dx * nx + dy * ny, -dx * ny + dy * nx  # components on the line of centres and left of it
    assert math.isclose(along, depth, abs_tol=1e-9)
    assert math.isclose(across, s * depth, abs_tol=1e-9)
    if s == 0.0:
        assert math.isclose(math.dist((rx, ry), (ox1, oy1)), CONTACT, abs_tol=1e-9)
    assert math.dist((rx, ry), (ox1, oy1)) >= CONTACT - 1e-9


@PROPERTY
@given(states(), motion)
def test_a_single_substep_push_is_along_the_final_line_of_centres(state, a):
    """With one substep per step (max_substep_travel above the travel) and slide 0, the object moves
    exactly away from the robot's final centre, and ends touching it."""
    params = PhysicsParams(max_substep_travel=20.0)
    rx, ry, th, ox, oy = state
    rx1, ry1, _, ox1, oy1 = step(state, a, 0.0, params)
    dx, dy = ox1 - ox, oy1 - oy
    if (dx, dy) == (0.0, 0.0):
        return
    lx, ly = ox1 - rx1, oy1 - ry1  # final line of centres
    norm = math.hypot(lx, ly)
    assert math.isclose(norm, CONTACT, abs_tol=1e-9)
    assert abs(dx * ly - dy * lx) / norm <= 1e-9  # no component across the line of centres
    assert dx * lx + dy * ly > 0  # away from the robot


def substep_count(a: int, params: PhysicsParams) -> int:
    """n of the documented substep rule: ceil(robot-centre travel / max_substep_travel), at least 1."""
    wl, wr = (float(w) for w in make_motions(params)[a])
    v = params.wheel_radius * (wr + wl) * 0.5
    return max(math.ceil(math.sqrt(v * v) * params.dt / params.max_substep_travel), 1)


@PROPERTY
@given(states(), motion, slide)
def test_a_step_is_its_substeps_composed(state, a, s):
    """A step equals n one-substep steps of dt/n: the step is a sequence of the pushes above."""
    n = substep_count(a, P)
    sub = PhysicsParams(dt=P.dt / n, max_substep_travel=1e6)
    wl, wr = (float(w) for w in MOTIONS[a])  # same wheel speeds, a shorter step
    composed = state
    for _ in range(n):
        composed = step_bodies(*composed, wl, wr, sub, s)
    whole = step(state, a, s)
    for i in (0, 1, 3, 4):
        assert math.isclose(whole[i], composed[i], abs_tol=ROUNDING)
    assert angle_difference(whole[2], composed[2]) <= ROUNDING


@PROPERTY
@given(states(), motion, slide)
def test_the_object_never_moves_farther_than_the_robot_travels(state, a, s):
    """Each substep's overlap is at most that substep's chord, so |object displacement| <= sqrt(1 + s^2) |v| dt."""
    _, _, _, ox1, oy1 = step(state, a, s)
    assert math.dist(state[3:], (ox1, oy1)) <= math.sqrt(1 + s * s) * travel(a) + ROUNDING


@PROPERTY
@given(states(), motion, slide, coordinate, coordinate)
def test_robot_motion_is_independent_of_the_object(state, a, s, other_x, other_y):
    rx, ry, th, _, _ = state
    wl, wr = (float(w) for w in MOTIONS[a])
    alone = integrate_arc(rx, ry, th, wl, wr, P.dt, P)
    for obj in (state[3:], (other_x, other_y), (1e4, -1e4)):
        if math.dist((rx, ry), obj) < CONTACT:
            continue
        moved = step_bodies(rx, ry, th, obj[0], obj[1], wl, wr, P, s)
        assert math.isclose(moved[0], alone[0], abs_tol=ROUNDING)
        assert math.isclose(moved[1], alone[1], abs_tol=ROUNDING)
        assert angle_difference(moved[2], alone[2]) <= ROUNDING


@PROPERTY
@given(states(), st.sampled_from([TURN_LEFT, TURN_RIGHT]), slide)
def test_turning_in_place_never_moves_the_object(state, a, s):
    rx, ry, _, ox, oy = state
    assume(math.dist((rx, ry), (ox, oy)) >= CONTACT)
    after = step(state, a, s)
    assert after[:2] == (rx, ry)
    # An object exactly touching is re-projected onto the contact circle: it may move by rounding.
    assert math.dist(after[3:], (ox, oy)) <= ROUNDING


@PROPERTY
@given(states(), motion, slide)
def test_mirror_symmetry(state, a, s):
    """Reflect about the x axis (y -> -y, theta -> -theta), mirror the motion and the slide."""
    rx, ry, th, ox, oy = state
    mirrored_state = (rx, -ry, wrap_angle(-th), ox, -oy)
    result = step(state, a, s)
    mirrored = step(mirrored_state, int(MIRROR[a]), -s)
    for got, expected in zip(
        (mirrored[0], mirrored[1], mirrored[3], mirrored[4]), (result[0], -result[1], result[3], -result[4])
    ):
        assert math.isclose(got, expected, abs_tol=ROUNDING)
    assert angle_difference(mirrored[2], -result[2]) <= ROUNDING


@PROPERTY
@given(states(), motion, slide, coordinate, coordinate, st.sampled_from([APPROACH, PUSH, REPUSH]))
def test_world_step_flags_are_consistent_with_the_state(state, a, s, gx, gy, mode):
    """world_step: contact, mode (Fig. 5), success, failure and the re-push count agree with the bodies."""
    wl, wr = (float(w) for w in MOTIONS[a])
    r = world_step(*state, gx, gy, mode, wl, wr, P, s)
    assert (r.robot_x, r.robot_y, r.robot_theta, r.object_x, r.object_y) == step(state, a, s)
    dist = math.dist((r.robot_x, r.robot_y), (r.object_x, r.object_y))
    assert bool(r.contact) == (dist <= CONTACT + P.contact_tolerance)
    phi = wrap_angle(math.atan2(r.object_y - r.robot_y, r.object_x - r.robot_x) - r.robot_theta)
    if abs(abs(phi) - P.push_half_angle) > 1e-9:  # away from the +-30 deg edge, where rounding decides
        assert (r.mode == PUSH) == (bool(r.contact) and abs(phi) <= P.push_half_angle)
    if r.mode != PUSH:
        assert r.mode == (APPROACH if mode == APPROACH else REPUSH)
    half = P.goal_size / 2
    assert bool(r.success) == (abs(r.object_x - gx) <= half and abs(r.object_y - gy) <= half)
    outside = [not (0.0 <= c <= SIZE) for c in (r.robot_x, r.robot_y, r.object_x, r.object_y)]
    assert bool(r.failure) == any(outside)
    # A re-push: push contact left on a step that does not end the episode.
    assert bool(r.entered_repush) == (mode == PUSH and r.mode == REPUSH and not r.success and not any(outside))


@PROPERTY
@given(st.sampled_from([APPROACH, PUSH, REPUSH]), st.booleans())
def test_mode_machine_never_returns_to_approach(previous, pushing):
    new = next_mode(previous, pushing)
    assert new == (PUSH if pushing else (APPROACH if previous == APPROACH else REPUSH))


@PROPERTY
@given(st.floats(-1e3, 1e3, allow_nan=False))
def test_wrap_angle_is_in_range_and_equivalent(angle):
    w = wrap_angle(angle)
    assert -math.pi <= w < math.pi
    assert math.isclose(math.cos(w), math.cos(angle), abs_tol=1e-9)
    assert math.isclose(math.sin(w), math.sin(angle), abs_tol=1e-9)


def test_wrap_angle_just_below_minus_pi_stays_in_range():
    """BUG (pushenv.physics.wrap_angle): an angle one ulp below -pi wraps to +pi, outside [-pi, pi).

    (angle + pi) is then a tiny negative number whose modulo 2 pi rounds up to 2 pi exactly. It
    happens in the env: from heading -150 deg, two steps of motion 3 (forward, -15 deg) give an
    observation with theta == +pi (see the next test). Fix: in wrap_angle, map a result >= pi to
    -pi (``np.where(w >= math.pi, -math.pi, w)`` for arrays, ``w if w < math.pi else -math.pi`` for
    floats), and have PushEnv._set_state call wrap_angle instead of its own copy of the formula.
    """
    below = float(np.nextafter(-math.pi, -4.0))
    assert -math.pi <= wrap_angle(below) < math.pi
    assert np.all(wrap_angle(np.array([below])) < math.pi)


def test_env_heading_stays_below_pi():
    """The same bug through the physics: heading -150 deg, two forward -15 deg arcs -> theta = +pi."""
    state = (100.0, 100.0, math.radians(-150.0), 200.0, 200.0)
    for _ in range(2):
        state = step(state, 3)
    assert -math.pi <= state[2] < math.pi, state[2]


@PROPERTY
@given(states(), coordinate, coordinate, st.sampled_from([APPROACH, PUSH, REPUSH]))
def test_observation_encode_decode_round_trip(state, gx, gy, mode):
    """A planner decodes the state the env encoded: exactly in float64, rounded to the nearest
    float32 in the default float32 observation (one-hot mode either way)."""
    exact = encode(*state, gx, gy, mode, np.float64)
    obs = encode(*state, gx, gy, mode)
    assert obs.shape == exact.shape == (OBS_SIZE,) and obs.dtype == np.float32 and exact.dtype == np.float64
    rounded = tuple(float(np.float32(v)) for v in (*state, gx, gy))
    for observation, values in ((exact, (*state, gx, gy)), (obs, rounded)):
        d = decode(observation)
        assert d.robot_x.dtype == np.float64
        assert tuple(float(column[0]) for column in d[:7]) == values
        assert d.mode[0] == mode
        batch = decode(np.stack([observation, observation]))
        assert batch.mode.tolist() == [mode, mode]
        frozen = np.array(exact)  # a read-only batch (Ray's unpickled arrays) decodes alike
        frozen.flags.writeable = False
        assert decode(frozen).mode[0] == mode and decode(frozen[None]).robot_x[0] == state[0]


def _at_bounds(low: float, high: float) -> st.SearchStrategy[float]:
    """Floats in [low, high], the bounds and their float64 neighbours inside often drawn."""
    edges = [low, high, math.nextafter(low, high), math.nextafter(high, low)]
    return st.one_of(st.sampled_from(edges), st.floats(low, high, allow_nan=False))


@PROPERTY
@given(
    st.tuples(*(_at_bounds(-100.0, SIZE + 100.0) for _ in range(2))),
    _at_bounds(-math.pi, math.pi),
    st.tuples(*(_at_bounds(-100.0, SIZE + 100.0) for _ in range(2))),
    st.tuples(*(_at_bounds(0.0, SIZE) for _ in range(2))),
    st.sampled_from([APPROACH, PUSH, REPUSH]),
    st.sampled_from([np.float32, np.float64]),
)
def test_any_state_within_the_documented_bounds_encodes_into_the_observation_space(robot, th, obj, goal, mode, dtype):
    """float32 rounding of a value at or near a bound stays inside the space (its bounds are rounded too)."""
    obs = encode(*robot, th, *obj, *goal, mode, dtype)
    space = observation_space(SIZE, dtype)
    assert obs.dtype == space.dtype == dtype and space.contains(obs)
    batch = encode(*(np.array([v]) for v in (*robot, th, *obj, *goal)), np.array([mode]), dtype)
    assert batch.dtype == dtype and np.array_equal(batch[0], obs)


@settings(PROPERTY, max_examples=60)
@given(states(), coordinate, coordinate, st.sampled_from(sorted(SCENARIOS)))
def test_any_valid_reset_options_are_taken_exactly(state, gx, gy, scenario):
    """reset(options=...) with any valid state starts exactly there, inside observation_space,
    in push mode iff the object touches within +-30 deg, never in repush.

    BUG (pushenv/physics.py wrap_angle, and PushEnv._set_state's copy of it): an angle already in
    [-pi, pi) is not returned unchanged: ``(a + pi) % 2pi - pi`` rounds, so ``reset`` with robot
    theta 0.1 starts at 0.10000000000000009, and theta 1e-300 at 0.0. Fix: return in-range angles
    as they are (``np.where((a >= -pi) & (a < pi), a, wrapped)``, ``a if -pi <= a < pi else ...``
    for floats) -- the same operations on both backends, so float/array parity holds.
    """
    rx, ry, th, ox, oy = state
    half = P.goal_size / 2
    assume(not (abs(ox - gx) <= half and abs(oy - gy) <= half))
    env = _ENVS[scenario]
    obs, info = env.reset(seed=0, options={"robot": (rx, ry, th), "object": (ox, oy), "goal": (gx, gy)})
    assert (info["robot"], info["object"], info["goal"]) == ((rx, ry, th), (ox, oy), (gx, gy))
    assert obs.dtype == np.float32 and np.array_equal(obs[:7], np.array((rx, ry, th, ox, oy, gx, gy), np.float32))
    assert env.observation_space.contains(obs)
    contact, pushing = contact_state(rx, ry, th, ox, oy, P)
    assert info["mode"] == ("push" if pushing else "approach") and info["contact"] == bool(contact)
    assert info["n_repush"] == 0 and not info["is_success"]


@PROPERTY
@given(
    st.integers(0, 2**32 - 1),
    st.floats(0.0, 1.0),
    st.floats(0.0, math.pi / 4, exclude_max=True),
)
def test_noise_draws_are_finite_and_bounded_and_only_from_the_generator(seed, slip, deflection):
    rng = np.random.default_rng(seed)
    left, right, s = draw_noise(rng, NoiseConfig(slip, deflection))
    assert all(math.isfinite(v) for v in (left, right, s))
    assert abs(s) <= MAX_SLIDE * (1 + 1e-12)
    quiet = np.random.default_rng(seed)
    state = quiet.bit_generator.state
    assert draw_noise(quiet, NoiseConfig()) == (1.0, 1.0, 0.0)
    assert quiet.bit_generator.state == state, "no noise, no draws"
