"""Across-seed statistics on hand-computed cases, simulated data and rliable's values."""

from __future__ import annotations

import numpy as np
import pytest

from pushenv.evaluation.aggregate import iqm, probability_of_improvement, stratified_bootstrap_ci

# A fixed sample (5 seeds x 3 tasks) and what rliable 1.2.0 (with pandas 2) gave for it:
# get_interval_estimates(..., reps=50000) of aggregate_iqm / aggregate_mean, and
# probability_of_improvement's point estimate.
PPO = [
    [0.944, 0.985, 0.966],
    [0.884, 0.895, 0.981],
    [0.851, 0.973, 0.97],
    [0.92, 0.895, 0.892],
    [0.888, 0.917, 0.926],
]
DQN = [
    [0.771, 0.948, 0.867],
    [0.799, 0.946, 0.636],
    [0.614, 0.795, 0.568],
    [0.564, 0.756, 0.736],
    [0.917, 0.802, 0.756],
]
RLIABLE = {
    "ppo_iqm": (0.925, 0.90222, 0.94967),
    "ppo_mean": (0.9258, 0.90827, 0.94307),
    "dqn_iqm": (0.76867, 0.70233, 0.83344),
    "dqn_mean": (0.765, 0.71207, 0.8188),
    "poi_ppo_dqn": 0.88,
}


def test_iqm_of_known_samples():
    assert iqm(np.arange(1, 9)) == pytest.approx(4.5)  # mean of 3, 4, 5, 6
    assert iqm([0.0, 1.0, 1.0, 1.0, 100.0]) == pytest.approx(1.0)  # one outlying seed on each side cut
    assert iqm([[0.2, 0.4], [0.6, 0.8]]) == pytest.approx(0.5)  # runs and tasks pooled
    with pytest.raises(ValueError, match="must be finite"):
        iqm([0.5, np.nan])
    with pytest.raises(ValueError, match=r"shape \(runs, tasks\)"):
        iqm(np.zeros((0, 3)))


def test_estimates_and_intervals_agree_with_rliable_on_a_fixed_sample():
    for name, scores in (("ppo", PPO), ("dqn", DQN)):
        for stat, fn in (("iqm", iqm), ("mean", lambda x: float(np.mean(x)))):
            point, low, high = stratified_bootstrap_ci(scores, fn, reps=20000, seed=1)
            ref = RLIABLE[f"{name}_{stat}"]
            assert point == pytest.approx(ref[0], abs=1e-4)
            assert low == pytest.approx(ref[1], abs=0.006) and high == pytest.approx(ref[2], abs=0.006)
    assert probability_of_improvement(PPO, DQN) == pytest.approx(RLIABLE["poi_ppo_dqn"], abs=1e-12)


def test_the_bootstrap_interval_covers_the_truth_about_as_often_as_it_says():
    rng = np.random.default_rng(3)
    truth, trials = 0.7, 200
    covered = 0
    for k in range(trials):
        sample = rng.normal(truth, 0.1, size=(20, 1))
        _, low, high = stratified_bootstrap_ci(sample, lambda x: float(np.mean(x)), reps=400, seed=k)
        covered += low <= truth <= high
    assert 0.88 <= covered / trials <= 0.99  # nominal 95 %; the percentile interval runs a little narrow


def test_the_bootstrap_agrees_with_scipys_percentile_interval():
    import scipy.stats as scipy_stats  # the dev extra's

    sample = np.random.default_rng(5).uniform(0.5, 1.0, size=12)
    ours = stratified_bootstrap_ci(sample, lambda x: float(np.mean(x)), reps=20000, seed=0)
    theirs = scipy_stats.bootstrap((sample,), np.mean, n_resamples=20000, method="percentile", random_state=0)
    assert ours[1] == pytest.approx(theirs.confidence_interval.low, abs=0.005)
    assert ours[2] == pytest.approx(theirs.confidence_interval.high, abs=0.005)


def test_the_bootstrap_is_seeded_and_resamples_within_each_task():
    scores = [[0.0, 1.0], [0.0, 1.0], [0.0, 1.0]]  # no spread within a task: every resample is the same
    assert stratified_bootstrap_ci(scores, lambda x: float(np.mean(x)), reps=50) == (0.5, 0.5, 0.5)
    a = stratified_bootstrap_ci(PPO, reps=300, seed=4)
    assert a == stratified_bootstrap_ci(PPO, reps=300, seed=4) and a != stratified_bootstrap_ci(PPO, reps=300, seed=5)


def test_probability_of_improvement_of_identical_and_dominating_score_sets():
    assert probability_of_improvement(PPO, PPO) == pytest.approx(0.5)
    better = np.asarray(DQN) + 1.0
    assert probability_of_improvement(better, DQN) == 1.0 and probability_of_improvement(DQN, better) == 0.0
    seeds = np.array([[1, 0, 1, 1], [1, 1, 1, 0]])  # an agent's two seeds, per episode (success)
    planner = np.array([[1, 1, 0, 1]])  # one deterministic run on the same episodes
    # per episode, over the seeds: two ties (0.5); a loss and a tie (0.25); two wins (1); a tie and a loss
    expected = np.mean([0.5, 0.25, 1.0, 0.25])
    assert probability_of_improvement(seeds, planner) == pytest.approx(expected)
    with pytest.raises(ValueError, match="same tasks"):
        probability_of_improvement(seeds, planner[:, :3])


def test_the_batched_statistics_equal_one_call_per_resample():
    for statistic in (iqm, np.mean):
        batched = stratified_bootstrap_ci(PPO, statistic, reps=400, seed=2)
        looped = stratified_bootstrap_ci(PPO, lambda x, f=statistic: float(f(x)), reps=400, seed=2)
        assert batched == pytest.approx(looped, abs=1e-12)
