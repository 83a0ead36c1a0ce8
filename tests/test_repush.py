"""The re-push planner: eq. 9 on a hand-checked case, the mode machine, the particle pipeline."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pushenv.observation import APPROACH, PUSH, REPUSH, encode
from pushenv.physics import PhysicsParams
from pushenv_planners.particles import (
    ApproachError,
    deviation,
    in_push_reach,
    particles_after_approach,
    particles_at_deviation,
    push_particles,
)
from pushenv_planners.repush import (
    BACKWARD_STRAIGHT,
    FixedThreshold,
    RepushConfig,
    RepushPolicy,
    RepushTables,
    ValueThreshold,
    build_tables,
    default_config,
    make_repush_policy,
    reapproach_values,
    solve_eq9,
)

TURN_LEFT, STRAIGHT = 0, 6


def _eq9_case(paper_form: bool = False):
    """K = 2 distances (r_0 terminal), M = 2 spreads (j = 0 is phi_0), A = 2 thresholds (small, never)."""
    shape = (2, 2, 2)
    inside, cont, lost, lost_cost, outside_cost = (np.zeros(shape) for _ in range(5))
    next_r = np.zeros(shape, dtype=np.int64)
    next_spread = np.zeros(shape, dtype=np.int64)
    # (1, phi_0), small threshold: 80 % continue into the goal, 20 % re-approach at d = 5.
    inside[1, 0, 0], cont[1, 0, 0], outside_cost[1, 0, 0] = 0.8, 0.8, 0.2 * 5.0
    # (1, phi_0), never: all push; 60 % reach the goal, 40 % lose contact and pay d = 10.
    inside[1, 0, 1], cont[1, 0, 1], lost[1, 0, 1], lost_cost[1, 0, 1] = 1.0, 0.6, 0.4, 10.0
    # (1, wide), small threshold: half continue without progress into (1, phi_0), half re-approach at d = 6.
    inside[1, 1, 0], cont[1, 1, 0], outside_cost[1, 1, 0] = 0.5, 0.5, 0.5 * 6.0
    next_r[1, 1, 0], next_spread[1, 1, 0] = 1, 0
    # (1, wide), never: half reach the goal, half lose contact and pay d = 20.
    inside[1, 1, 1], cont[1, 1, 1], lost[1, 1, 1], lost_cost[1, 1, 1] = 1.0, 0.5, 0.5, 20.0
    if paper_form:  # eq. 9 as printed: no losses, the continuing particles are the inside ones
        lost[:] = 0.0
        cont = inside.copy()
    terminal = np.array([True, False])
    return inside, cont, next_r, next_spread, outside_cost, lost, lost_cost, 0, terminal


def test_eq9_on_a_hand_checked_case():
    value, best, sweeps = solve_eq9(*_eq9_case())
    # V(1, phi_0) = min(0.8 + 1 + 0.2 V, 1 + 0.4 (10 + V)) -> V = 1.8 / 0.8 = 2.25 (the threshold).
    assert value[1, 0] == pytest.approx(2.25) and best[1, 0] == 0
    # V(1, wide) = min(0.5 + 0.5 V(1, phi_0) + 3 + 0.5 V(1, phi_0), 1 + 0.5 (20 + 2.25)) = min(5.75, 12.125).
    assert value[1, 1] == pytest.approx(5.75) and best[1, 1] == 0
    assert np.all(value[0] == 0.0) and sweeps > 2


def test_eq9_in_the_papers_form():
    value, best, _ = solve_eq9(*_eq9_case(paper_form=True))
    # (1, phi_0): never re-pushing sends every particle to the goal in one step: V = 1.
    assert value[1, 0] == pytest.approx(1.0) and best[1, 0] == 1
    # (1, wide): never -> 1; small threshold -> 0.5 + 0.5 * 1 + 3 + 0.5 * 1 = 4.5.
    assert value[1, 1] == pytest.approx(1.0) and best[1, 1] == 1


def test_eq9_caps_hopeless_states_at_the_failure_cost():
    args = list(_eq9_case())
    args[1] = np.zeros((2, 2, 2))  # nothing ever continues: every push step loses contact at cost 10
    args[5] = args[0].copy()
    value, _, _ = solve_eq9(*args, max_value=50.0)
    assert value[1].max() <= 50.0


def test_eq9_rejects_bad_shapes():
    args = list(_eq9_case())
    args[1] = np.zeros((2, 2, 3))
    with pytest.raises(ValueError, match="cont has shape"):
        solve_eq9(*args)


# -- the mode machine ---------------------------------------------------------------------------------


class _Constant:
    def __init__(self, action: int) -> None:
        self.action = action

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        return np.full(np.atleast_2d(observation).shape[0], self.action, dtype=np.int64), state


def _obs(psi_deg: float, mode: int) -> np.ndarray:
    params = PhysicsParams()
    p = particles_at_deviation(np.radians([psi_deg]), (100.0, 100.0), (200.0, 200.0), params)
    return encode(p.robot_x, p.robot_y, p.robot_theta, p.object_x, p.object_y, p.goal_x, p.goal_y, np.array([mode]))


def test_policy_pushes_below_the_threshold_and_backs_off_above():
    policy = RepushPolicy(_Constant(TURN_LEFT), _Constant(STRAIGHT), FixedThreshold(math.radians(10.0)))
    start = np.ones(2, dtype=bool)
    obs = np.concatenate([_obs(5.0, PUSH), _obs(15.0, PUSH)])
    actions, state = policy.predict(obs, None, start)
    assert actions.tolist() == [STRAIGHT, BACKWARD_STRAIGHT]
    assert policy.describe_state(state) == ["push", "back-off"]
    assert state[:, 4].tolist() == [0, 1]  # one voluntary re-push
    # Next step: the first still pushes at 9.9 deg; the second, out of contact now, approaches.
    obs = np.concatenate([_obs(9.9, PUSH), _obs(15.0, REPUSH)])
    actions, state = policy.predict(obs, state, np.zeros(2, dtype=bool))
    assert actions.tolist() == [STRAIGHT, TURN_LEFT]
    assert policy.describe_state(state) == ["push", "approach"]
    # The approach ends in push contact: pushing again.
    actions, state = policy.predict(_obs(3.0, PUSH).repeat(2, axis=0), state, np.zeros(2, dtype=bool))
    assert actions.tolist() == [STRAIGHT, STRAIGHT] and policy.describe_state(state) == ["push", "push"]
    # A new episode resets the memory, and an episode starting out of contact approaches.
    actions, state = policy.predict(_obs(3.0, APPROACH).repeat(2, axis=0), state, np.array([True, False]))
    assert policy.describe_state(state)[0] == "approach" and state[0, 4] == 0


def test_a_state_without_episode_start_goes_on_as_sb3s_recurrent_policies() -> None:
    """SB3's recurrent ``predict``: ``state=None`` starts every row, a state without an
    ``episode_start`` starts none. So the plain loop that hands the state back and nothing
    else plays the evaluator's episode."""
    policy = RepushPolicy(_Constant(TURN_LEFT), _Constant(STRAIGHT), FixedThreshold(math.radians(10.0)))
    _, state = policy.predict(_obs(15.0, PUSH), None)
    assert policy.describe_state(state) == ["back-off"]
    assert state[0, 4] == 1  # one voluntary re-push so far
    _, kept = policy.predict(_obs(15.0, REPUSH), state)  # no episode_start: the episode goes on
    _, fresh = policy.predict(_obs(15.0, REPUSH), state, np.ones(1, dtype=bool))
    assert kept[0, 4] == 1 and fresh[0, 4] == 0

    import gymnasium as gym

    import pushenv
    from pushenv.evaluation import PolicyRequest, evaluate, get_protocol

    planner = pushenv.policies.make("repush", "paper")
    protocol = get_protocol("paper")  # its 21 starts
    runs = evaluate(protocol, [PolicyRequest("repush")], workers=1, progress=False)["repush"].results
    env = gym.make(pushenv.ENV_ID, scenario="paper")

    def play(episode, keep_state: bool) -> tuple[bool, int, int]:  # type: ignore[no-untyped-def]
        obs, info = env.reset(seed=episode.seed, options=episode.options)
        done, state, steps = False, None, 0
        while not done:
            action, new_state = planner.predict(obs, state=state, deterministic=True)
            state = new_state if keep_state else None
            obs, _, terminated, truncated, info = env.step(int(action))
            done, steps = terminated or truncated, steps + 1
        return bool(info["is_success"]), int(info["n_repush"]), steps

    expected = [(r.success, r.n_repush, r.steps) for r in runs]
    assert [play(e, keep_state=True) for e in protocol.episodes] == expected
    assert [play(e, keep_state=False) for e in protocol.episodes] != expected  # the plan lives in the state


def _obs_with_gap(gap: float, phi_deg: float = 0.0) -> np.ndarray:
    """Robot at (100, 100) mm facing the goal (200, 200) mm, the object ``gap`` mm off contact at
    ``phi_deg`` from the heading; the env's flag says out of contact (REPUSH)."""
    params = PhysicsParams()
    heading = math.radians(45.0)
    reach = params.contact_distance + gap
    ox = 100.0 + reach * math.cos(heading + math.radians(phi_deg))
    oy = 100.0 + reach * math.sin(heading + math.radians(phi_deg))
    values = [np.array([v]) for v in (100.0, 100.0, heading, ox, oy, 200.0, 200.0)]
    return encode(*values, np.array([REPUSH]))


def test_a_push_goes_on_across_a_micrometre_gap_but_not_a_wide_one():
    """Noise that deflects a push leaves the bodies micrometres apart: that is no lost push."""
    params = PhysicsParams()
    assert in_push_reach(100.0, 100.0, 0.0, 100.0 + params.contact_distance + 0.01, 100.0, params)
    assert not in_push_reach(100.0, 100.0, 0.0, 100.0 + params.contact_distance + 2.5, 100.0, params)
    assert not in_push_reach(100.0, 100.0, math.radians(40.0), 100.0 + params.contact_distance, 100.0, params)
    policy = RepushPolicy(_Constant(TURN_LEFT), _Constant(STRAIGHT), FixedThreshold(math.inf))
    _, state = policy.predict(np.concatenate([_obs(0.0, PUSH)] * 3), None, np.ones(3, dtype=bool))
    obs = np.concatenate([_obs_with_gap(0.01), _obs_with_gap(2.5), _obs_with_gap(0.0, phi_deg=35.0)])
    actions, state = policy.predict(obs, state, np.zeros(3, dtype=bool))
    assert policy.describe_state(state) == ["push", "back-off", "back-off"]
    assert actions.tolist() == [STRAIGHT, BACKWARD_STRAIGHT, BACKWARD_STRAIGHT]
    assert state[:, 4].tolist() == [0, 0, 0]  # lost pushes, not voluntary re-pushes


def test_noisy_particles_keep_pushing_across_deflections():
    """Particles pushed under the noisy scenario's deflection lose contact by micrometres (the env's
    flag) after most steps, but their push goes on: the re-push model must not count that as lost."""
    from pushenv.physics import contact_state
    from pushenv.scenarios import NOISY_DEFAULT

    params = PhysicsParams()
    p = particles_at_deviation(np.zeros(20), (60.0, 60.0), (200.0, 200.0), params)
    paths = push_particles(_Constant(STRAIGHT), p, 3, params, NOISY_DEFAULT, np.random.default_rng(0))
    assert paths.pushing.all()
    gap = np.hypot(paths.object_x[1] - paths.robot_x[1], paths.object_y[1] - paths.robot_y[1]) - params.contact_distance
    assert np.all(gap < 0.1) and np.any(gap > params.contact_tolerance)  # micrometres to a tenth of a mm
    _, flag = contact_state(
        paths.robot_x[1], paths.robot_y[1], paths.robot_theta[1], paths.object_x[1], paths.object_y[1], params
    )
    assert not flag.all()  # the env's own test would have called some of these pushes lost


def test_make_repush_policy_noise_goes_into_the_best_tables_config():
    """A sweep's noise reaches the -best re-push model (its config, so its cache key), not the paper's."""
    from pushenv.scenarios import NOISY_DEFAULT, NoiseConfig

    made = []

    def planners(kind, scenario, **kwargs):
        made.append(kind)
        return _Constant(STRAIGHT)

    loud = NoiseConfig(0.2, math.radians(20.0))
    with pytest.raises(ValueError, match="not both"):
        make_repush_policy("fixed-10-best", "noisy", planners, config=RepushConfig(), noise=loud)
    with pytest.raises(TypeError, match="noise must be a NoiseConfig"):
        make_repush_policy("fixed-10-best", "noisy", planners, noise=0.2)
    assert made == []  # refused before any planner was built
    assert default_config(True, None, "noisy", loud).noise == loud
    assert default_config(True, None, "noisy").noise == NOISY_DEFAULT
    assert default_config(False, None, "noisy", loud).noise == NoiseConfig()  # eq. 9 as printed: no noise


def test_push_only_never_backs_off_while_in_contact():
    policy = RepushPolicy(_Constant(TURN_LEFT), _Constant(STRAIGHT), FixedThreshold(math.inf))
    actions, state = policy.predict(_obs(29.0, PUSH)[0], None, None)  # one observation: a scalar action
    assert int(actions) == STRAIGHT and policy.describe_state(state) == ["push"]


def _tables(threshold_deg: float) -> tuple[RepushTables, RepushConfig]:
    config = RepushConfig(r_max=300.0)
    k, m = len(config.r_grid), len(config.spread_grid)
    grid = config.threshold_grid
    a = int(np.argmin(np.abs(grid - math.radians(threshold_deg))))
    tables = RepushTables(
        config.r_grid,
        config.spread_grid,
        grid,
        np.zeros((k, m)),
        np.full((k, m), a),
        np.full((k, m, len(grid)), 3),
        2,
        np.zeros(2),
        np.zeros(2),
        1,
    )
    return tables, config


def test_value_rule_uses_the_tables_threshold_and_tracks_the_spread():
    tables, config = _tables(12.5)
    policy = RepushPolicy(_Constant(TURN_LEFT), _Constant(STRAIGHT), ValueThreshold(tables, config))
    actions, state = policy.predict(np.concatenate([_obs(12.0, PUSH), _obs(13.0, PUSH)]), None, None)
    assert actions.tolist() == [STRAIGHT, BACKWARD_STRAIGHT]
    assert state[0, 3] == pytest.approx(math.radians(12.5)) and state[0, 2] == 3  # spread moved as tabled


# -- particles -------------------------------------------------------------------------------------------------


def test_particles_after_approach_spread_within_a_cell():
    params = PhysicsParams()
    p = particles_after_approach(500, (120.0, 120.0), (200.0, 200.0), ApproachError(), np.random.default_rng(1), params)
    gap = np.hypot(p.object_x - p.robot_x, p.object_y - p.robot_y)
    assert np.all(gap >= params.contact_distance - 1e-9)  # the contact rule resolved any overlap
    psi = np.degrees(np.abs(deviation(p.robot_x, p.robot_y, p.object_x, p.object_y, p.goal_x, p.goal_y)))
    assert 2.0 < psi.max() < 15.0  # a 5 mm lateral error at 40 mm is about 7 deg


def test_straight_pushing_diverges_and_the_pipeline_builds_tables():
    """Open-loop straight pushing lets psi grow (the instability re-pushing exists for)."""
    params = PhysicsParams()
    p = particles_at_deviation(np.radians([2.0, -2.0]), (60.0, 60.0), (200.0, 200.0), params)
    paths = push_particles(_Constant(STRAIGHT), p, 8, params)
    psi = np.abs(deviation(paths.robot_x, paths.robot_y, paths.object_x, paths.object_y, 200.0, 200.0))
    assert np.all(psi[-1] > psi[0])
    config = RepushConfig(
        r_max=120.0, spread_max=math.radians(10.0), n_particles=5, reapproach="simulated", reapproach_cap=5
    )
    tables = build_tables(_Constant(TURN_LEFT), _Constant(STRAIGHT), config, params)
    assert tables.value.shape == (len(config.r_grid), len(config.spread_grid))
    assert np.all(np.isfinite(tables.value)) and np.all(tables.reapproach_cost == 5)  # turning never arrives


def test_near_the_goal_a_wide_spread_costs_what_its_particles_miss():
    """No distance is terminal by itself: V = 0 comes only from particles that reach the goal."""
    config = RepushConfig(
        r_max=80.0, spread_max=math.radians(30.0), n_particles=5, reapproach="simulated", reapproach_cap=5
    )
    tables = build_tables(_Constant(TURN_LEFT), _Constant(STRAIGHT), config, PhysicsParams())
    at_goal = int(np.flatnonzero(tables.r_grid == 40.0)[0])  # robot 40 mm out: the object dead ahead is at the goal
    assert tables.value[at_goal, 0] == pytest.approx(1.0)  # one step, and the env reports the success
    assert tables.value[at_goal, -1] > 100.0  # a 30 deg spread: most particles miss the goal and are lost


def test_reapproach_cost_from_the_approach_planners_values():
    """d(psi) = backing-off steps + V_approach where the back-off ends, capped (the paper's model)."""
    params = PhysicsParams()
    seen = {}

    class _Valued:
        def value(self, rx, ry, th, ox, oy, gx, gy):
            seen["robot"] = (np.asarray(rx).copy(), np.asarray(ry).copy())
            return np.where(np.asarray(oy) - np.asarray(ry) > np.asarray(ox) - np.asarray(rx), 7.0, 3.0)  # by side

    psi = np.radians([0.0, 10.0, 20.0])
    d = reapproach_values(_Valued(), RepushConfig(backoff_steps=1), params, psi)
    assert d.tolist() == pytest.approx([1 + 3.0, 1 + (7.0 + 3.0) / 2, 1 + (7.0 + 3.0) / 2])  # sides averaged
    back = 100.0 - 10.0 / math.sqrt(2.0)  # one 10 mm step straight back from (100, 100) facing 45 deg
    assert np.allclose(seen["robot"][0], back) and np.allclose(seen["robot"][1], back)
    capped = reapproach_values(_Valued(), RepushConfig(backoff_steps=2, reapproach_cap=6), params, psi)
    assert capped.tolist() == pytest.approx([5.0, (6.0 + 5.0) / 2, (6.0 + 5.0) / 2])  # each side capped at 6
    with pytest.raises(ValueError, match="reapproach"):
        RepushConfig(reapproach="measured")


def test_touching_the_object_off_line_is_no_arrival():
    """An approach that touches the object with |psi| beyond the threshold keeps approaching."""
    policy = RepushPolicy(_Constant(TURN_LEFT), _Constant(STRAIGHT), FixedThreshold(math.radians(10.0)))
    obs = np.concatenate([_obs(15.0, REPUSH), _obs(15.0, REPUSH)])
    _, state = policy.predict(obs, None, np.array([True, True]))  # starts approaching
    obs = np.concatenate([_obs(15.0, PUSH), _obs(4.0, PUSH)])
    actions, state = policy.predict(obs, state, np.zeros(2, dtype=bool))
    assert actions.tolist() == [TURN_LEFT, STRAIGHT] and policy.describe_state(state) == ["approach", "push"]
    # With the planner's own arrival test, the first one arrives too.
    policy.arrived = lambda o: np.ones(len(o), dtype=bool)
    _, state = policy.predict(obs, state, np.zeros(2, dtype=bool))
    assert policy.describe_state(state) == ["back-off", "push"]  # arrived, then 15 deg > 10 deg: re-push


def test_wall_aware_approach_rules_out_leaving_the_workspace():
    from types import SimpleNamespace

    from pushenv_planners.repush import WallAwareApproach

    class _Planner:
        problem = SimpleNamespace(params=PhysicsParams())

        def q_values(self, *state):
            q = np.full((len(state[0]), 20), 5.0)
            q[:, STRAIGHT] = 0.0  # the planner's favourite: straight ahead
            q[:, TURN_LEFT] = 1.0
            return q

        def at_target(self, *state):
            return np.zeros(len(state[0]), dtype=bool)

    guard = WallAwareApproach(SimpleNamespace(approach=_Planner(), act="lookahead"))
    # Facing +x: 5 mm from the right wall straight ahead would leave; 100 mm from it, it would not.
    obs = encode(
        np.array([245.0, 150.0]),
        np.array([100.0, 100.0]),
        np.zeros(2),
        np.array([100.0, 50.0]),
        np.array([200.0, 200.0]),
        np.full(2, 200.0),
        np.full(2, 50.0),
        np.array([APPROACH, APPROACH]),
    )
    actions, _ = guard.predict(obs)
    assert actions.tolist() == [TURN_LEFT, STRAIGHT]
