"""The evaluator: statistics on hand-checked values, protocols, the episode runner."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import pushenv
from pushenv.evaluation import (
    EVAL_SEED_FLOOR,
    PROTOCOLS,
    PolicyRequest,
    evaluate,
    get_protocol,
    parse_policy,
    straight_line_bound,
)
from pushenv.evaluation.policies import RegistryBuilder, StraightPolicy
from pushenv.evaluation.protocols import Episode, Protocol, scaled_noise
from pushenv.evaluation.report import markdown_table, pairwise_mcnemar, results_document, summarize
from pushenv.evaluation.runner import EpisodeResult, PolicyRun, run_episodes
from pushenv.evaluation.stats import discordant_pairs, fisher_exact, mcnemar_exact, wilson_interval
from pushenv.physics import PhysicsParams
from pushenv.scenarios import NOISY_DEFAULT, NoiseConfig

# -- statistics ----------------------------------------------------------------------------------


def test_wilson_interval_matches_hand_computed_values():
    # Table 2's counts: 15/21 is 50-86 %, 12/21 is 36-76 %.
    low, high = wilson_interval(15, 21)
    assert low == pytest.approx(0.5004, abs=1e-4) and high == pytest.approx(0.8619, abs=1e-4)
    low, high = wilson_interval(12, 21)
    assert low == pytest.approx(0.3655, abs=1e-4) and high == pytest.approx(0.7553, abs=1e-4)


def test_wilson_interval_by_hand_at_the_edges():
    # 0/n: the interval is [0, z^2 / (n + z^2)].
    z2 = 1.959963984540054**2
    assert wilson_interval(0, 10) == pytest.approx((0.0, z2 / (10 + z2)))
    assert wilson_interval(10, 10) == pytest.approx((10 / (10 + z2), 1.0))
    assert wilson_interval(0, 0) == (0.0, 1.0)
    with pytest.raises(ValueError):
        wilson_interval(3, 2)


def test_mcnemar_exact_by_hand():
    # 5 discordant pairs all one way: p = 2 / 2^5.
    assert mcnemar_exact(5, 0) == pytest.approx(2 / 32)
    # 10 vs 3: p = 2 (C(13,0)+C(13,1)+C(13,2)+C(13,3)) / 2^13 = 2 * 378 / 8192.
    assert mcnemar_exact(10, 3) == pytest.approx(2 * 378 / 8192)
    assert mcnemar_exact(3, 10) == mcnemar_exact(10, 3)
    assert mcnemar_exact(4, 4) == 1.0 and mcnemar_exact(0, 0) == 1.0
    assert discordant_pairs([True, True, False, False], [True, False, True, True]) == (1, 2)


def test_fisher_exact_matches_scipy():
    # Table 2's counts: 15/21 vs 11/21 gives p = 0.34, vs 12/21 gives 0.52 (scipy agrees to 1e-12).
    assert fisher_exact(15, 21, 11, 21) == pytest.approx(0.34079199794, abs=1e-9)
    assert fisher_exact(15, 21, 12, 21) == pytest.approx(0.52039657335, abs=1e-9)
    assert fisher_exact(3, 3, 0, 3) == pytest.approx(0.1)  # 2 / C(6, 3)


# -- protocols -------------------------------------------------------------------------------------


def test_protocols_are_fixed_and_separate_from_training_seeds():
    paper = get_protocol("paper")
    assert len(paper) == 21 and paper.scenario == "paper"
    for i, episode in enumerate(paper.episodes):
        assert episode.seed == i
        assert episode.options == pushenv.paper_start(math.radians(i - 10))
    for name in ("random", "noisy"):
        p = get_protocol(name)
        assert len(p) >= 500 and all(e.seed >= EVAL_SEED_FLOOR for e in p.episodes)
    assert not {e.seed for e in PROTOCOLS["random"].episodes} & {e.seed for e in PROTOCOLS["noisy"].episodes}
    assert [e.seed for e in get_protocol("random-small").episodes] == list(range(10_000, 10_050))
    with pytest.raises(ValueError, match="unknown protocol 'nope'"):
        get_protocol("nope")
    with pytest.raises(ValueError, match="repeats a seed"):
        Protocol("x", "random", (Episode(1), Episode(1)))


def test_noise_sweep_protocols_share_the_noisy_starts_at_scaled_noise():
    noisy = get_protocol("noisy")
    assert noisy.noise is None and noisy.world_noise == NOISY_DEFAULT
    for scale in (2, 3, 4):
        harsher = get_protocol(f"noisy-{scale}x")
        assert harsher.episodes == noisy.episodes and harsher.scenario == "noisy"
        assert harsher.world_noise.wheel_slip_std == pytest.approx(0.05 * scale)
        assert harsher.world_noise.push_deflection_std == pytest.approx(math.radians(5.0 * scale))
        small = get_protocol(f"noisy-{scale}x-small")
        assert small.world_noise == harsher.world_noise and small.episodes == harsher.episodes[:50]
    with pytest.raises(ValueError, match="noise scale must be"):
        scaled_noise(-1.0)
    with pytest.raises(TypeError, match="noise must be a NoiseConfig"):
        Protocol("x", "random", (Episode(1),), noise=0.1)  # type: ignore[arg-type]


def test_runner_applies_the_protocols_noise():
    """noisy's starts with the noise off are the random scenario's world; more noise changes outcomes."""
    from pushenv.evaluation.runner import run_episodes

    chunk = list(enumerate(get_protocol("noisy-small").episodes))[:8]

    def outcomes(scenario, noise=None):
        return [
            (r.steps, r.success, r.episode_return)
            for r in run_episodes(_SeedEcho(), "echo", scenario, chunk, noise=noise)
        ]

    assert outcomes("noisy", NoiseConfig()) == outcomes("random")
    assert outcomes("noisy", NOISY_DEFAULT) == outcomes("noisy")
    assert outcomes("noisy", scaled_noise(3)) != outcomes("noisy")


def test_evaluate_builds_and_runs_each_policy_under_the_protocols_noise(monkeypatch):
    """evaluate hands the protocol's noise to the policy factory and to the envs of its episodes."""
    from pushenv.evaluation import runner

    built = []

    def build(spec, scenario, noise=None):
        built.append((spec.name, scenario, noise))
        return _SeedEcho()

    monkeypatch.setattr(runner, "_POLICIES", {})
    protocol = get_protocol("noisy-3x-small").subset("tiny", tuple(range(4)))
    runs = evaluate(protocol, [PolicyRequest("echo")], workers=1, progress=False, build=build)
    assert built == [("echo", "noisy", scaled_noise(3))]
    direct = run_episodes(_SeedEcho(), "echo", "noisy", list(enumerate(protocol.episodes)), noise=scaled_noise(3))
    assert [r.steps for r in runs["echo"].results] == [r.steps for r in direct]


def test_the_default_builder_builds_registered_ids_and_names_bad_ones():
    from pushenv.evaluation import RegistryBuilder

    build = RegistryBuilder(progress=False)
    assert isinstance(build(PolicyRequest("straight"), "paper"), StraightPolicy)
    with pytest.raises(ValueError, match="unknown policy 'repush-bst'. Did you mean 'repush-best'"):
        build(PolicyRequest("repush-bst"), "paper")
    with pytest.raises(ValueError, match=r"policy 'straight': bad keyword arguments \['speed'\]"):
        build(PolicyRequest("straight", (("speed", 2),)), "paper")
    with pytest.raises(ValueError, match=r"policy 'straight': unknown scenario 'bogus'"):
        build(PolicyRequest("straight"), "bogus")
    for planner in ("repush-best", "approach", "fixed-10"):  # the planners' loader names the keyword too
        with pytest.raises(ValueError, match=rf"policy '{planner}': bad keyword arguments \['foo'\]"):
            build(PolicyRequest(planner, (("foo", 1),)), "paper")  # not 'progress', which the builder offers


def test_evaluate_refuses_a_policy_requested_twice() -> None:
    """The results are keyed by the policy's label: a repeat would put its episodes twice in one run."""
    protocol = get_protocol("random", 2)
    with pytest.raises(ValueError, match=r"requested more than once: \['straight'\]"):
        evaluate(protocol, [PolicyRequest("straight"), PolicyRequest("repush-best"), PolicyRequest("straight")],
                 workers=1, progress=False)  # fmt: skip


def test_episode_options_may_hold_numpy_arrays() -> None:
    """``env.reset`` takes numpy arrays as options, and so do the evaluator and the SB3 adapter:
    the same episodes as with tuples."""
    from pushenv.sb3_vec import PushSB3VecEnv

    as_arrays = Protocol(
        "mine", "random", tuple(Episode(seed=i, options={"goal": np.array([150.0, 150.0])}) for i in range(3))
    )
    as_tuples = Protocol("mine", "random", tuple(Episode(seed=i, options={"goal": (150.0, 150.0)}) for i in range(3)))
    runs = [
        evaluate(p, [PolicyRequest("straight")], workers=1, progress=False)["straight"] for p in (as_arrays, as_tuples)
    ]
    assert [(r.seed, r.steps, r.success) for r in runs[0].results] == [
        (r.seed, r.steps, r.success) for r in runs[1].results
    ]
    venv = PushSB3VecEnv(2, scenario="random")
    venv.set_options([{"goal": np.array([150.0, 150.0])}] * 2)
    obs = venv.reset()
    np.testing.assert_array_equal(obs[:, 5:7], np.full((2, 2), 150.0, dtype=np.float32))
    venv.set_options([{"goal": np.array([150.0, 150.0])}, {"goal": np.array([150.0, 160.0])}])
    with pytest.raises(ValueError, match="one set of reset options"):
        venv.reset()


def test_policy_specs_parse():
    assert parse_policy("repush:scheme=interp,n=3,x=0.5,flag=true") == PolicyRequest(
        "repush", (("scheme", "interp"), ("n", 3), ("x", 0.5), ("flag", True))
    )


# -- the runner -----------------------------------------------------------------------------------


def test_straight_line_bound():
    params = PhysicsParams()
    assert straight_line_bound((100.0, 200.0), (200.0, 200.0), params) == 9  # 90 mm to the square's edge
    assert straight_line_bound((100.0, 200.0), (211.0, 200.0), params) == 11  # 101 mm -> rounded up
    assert straight_line_bound((195.0, 205.0), (200.0, 200.0), params) == 0


def test_straight_policy_on_paper_succeeds_only_dead_ahead():
    runs = evaluate(get_protocol("paper"), [PolicyRequest("straight")], workers=1, record=[10], progress=False)
    results = runs["straight"].results
    assert [r.success for r in results] == [i == 10 for i in range(21)]
    ahead = results[10]
    assert ahead.steps == ahead.bound == 13  # straight to the goal in the fewest possible steps
    assert ahead.trajectory is not None and len(ahead.trajectory["robot"]) == ahead.steps + 1
    assert all(r.failure for i, r in enumerate(results) if i != 10)


class _SeedEcho:
    """A policy whose actions depend on the batch row's observation only (random-ish but deterministic)."""

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        obs = np.atleast_2d(observation)
        return (np.floor(np.abs(obs[:, 0] * 7.3 + obs[:, 3] * 3.1)) % 20).astype(np.int64), state


def test_results_do_not_depend_on_workers_or_batching(monkeypatch):
    protocol = get_protocol("noisy-small").subset("tiny", tuple(range(8)))
    one = evaluate(protocol, [PolicyRequest("straight")], workers=1, progress=False)
    monkeypatch.setattr("pushenv.evaluation.runner.CHUNK", 3)
    two = evaluate(protocol, [PolicyRequest("straight")], workers=2, progress=False)
    key = [(r.seed, r.success, r.steps, r.episode_return) for r in one["straight"].results]
    assert key == [(r.seed, r.success, r.steps, r.episode_return) for r in two["straight"].results]


def test_runner_matches_a_plain_env_loop():
    """Lockstep batches give what one env stepped alone gives."""
    from pushenv.evaluation.runner import run_episodes

    protocol = get_protocol("noisy-small")
    chunk = list(enumerate(protocol.episodes))[:6]
    results = run_episodes(_SeedEcho(), "echo", protocol.scenario, chunk)
    for (_, episode), result in zip(chunk, results):
        env = gym.make(pushenv.ENV_ID, scenario=protocol.scenario)
        obs, info = env.reset(seed=episode.seed)
        steps, done = 0, False
        while not done:
            action, _ = _SeedEcho().predict(obs)
            obs, _, terminated, truncated, info = env.step(int(action[0]))
            steps += 1
            done = terminated or truncated
        assert (steps, info["is_success"], info["n_repush"]) == (result.steps, result.success, result.n_repush)


def test_sb3_evaluate_policy_agrees_with_the_runner():
    """stable-baselines3's evaluate_policy drives a policy exactly as our runner does."""
    pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    protocol = get_protocol("paper-small")
    ours = evaluate(protocol, [PolicyRequest("straight")], workers=1, progress=False)["straight"].results
    for episode, result in zip(protocol.episodes, ours):
        vec = DummyVecEnv([lambda: Monitor(gym.make(pushenv.ENV_ID, scenario=protocol.scenario))])
        vec.seed(episode.seed)
        vec.set_options(dict(episode.options or {}))
        successes: list[bool] = []

        def callback(local, _globals, successes=successes):
            if local["dones"][0]:
                successes.append(bool(local["infos"][0]["is_success"]))

        returns, lengths = evaluate_policy(
            StraightPolicy(), vec, n_eval_episodes=1, deterministic=True, return_episode_rewards=True, callback=callback
        )
        assert lengths == [result.steps]
        assert returns[0] == pytest.approx(result.episode_return)
        assert successes == [result.success]


# -- reports -----------------------------------------------------------------------------------------


def _fake_run(label: str, outcomes: list[bool]) -> PolicyRun:
    results = [
        EpisodeResult(label, i, 100 + i, "", ok, not ok, False, 10 + i, i % 2, -float(10 + i), 8)
        for i, ok in enumerate(outcomes)
    ]
    return PolicyRun(PolicyRequest(label), results, 0.0)


def test_summary_and_paired_tests():
    a = _fake_run("a", [True] * 6 + [False] * 2)
    b = _fake_run("b", [True, False, False, False, False, False, True, False])
    s = summarize(a)
    assert (s.successes, s.episodes, s.failures) == (6, 8, 2)
    assert s.mean_steps_success == pytest.approx(np.mean(10 + np.arange(6)))
    assert s.mean_steps_all == pytest.approx(np.mean(10 + np.arange(8)))
    assert s.steps_over_bound == pytest.approx(s.mean_steps_success / 8)
    assert s.mean_return == pytest.approx(-np.mean(10 + np.arange(8)))
    tests = pairwise_mcnemar({"a": a, "b": b})
    assert tests["a"]["b"] == {"a_only": 5, "b_only": 1, "p": pytest.approx(mcnemar_exact(5, 1))}
    doc = results_document(get_protocol("paper"), {"a": a, "b": b}, 1.0, 1)
    table = markdown_table(doc)
    assert "mean steps, successes" in table and "mean steps, all episodes" in table
    assert "| a | 8 | 6 | 75.0 %" in table
    assert table.splitlines()[0].endswith("deg, 21 episodes")  # the description's count, not twice
    one = results_document(get_protocol("random", 1), {"a": _fake_run("a", [True])}, 1.0, 1)
    assert markdown_table(one).splitlines()[0].endswith("(1 episode)")


def test_wilson_interval_contains_the_rate_exactly():
    for n in (1, 7, 21, 500):
        for k in range(n + 1):
            low, high = wilson_interval(k, n)
            assert 0.0 <= low <= k / n <= high <= 1.0


@pytest.mark.parametrize(
    ("a_only", "b_only"),
    [(600, 500), (500, 600), (1030, 1000), (5000, 5400), (9000, 11000), (10_001, 10_001), (10_500, 10_000),
     (30_000, 29_000), (60_000, 59_000), (100_000, 0), (3, 1_000_000), (0, 1075), (1100, 0)],
)  # fmt: skip
def test_mcnemar_exact_at_large_counts_agrees_with_scipys_binomial_test(a_only: int, b_only: int) -> None:
    from scipy.stats import binomtest

    expected = binomtest(min(a_only, b_only), a_only + b_only, 0.5).pvalue
    p = mcnemar_exact(a_only, b_only)
    assert 0.0 <= p <= 1.0
    assert p == pytest.approx(expected, rel=1e-8, abs=1e-300)


def test_a_builder_with_resolved_specs_builds_the_same_policies():
    """``RegistryBuilder.resolving`` (what ``evaluate`` hands its workers) is the same builder,
    so a policy built before the chunks is the one used after them (no second build)."""
    from pushenv.evaluation.runner import get_policy

    plain = RegistryBuilder(progress=False)
    resolved = plain.resolving([PolicyRequest("straight")])
    assert resolved.specs and resolved == plain and hash(resolved) == hash(plain)
    assert get_policy(PolicyRequest("straight"), "random", None, plain) is get_policy(
        PolicyRequest("straight"), "random", None, resolved
    )
    assert RegistryBuilder(progress=True) != plain


def test_paper_offgrid_draws_seeded_angles_of_the_paper_range_off_whole_degrees():
    import math

    from pushenv.evaluation.protocols import OFFGRID_MIN_GAP, get_protocol, offgrid_angles
    from pushenv.scenarios import paper_start

    protocol = get_protocol("paper-offgrid")
    angles = offgrid_angles()
    assert len(protocol) == len(angles) == 50 and angles == offgrid_angles()  # seeded: the same every time
    assert all(-10.0 <= d <= 10.0 and abs(d - round(d)) >= OFFGRID_MIN_GAP for d in angles)
    assert [e.seed for e in protocol.episodes] == list(range(100, 150))
    assert protocol.episodes[0].options == paper_start(math.radians(angles[0])) and protocol.scenario == "paper"
    assert offgrid_angles(5, seed=1) != angles[:5]


def test_counts_and_sizes_may_be_numpy_integers() -> None:
    """Counts summed with numpy are np.int64: the statistics and the protocols take them as ints
    (the exact McNemar sums in Python integers, where np.int64 would overflow), bools stay refused."""
    assert wilson_interval(np.int64(3), np.int64(5)) == wilson_interval(3, 5)
    assert mcnemar_exact(np.int64(400), np.int64(420)) == mcnemar_exact(400, 420)
    assert get_protocol("random", np.int64(5)) == get_protocol("random", 5)
    with pytest.raises(TypeError, match="not bools"):
        wilson_interval(np.bool_(True), 5)
    with pytest.raises(ValueError, match="non-negative integer"):
        mcnemar_exact(np.float64(3.0), 4)
