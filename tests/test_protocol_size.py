"""Seeded protocols of any size: the first 500 episodes are the default ones, the seeds follow on."""

from __future__ import annotations

import numpy as np
import pytest

from pushenv.evaluation.protocols import EVAL_SEED_FLOOR, MAX_EPISODES, SEEDED, get_protocol
from scripts import compare, threshold_sweep


@pytest.mark.parametrize("name", list(SEEDED))
def test_a_larger_protocol_starts_with_the_default_one(name):
    default = get_protocol(name)
    larger = get_protocol(name, 2000)
    assert len(larger) == 2000 and larger.name == name
    assert larger.episodes[:500] == default.episodes
    assert [e.seed for e in larger.episodes] == list(range(default.episodes[0].seed, default.episodes[0].seed + 2000))
    assert larger.world_noise == default.world_noise and larger.scenario == default.scenario
    assert get_protocol(name, 20).episodes == default.episodes[:20]


def test_the_largest_random_protocol_stays_off_noisys_seeds_and_training_seeds():
    random, noisy = get_protocol("random", MAX_EPISODES), get_protocol("noisy", MAX_EPISODES)
    assert not {e.seed for e in random.episodes} & {e.seed for e in noisy.episodes}
    assert min(e.seed for e in random.episodes) >= EVAL_SEED_FLOOR


def test_sizes_outside_the_range_or_for_fixed_protocols_are_refused():
    for bad in (0, MAX_EPISODES + 1, 2.5, True):
        with pytest.raises(ValueError, match="episodes must be an integer from 1 to 10000"):
            get_protocol("random", bad)
    with pytest.raises(ValueError, match="protocol 'paper' has a fixed set of 21 episodes"):
        get_protocol("paper", 30)
    assert len(get_protocol("paper", 21)) == 21  # its own size is no change


def test_the_commands_take_episodes_for_the_seeded_protocols_only(capsys):
    assert compare.main(["--protocols", "paper", "--episodes", "30", "--policies", "straight"]) == 2
    assert "--episodes applies to the seeded protocols" in capsys.readouterr().err
    assert compare.main(["--quick", "--episodes", "30", "--policies", "straight"]) == 2
    assert "--episodes and --quick" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        threshold_sweep.main(["--episodes", str(MAX_EPISODES + 1)])
    assert "--episodes: must be at most 10000" in capsys.readouterr().err


def test_compare_runs_a_resized_protocol(tmp_path):
    docs = compare.run(
        compare.build_parser().parse_args(
            ["--protocols", "paper", "random", "--episodes", "7", "--policies", "straight", "--workers", "1"]
            + ["--no-progress", "--out", str(tmp_path)]
        )
    )
    assert [len(r) for r in docs["random"]["runs"].values()] == [7]
    assert [len(r) for r in docs["paper"]["runs"].values()] == [21]


def test_mcnemar_power_by_hand_and_against_scipy():
    from pushenv.evaluation.stats import mcnemar_power

    # A always succeeds, B never: every pair is discordant one way; 5 pairs give p = 2/32 > 0.05, 6 give 2/64.
    assert mcnemar_power(5, 1.0, 0.0) == 0.0
    assert mcnemar_power(6, 1.0, 0.0) == pytest.approx(1.0)
    assert mcnemar_power(100, 0.9, 0.9) < 0.05  # no difference: at most the level
    # 97 % against 95 %, outcomes independent: the sizes of the power study (scipy.stats.binom, summed the same way).
    scipy_stats = pytest.importorskip("scipy.stats")

    def by_scipy(n, p_a, p_b):
        a_only, b_only = p_a * (1 - p_b), (1 - p_a) * p_b
        d = np.arange(1, n + 1)
        total = 0.0
        for k, w in zip(d, scipy_stats.binom.pmf(d, n, a_only + b_only)):
            b = np.arange(k + 1)
            p = np.minimum(1.0, 2 * np.minimum(scipy_stats.binom.cdf(b, k, 0.5), scipy_stats.binom.sf(b - 1, k, 0.5)))
            total += w * scipy_stats.binom.pmf(b, k, a_only / (a_only + b_only))[p <= 0.05].sum()
        return total

    for n in (300, 1600):
        assert mcnemar_power(n, 0.97, 0.95) == pytest.approx(by_scipy(n, 0.97, 0.95), abs=1e-9)
    assert 0.80 <= mcnemar_power(1600, 0.97, 0.95) < mcnemar_power(2000, 0.97, 0.95) < 0.9


def test_mcnemar_exact_on_the_discordant_counts_of_large_protocols():
    """10,000-episode protocols give thousands of discordant pairs: 2^n is beyond a float there."""
    from pushenv.evaluation.stats import mcnemar_exact

    scipy_stats = pytest.importorskip("scipy.stats")
    for a_only, b_only in ((9_000, 850), (600, 540), (5_000, 5_000), (3, 2_500)):
        expected = scipy_stats.binomtest(min(a_only, b_only), a_only + b_only, 0.5).pvalue
        assert mcnemar_exact(a_only, b_only) == pytest.approx(expected, rel=1e-9, abs=1e-300)
    assert mcnemar_exact(10, 3) == pytest.approx(2 * 378 / 8192)
