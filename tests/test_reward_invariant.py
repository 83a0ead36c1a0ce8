"""The training reward's invariant: any failure is worth less than any episode that goes on.

Returns are summed here step by step from the rewards (-1 a step, -(1 + failure cost) on the
failing step), so ``pushenv_agents.config.failure_margin`` is checked against hand-computed
discounted returns, not against its own formula.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from pushenv_agents.config import (
    TrainConfig,
    check_failure_invariant,
    failure_margin,
    going_on_cost,
)


def discounted(rewards: list[float], gamma: float) -> float:
    return sum(gamma**t * r for t, r in enumerate(rewards))


def test_a_cheap_failure_beats_going_on_for_ever_by_hand() -> None:
    """gamma 0.9, cost 5: failing on step 3 is -1 - 0.9 - 0.81 * 6 = -6.76; never ending is -10 (and an
    episode cut at step 2 and bootstrapped with that value is -1 - 0.9 + 0.81 * -10 = -10 too)."""
    fail = discounted([-1, -1, -6], 0.9)
    assert fail == pytest.approx(-6.76)
    assert going_on_cost(0.9) == pytest.approx(10.0)
    assert discounted([-1, -1], 0.9) + 0.81 * -10.0 == pytest.approx(-10.0)
    assert fail > -10.0  # the failure is worth more than going on: the invariant is broken
    assert failure_margin(0.9, 5.0) == pytest.approx(1 + 5 - 10)
    with pytest.raises(ValueError, match=r"failure cost 5 at gamma 0.9 .* needs failure_cost > 9 steps"):
        check_failure_invariant(0.9, 5.0)


def test_a_dear_enough_failure_is_worse_than_going_on_by_hand() -> None:
    """gamma 0.9, cost 10: failing on step 3 is -1 - 0.9 - 0.81 * 11 = -10.81 < -10."""
    fail = discounted([-1, -1, -11], 0.9)
    assert fail == pytest.approx(-10.81)
    assert fail < -10.0
    assert check_failure_invariant(0.9, 10.0) == pytest.approx(1.0)


def test_a_terminal_limit_bounds_what_going_on_costs_by_hand() -> None:
    """gamma 0.5, a 3-step terminal limit: going on to it is -1 - 0.5 - 0.25 = -1.75. Cost 0.5: failing
    at once (-1.5) is better; cost 1: failing at once (-2) or on step 2 (-1 - 0.5 * 2 = -2) is worse."""
    assert going_on_cost(0.5, 3) == pytest.approx(1.75)
    assert discounted([-1.5], 0.5) > discounted([-1, -1, -1], 0.5)
    assert failure_margin(0.5, 0.5, 3) == pytest.approx(-0.25)
    assert discounted([-2], 0.5) < -1.75 and discounted([-1, -2], 0.5) == pytest.approx(-2.0)
    assert failure_margin(0.5, 1.0, 3) == pytest.approx(0.25)
    assert going_on_cost(1.0, 3) == 3.0 and going_on_cost(1.0) == math.inf  # undiscounted: the steps


@pytest.mark.parametrize("gamma", [0.5, 0.9, 0.99, 0.999])
@pytest.mark.parametrize("horizon", [None, 1, 7, 40])
@pytest.mark.parametrize("cost", [0.5, 3.0, 40.0, 400.0, 1500.0])
def test_the_margin_says_whether_every_failure_is_worse_than_going_on(
    gamma: float, horizon: int | None, cost: float
) -> None:
    """Every episode that fails at step k (k - 1 steps of -1, then -(1 + cost)) against the same
    history going on instead: to the limit (terminal), or for ever (bootstrapped: the value after
    the history is -1 / (1 - gamma), here the sum of a long run of -1s). The two share the history,
    so the whole returns differ by the futures' returns times gamma**(k - 1); both are summed."""
    limit = horizon or 60
    long_run = discounted([-1.0] * 20_000, gamma)  # going on for ever, to 1e-8 at gamma 0.999
    all_worse = True
    for k in range(1, limit + 1):
        history = [-1.0] * (k - 1)
        fail_future = [-(1.0 + cost)]
        going_on_future = [-1.0] * (horizon - k + 1) if horizon is not None else None
        fail = discounted(history + fail_future, gamma)
        if going_on_future is None:
            going_on = discounted(history, gamma) + gamma ** (k - 1) * long_run
            future_gap = discounted(fail_future, gamma) - long_run
        else:
            going_on = discounted(history + going_on_future, gamma)
            future_gap = discounted(fail_future, gamma) - discounted(going_on_future, gamma)
        assert fail - going_on == pytest.approx(gamma ** (k - 1) * future_gap, abs=1e-9)
        all_worse = all_worse and future_gap < 0
    margin = failure_margin(gamma, cost, horizon)
    assert abs(margin) > 1e-6  # no case of the grid sits on the boundary
    assert (margin > 0) == all_worse


def test_the_recipe_holds_the_invariant_and_a_run_that_breaks_it_is_refused() -> None:
    """The recipe: the registered 400-step limit as a terminal state, the env's failure cost 400,
    gamma 0.999: -401 against at worst -329.8 for going on. A 200-step limit bootstrapped at the
    same cost (-401 against -1000 for never ending) is refused, and so is any breach by gamma."""
    recipe = TrainConfig()
    assert (recipe.train_episode_steps, recipe.bootstrap_time_limit, recipe.failure_cost) == (400, False, 400.0)
    assert recipe.hyper.gamma == 0.999 and TrainConfig(algo="dqn").hyper.gamma == 0.999
    assert failure_margin(0.999, 400.0, 400) == pytest.approx(401 - (1 - 0.999**400) / 0.001)
    assert failure_margin(0.999, 400.0, 400) == pytest.approx(71.19, abs=0.01)
    assert failure_margin(0.999, 400.0) == pytest.approx(-599.0)
    with pytest.raises(ValueError, match=r"TrainConfig.failure_cost: .*-401 .*-1000.*needs failure_cost > 999"):
        TrainConfig(train_episode_steps=200, bootstrap_time_limit=True)
    assert TrainConfig(train_episode_steps=200, bootstrap_time_limit=True, failure_cost=1000.0)
    with pytest.raises(ValueError, match="TrainConfig.failure_cost"):
        TrainConfig(failure_cost=100.0)  # 101 < 329.8 steps of going on
    for bad in (math.nan, -1.0, True):
        with pytest.raises(ValueError, match="failure_cost"):
            failure_margin(0.999, bad)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="gamma"):
        failure_margin(1.5, 400.0)
    with pytest.raises(ValueError, match="horizon"):
        failure_margin(0.999, 400.0, 0)


@pytest.mark.parametrize("target", ["object", "prepush"])
def test_the_shaping_leaves_a_cut_episode_its_unshaped_return_minus_the_first_potential(target: str) -> None:
    """In the training envs (shaping w = 10, gamma 0.999, rewards x 0.1, a 5-step terminal limit)
    a robot turning in place for 5 steps is cut; its shaped discounted return is its unshaped one,
    -(1 - gamma**5) / (1 - gamma) x 0.1, minus Phi(s_0) x 0.1: the potential is 0 at the cut, as at
    any end, so the shaping moves a cut and a failure from the same start alike. For either target."""
    pytest.importorskip("stable_baselines3")
    from pushenv._kernels import potential_one
    from pushenv_agents.envs import make_native_env
    from pushenv_agents.vec_wrappers import TerminalTimeLimit

    gamma, weight, scale, steps = 0.999, 10.0, 0.1, 5
    env = TerminalTimeLimit(
        make_native_env("random", 3, 7, weight, gamma, scale, steps, shaping_target=target),
        weight, gamma, reward_scale=scale, shaping_target=target,
    )  # fmt: skip
    obs = env.reset()
    prepush = float(target == "prepush")
    phi0 = np.array([potential_one(*(float(o[i]) for i in (0, 1, 3, 4, 5, 6)), 40.0, prepush) for o in obs])
    shaped = np.zeros(3)
    for t in range(steps):
        obs, reward, done, infos = env.step(np.zeros(3, dtype=np.int64))  # motion 0: turn left in place
        shaped += gamma**t * reward
        assert done.all() == (t == steps - 1)
    assert all(info["TimeLimit.truncated"] is False for info in infos)  # a terminal state for SB3
    unshaped = -(1 - gamma**steps) / (1 - gamma)
    np.testing.assert_allclose(shaped, scale * (unshaped - phi0), rtol=0, atol=1e-4)
    env.close()
    other = "object" if target == "prepush" else "prepush"
    with pytest.raises(ValueError, match=f"shaping_target '{other}' is not the env's"):
        TerminalTimeLimit(make_native_env("random", 2, 7, weight, gamma, scale, steps, shaping_target=target),
                          weight, gamma, reward_scale=scale, shaping_target=other)  # fmt: skip


def test_the_prepush_potential_is_the_distance_to_the_point_behind_the_object() -> None:
    """Hand-computed: object at (100, 100), goal at (200, 100); the pre-push point is 40 mm behind
    the object, (60, 100). Robot there: Phi = -100 (the object-goal distance) with the pre-push
    target, and -(0 + 100) too with the object target (touching). Robot touching the object's front
    at (140, 100): the object target sees a gap of 0, the pre-push one 80 mm to go."""
    from pushenv._kernels import potential_one

    assert potential_one(60.0, 100.0, 100.0, 100.0, 200.0, 100.0, 40.0, 1.0) == pytest.approx(-100.0)
    assert potential_one(60.0, 100.0, 100.0, 100.0, 200.0, 100.0, 40.0, 0.0) == pytest.approx(-100.0)
    assert potential_one(140.0, 100.0, 100.0, 100.0, 200.0, 100.0, 40.0, 0.0) == pytest.approx(-100.0)
    assert potential_one(140.0, 100.0, 100.0, 100.0, 200.0, 100.0, 40.0, 1.0) == pytest.approx(-180.0)
    # the object on the goal point: no direction to push in, the gap to the object again
    assert potential_one(0.0, 100.0, 100.0, 100.0, 100.0, 100.0, 40.0, 1.0) == pytest.approx(-60.0)


def test_the_shaping_target_reaches_the_reward_and_is_checked() -> None:
    """Both envs and the training config take ``shaping_target``; a bad one is refused by name.
    Object at (100, 100), goal at (200, 100): the pre-push point is (60, 100). Driving 10 mm
    straight at the pre-push point from (20, 100) is paid alike by both targets (10 mm nearer the
    object and the point). Driving 10 mm alongside the object towards the goal, from (90, 160),
    comes 0.8 mm nearer the object (paid by the object target) and goes 5 mm away from the
    pre-push point (charged by that target). Shaping w = 10 over 10 mm at gamma 1: reward = -1 +
    the potential's gain in mm."""
    import gymnasium as gym

    from pushenv.vector import PushVectorEnv
    from pushenv.world import RewardParams

    def first_reward(target: str, robot: tuple[float, float, float]) -> float:
        env = gym.make("pushenv/PushRandom-v0", shaping_weight=10.0, shaping_gamma=1.0, shaping_target=target)
        env.reset(seed=0, options={"robot": robot, "object": (100.0, 100.0), "goal": (200.0, 100.0)})
        assert env.unwrapped.shaping_target == target  # type: ignore[attr-defined]
        reward = float(env.step(6)[1])  # motion 6: 10 mm forward, straight
        env.close()
        return reward

    for target in ("object", "prepush"):
        assert first_reward(target, (20.0, 100.0, 0.0)) == pytest.approx(-1.0 + 10.0, abs=0.2)
    gain_object = math.hypot(10.0, 60.0) - 60.0  # 0.83 mm
    gain_prepush = math.hypot(30.0, 60.0) - math.hypot(40.0, 60.0)  # -5.0 mm
    assert first_reward("object", (90.0, 160.0, 0.0)) == pytest.approx(-1.0 + gain_object, abs=0.2)
    assert first_reward("prepush", (90.0, 160.0, 0.0)) == pytest.approx(-1.0 + gain_prepush, abs=0.2)
    with pytest.raises(ValueError, match="shaping_target"):
        RewardParams(shaping_target="goal")
    with pytest.raises(ValueError, match="shaping_target"):
        PushVectorEnv(2, scenario="random", shaping_target="robot")
    with pytest.raises(ValueError, match="TrainConfig.shaping_target"):
        TrainConfig(shaping_target="behind")
