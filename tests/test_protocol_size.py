"""Seeded protocols of any size: the first 500 episodes are the default ones, the seeds follow on."""

from __future__ import annotations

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
