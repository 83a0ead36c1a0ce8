"""Physics without an env: analytic kinematics, the contact rule, substep convergence, parity."""

import math

import numpy as np
import pytest

from pushenv.motions import BACKWARD, FORWARD, MIRROR, N_MOTIONS, STRAIGHT, TURN_LEFT, make_motions
from pushenv.physics import PhysicsParams, contact_state, integrate_arc, resolve_contact, step_bodies, wrap_angle

P = PhysicsParams()


def test_straight_line_is_v_t():
    w = 0.7  # rad/s on both wheels
    x, y, th = integrate_arc(10.0, 20.0, math.radians(30), w, w, 3.0, P)
    dist = P.wheel_radius * w * 3.0
    assert x == pytest.approx(10.0 + dist * math.cos(math.radians(30)), abs=1e-12)
    assert y == pytest.approx(20.0 + dist * math.sin(math.radians(30)), abs=1e-12)
    assert th == pytest.approx(math.radians(30), abs=1e-15)


def test_turn_in_place_changes_heading_by_R_dw_t_over_L():
    x, y, th = integrate_arc(50.0, 60.0, 0.0, -0.3, 0.3, 2.0, P)
    assert (x, y) == (50.0, 60.0)
    assert th == pytest.approx(P.wheel_radius * 0.6 * 2.0 / P.axle_length, abs=1e-15)


def test_constant_wheel_speeds_follow_a_circle_of_the_predicted_radius():
    wl, wr = 0.4, 0.9
    v = P.wheel_radius * (wr + wl) / 2
    w = P.wheel_radius * (wr - wl) / P.axle_length
    radius = v / w
    centre = (0.0, radius)  # starting at the origin heading +x, turning left
    for t in np.linspace(0.1, 2 * math.pi / w, 17):
        x, y, th = integrate_arc(0.0, 0.0, 0.0, wl, wr, float(t), P)
        assert math.dist((x, y), centre) == pytest.approx(radius, rel=1e-12)
        assert th == pytest.approx(wrap_angle(w * t), abs=1e-9)


def test_motion_table_moves_one_cell():
    m = make_motions()
    assert m.shape == (N_MOTIONS, 2)
    for a in range(N_MOTIONS):
        x, y, th, _, _ = step_bodies(100.0, 100.0, 0.0, 240.0, 240.0, *m[a], P)
        moved = math.dist((x, y), (100.0, 100.0))
        if a in FORWARD or a in BACKWARD:
            assert 9.5 < moved <= 10.0  # 10 mm of arc: chord a bit shorter when turning
        else:
            assert moved == 0 and abs(th) == pytest.approx(math.radians(10))
    assert np.array_equal(m[BACKWARD[0]], -m[FORWARD[0]])
    assert np.array_equal(m[MIRROR], m[:, ::-1]), "mirrored motion swaps the wheels"


def test_contact_pushes_along_the_line_of_centres():
    ox, oy = resolve_contact(0.0, 0.0, 30.0, 40.0, P)  # 50 mm apart: no contact
    assert (ox, oy) == (30.0, 40.0)
    ox, oy = resolve_contact(0.0, 0.0, 18.0, 24.0, P)  # 30 mm apart: 10 mm overlap
    assert (ox, oy) == pytest.approx((24.0, 32.0))  # moved 10 mm along (0.6, 0.8)
    assert math.hypot(ox, oy) == pytest.approx(P.contact_distance)


def test_turning_in_place_never_moves_a_touching_object():
    m = make_motions()
    ox, oy = 100.0 + 40 * math.cos(0.4), 100.0 + 40 * math.sin(0.4)
    state = (100.0, 100.0, 0.0, ox, oy)
    for _ in range(36):
        state = step_bodies(*state, *m[TURN_LEFT], P)
    assert state[3:] == (ox, oy)


def test_backing_away_breaks_contact():
    m = make_motions()
    rx, ry, th, ox, oy = step_bodies(100.0, 100.0, 0.0, 140.0, 100.0, *m[BACKWARD[4]], P)
    contact, _ = contact_state(rx, ry, th, ox, oy, P)
    assert (ox, oy) == (140.0, 100.0) and not contact


def test_straight_push_of_an_off_centre_object_grows_its_angle():
    m = make_motions()
    phi = math.radians(5)
    state = (50.0, 100.0, 0.0, 50.0 + 40 * math.cos(phi), 100.0 + 40 * math.sin(phi))
    angles = []
    for _ in range(8):
        state = step_bodies(*state, *m[STRAIGHT], P)
        rx, ry, th, ox, oy = state
        angles.append(math.atan2(oy - ry, ox - rx) - th)
    assert all(b > a for a, b in zip(angles, angles[1:])), angles
    assert angles[-1] > 2 * phi


def test_no_interpenetration_after_random_steps():
    rng = np.random.default_rng(0)
    m = make_motions()
    n = 20000
    rx, ry = rng.uniform(50, 200, n), rng.uniform(50, 200, n)
    th = rng.uniform(-math.pi, math.pi, n)
    ang = rng.uniform(-math.pi, math.pi, n)
    dist = rng.uniform(40, 60, n)
    ox, oy = rx + dist * np.cos(ang), ry + dist * np.sin(ang)
    a = rng.integers(0, N_MOTIONS, n)
    rx1, ry1, _, ox1, oy1 = step_bodies(rx, ry, th, ox, oy, m[a, 0], m[a, 1], P)
    gap = np.hypot(ox1 - rx1, oy1 - ry1) - P.contact_distance
    assert gap.min() >= -1e-9


def test_substep_convergence():
    """The push result converges as the substep shrinks (first order): errors printed below."""
    m = make_motions()
    phi = math.radians(12)
    start = (60.0, 100.0, 0.0, 60.0 + 40 * math.cos(phi), 100.0 + 40 * math.sin(phi))

    def run(substep: float) -> np.ndarray:
        params = PhysicsParams(max_substep_travel=substep)
        state = start
        for a in [FORWARD[5], STRAIGHT, FORWARD[6], STRAIGHT, FORWARD[3]]:
            state = step_bodies(*state, *m[a], params)
        return np.array(state[3:])

    reference = run(1 / 512)
    substeps = [4.0, 2.0, 1.0, 0.5, 0.25, 0.125]
    errors = [float(np.linalg.norm(run(s) - reference)) for s in substeps]
    print("substep [mm] -> object position error [mm]:", dict(zip(substeps, errors)))
    assert all(b < a for a, b in zip(errors, errors[1:])), errors
    default = substeps.index(PhysicsParams().max_substep_travel)
    assert errors[default] < 0.15, "the default substep is within 0.15 mm of converged after 50 mm of pushing"
    ratios = [a / b for a, b in zip(errors, errors[1:])]
    assert all(1.5 < r < 3.0 for r in ratios), ratios  # halving the substep halves the error


def test_float_and_array_paths_are_bit_identical():
    rng = np.random.default_rng(1)
    m = make_motions()
    n = 2000
    rx, ry = rng.uniform(50, 200, n), rng.uniform(50, 200, n)
    th = rng.uniform(-math.pi, math.pi, n)
    ang = rng.uniform(-math.pi, math.pi, n)
    dist = rng.uniform(40, 55, n)
    ox, oy = rx + dist * np.cos(ang), ry + dist * np.sin(ang)
    a = rng.integers(0, N_MOTIONS, n)
    slide = rng.normal(0, 0.1, n)
    batch = step_bodies(rx, ry, th, ox, oy, m[a, 0], m[a, 1], P, slide)
    for i in range(0, n, 7):
        single = step_bodies(
            float(rx[i]),
            float(ry[i]),
            float(th[i]),
            float(ox[i]),
            float(oy[i]),
            float(m[a[i], 0]),
            float(m[a[i], 1]),
            P,
            float(slide[i]),
        )
        assert single == tuple(float(b[i]) for b in batch)


def test_params_are_validated():
    with pytest.raises(ValueError, match="wheel_radius"):
        PhysicsParams(wheel_radius=-1.0)
    with pytest.raises(ValueError, match="dt"):
        PhysicsParams(dt=float("nan"))
