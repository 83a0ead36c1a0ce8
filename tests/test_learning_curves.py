"""The learning-curve figures across training seeds (agents.plots): reading the model cards, the
bands against env steps and wall-clock time, and the figures written, on synthetic cards."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import pushenv_agents
from pushenv.evaluation.aggregate import stratified_bootstrap_ci
from pushenv.io import CorruptFileError
from pushenv_agents.plots import plot_learning_curves, read_learning_curves, step_band, time_band, time_grid

REPS = 200  # bootstrap resamples in these tests (the figures use BOOTSTRAP_REPS by default)
STEPS = [10_000, 20_000, 30_000, 40_000]


def card(
    algo: str,
    scenario: str,
    seed: int,
    success: list[float],
    reward: list[float],
    wall: list[float | None] | None = None,
    steps: list[int] | None = None,
    selected: int | None = None,
) -> dict[str, Any]:
    """A model card as ``pushenv_agents.ship.ship`` writes it (the fields the figures read, and a few more)."""
    steps = STEPS if steps is None else steps
    wall = [60.0 * (i + 1) * (1 + seed / 10) for i in range(len(steps))] if wall is None else wall
    points = []
    for s, r, m, t in zip(steps, success, reward, wall):
        point: dict[str, Any] = {"timesteps": s, "success_rate": r, "mean_reward": m, "n_episodes": 20}
        if t is not None:
            point["wall_time_s"] = t
        points.append(point)
    chosen = next((p for p in points if p["timesteps"] == selected), points[-1])
    return {
        "name": f"{algo}-{scenario}-seed{seed}",
        "algo": algo,
        "scenario": scenario,
        "selected_checkpoint": {**chosen, "best": True},
        "config": {"algo": algo, "scenario": scenario, "seed": seed, "total_timesteps": steps[-1]},
        "learning_curve": points,
    }


def write(folder: Path, name: str, content: Any) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / name
    path.write_text(json.dumps(content))
    return path


def success_of(algo: str, seed: int) -> list[float]:
    base = 0.1 if algo == "ppo" else 0.0
    return [min(1.0, base + 0.2 * i + 0.05 * seed) for i in range(len(STEPS))]


def reward_of(algo: str, seed: int) -> list[float]:
    return [-400.0 + 100.0 * i + 7.0 * seed + (10.0 if algo == "dqn" else 0.0) for i in range(len(STEPS))]


@pytest.fixture
def models(tmp_path: Path) -> Path:
    """2 algos x 3 seeds on paper, 2 algos x 3 seeds on random; file names that do not follow the
    fields (an old name, a misleading one), a card without a curve and a JSON file that is no card."""
    folder = tmp_path / "models"
    for scenario in ("paper", "random"):
        for algo in ("ppo", "dqn"):
            for seed in range(3):
                name = f"{algo}-{scenario}-seed{seed}.json"
                if (scenario, algo, seed) == ("paper", "ppo", 0):
                    name = "ppo-paper.json"
                if (scenario, algo, seed) == ("random", "dqn", 2):
                    name = "ppo-paper-seed4.json"  # the fields decide, not the name
                write(folder, name, card(algo, scenario, seed, success_of(algo, seed), reward_of(algo, seed)))
    write(folder, "dqn-noisy-seed0.json", {**card("dqn", "noisy", 0, [0.5] * 4, [-1.0] * 4), "learning_curve": []})
    write(
        folder,
        "ppo-noisy-seed1.json",
        {k: v for k, v in card("ppo", "noisy", 1, [0.5] * 4, [-1.0] * 4).items() if k != "learning_curve"},
    )
    write(folder, "notes.json", ["not", "a", "card"])
    return folder


# -- reading the cards --------------------------------------------------------------------------------


def test_cards_are_grouped_by_their_fields(models: Path) -> None:
    grouped = read_learning_curves(models)
    assert list(grouped) == [("paper", "ppo"), ("paper", "dqn"), ("random", "ppo"), ("random", "dqn")]
    for (scenario, algo), seeds in grouped.items():
        assert [s.seed for s in seeds] == [0, 1, 2]
        for s in seeds:
            assert (s.algo, s.scenario) == (algo, scenario)
            np.testing.assert_array_equal(s.timesteps, STEPS)
            np.testing.assert_allclose(s.success_rate, success_of(algo, s.seed))
            np.testing.assert_allclose(s.mean_reward, reward_of(algo, s.seed))
            assert s.selected_timesteps == STEPS[-1] and s.selected_index == len(STEPS) - 1
    assert grouped[("paper", "ppo")][0].source.name == "ppo-paper.json"
    assert grouped[("random", "dqn")][2].source.name == "ppo-paper-seed4.json"
    # cards without a (non-empty) learning curve, and a file that is no card, are skipped
    assert not any(scenario == "noisy" for scenario, _ in grouped)


def test_a_corrupt_card_names_the_file(models: Path) -> None:
    (models / "dqn-paper-seed9.json").write_text('{"algo": "dqn", "learning_curve": [')
    with pytest.raises(CorruptFileError, match="dqn-paper-seed9.json"):
        read_learning_curves(models)


def test_a_malformed_card_names_the_file(tmp_path: Path) -> None:
    bad = card("ppo", "paper", 0, [0.1] * 4, [-1.0] * 4)
    del bad["config"]["seed"]
    write(tmp_path, "ppo-paper-seed0.json", bad)
    with pytest.raises(ValueError, match=r"ppo-paper-seed0.json.*config.seed"):
        read_learning_curves(tmp_path)
    bad = card("ppo", "paper", 0, [0.1, None, 0.3, 0.4], [-1.0] * 4)  # type: ignore[list-item]
    write(tmp_path, "ppo-paper-seed0.json", bad)
    with pytest.raises(ValueError, match=r"ppo-paper-seed0.json: learning_curve\[1\].success_rate"):
        read_learning_curves(tmp_path)


def test_the_same_seed_twice_counts_once_if_equal_and_is_an_error_if_not(models: Path) -> None:
    same = card("ppo", "paper", 1, success_of("ppo", 1), reward_of("ppo", 1))
    write(models, "ppo-paper-copy.json", same)
    assert [s.seed for s in read_learning_curves(models)[("paper", "ppo")]] == [0, 1, 2]
    write(models, "ppo-paper-copy.json", card("ppo", "paper", 1, [0.0] * 4, reward_of("ppo", 1)))
    with pytest.raises(ValueError, match=r"ppo-paper-copy.json.*ppo-paper-seed1.json|ppo-paper-seed1.json.*copy"):
        read_learning_curves(models)


# -- the bands -----------------------------------------------------------------------------------------


def test_the_step_band_is_the_bootstrap_interval_of_the_seeds_mean(models: Path) -> None:
    seeds = read_learning_curves(models)[("paper", "dqn")]
    for metric in ("success_rate", "mean_reward"):
        band = step_band(seeds, metric, reps=REPS)
        np.testing.assert_array_equal(band.x, STEPS)
        assert band.n_seeds == 3
        for j in range(len(STEPS)):
            values = [getattr(s, metric)[j] for s in seeds]
            mean, low, high = stratified_bootstrap_ci(np.array(values)[:, None], statistic=np.mean, reps=REPS)
            assert (band.mean[j], band.low[j], band.high[j]) == (mean, low, high)
            assert band.mean[j] == pytest.approx(np.mean(values))
            assert min(values) - 1e-9 <= low < mean < high <= max(values) + 1e-9  # the seeds differ at every point


def test_the_step_band_uses_the_steps_every_seed_has(tmp_path: Path) -> None:
    write(tmp_path, "a.json", card("ppo", "paper", 0, [0.1, 0.2, 0.3], [-3.0, -2.0, -1.0], steps=[10, 20, 30]))
    write(tmp_path, "b.json", card("ppo", "paper", 1, [0.5, 0.7], [-5.0, -4.0], steps=[20, 30]))
    band = step_band(read_learning_curves(tmp_path)[("paper", "ppo")], "success_rate", reps=REPS)
    np.testing.assert_array_equal(band.x, [20, 30])
    np.testing.assert_allclose(band.mean, [0.35, 0.5])


def test_one_seed_gives_a_band_of_zero_width(tmp_path: Path) -> None:
    write(tmp_path, "ppo-paper.json", card("ppo", "paper", 0, [0.1, 0.5, 0.9, 1.0], [-300.0, -90.0, -30.0, -20.0]))
    (seed,) = read_learning_curves(tmp_path)[("paper", "ppo")]
    band = step_band([seed], "mean_reward", reps=REPS)
    assert band.n_seeds == 1
    np.testing.assert_array_equal(band.mean, seed.mean_reward)
    np.testing.assert_array_equal(band.low, band.mean)
    np.testing.assert_array_equal(band.high, band.mean)
    # what the bootstrap gives for one run
    assert stratified_bootstrap_ci([[-90.0]], statistic=np.mean, reps=REPS) == (-90.0, -90.0, -90.0)


def test_the_time_grid_interpolates_inside_the_range_every_seed_covers(tmp_path: Path) -> None:
    steps = [1, 2, 3]
    write(
        tmp_path, "a.json", card("ppo", "paper", 0, [0.0, 0.5, 1.0], [-30.0, -20.0, -10.0], [10.0, 20.0, 40.0], steps)
    )
    write(tmp_path, "b.json", card("ppo", "paper", 1, [0.2, 0.4, 0.6], [-50.0, -40.0, -30.0], [5.0, 25.0, 30.0], steps))
    seeds = read_learning_curves(tmp_path)[("paper", "ppo")]
    grid, success, reward = time_grid(seeds)
    # from the latest first time (10) to the earliest last one (30), at every seed's time there
    np.testing.assert_allclose(grid, [10.0, 20.0, 25.0, 30.0])
    # a: 0 at 10, 0.5 at 20, then up 0.5 per 20 s; b: 0.2 at 5, up 0.2 per 20 s to 25, then 0.6 at 30
    np.testing.assert_allclose(success, [[0.0, 0.5, 0.625, 0.75], [0.25, 0.35, 0.4, 0.6]])
    np.testing.assert_allclose(reward, [[-30.0, -20.0, -17.5, -15.0], [-47.5, -42.5, -40.0, -30.0]])
    band = time_band(seeds, "success_rate", reps=REPS)
    assert band is not None
    np.testing.assert_allclose(band.mean, success.mean(axis=0))
    for j in range(grid.size):
        expected = stratified_bootstrap_ci(success[:, [j]], statistic=np.mean, reps=REPS)
        assert (band.mean[j], band.low[j], band.high[j]) == expected


def test_missing_wall_times_are_dropped_and_a_restarted_clock_continues(tmp_path: Path) -> None:
    steps = [1, 2, 3, 4, 5]
    wall = [None, 20.0, 50.0, 10.0, 30.0]  # no time at first; the clock restarts after the third point
    write(tmp_path, "a.json", card("ppo", "paper", 0, [0.1, 0.2, 0.3, 0.4, 0.5], [-5.0] * 5, wall, steps))
    (seed,) = read_learning_curves(tmp_path)[("paper", "ppo")]
    np.testing.assert_array_equal(seed.timed, [1, 2, 3, 4])
    np.testing.assert_allclose(seed.times, [20.0, 50.0, 60.0, 80.0])
    grid, success, _ = time_grid([seed])
    np.testing.assert_allclose(grid, [20.0, 50.0, 60.0, 80.0])
    np.testing.assert_allclose(success, [[0.2, 0.3, 0.4, 0.5]])


def test_no_overlap_in_time_or_no_wall_times_gives_no_time_band(tmp_path: Path) -> None:
    steps = [1, 2]
    write(tmp_path, "a.json", card("dqn", "paper", 0, [0.1, 0.2], [-5.0, -4.0], [10.0, 20.0], steps))
    write(tmp_path, "b.json", card("dqn", "paper", 1, [0.1, 0.2], [-5.0, -4.0], [30.0, 40.0], steps))
    write(tmp_path, "c.json", card("dqn", "paper", 2, [0.1, 0.2], [-5.0, -4.0], [None, None], steps))
    seeds = read_learning_curves(tmp_path)[("paper", "dqn")]
    assert time_band(seeds, "mean_reward", reps=REPS) is None  # a and b do not overlap; c is left out
    band = time_band(seeds[1:], "mean_reward", reps=REPS)  # b alone (c has no time)
    assert band is not None and band.n_seeds == 1
    np.testing.assert_allclose(band.x, [30.0, 40.0])
    assert time_band(seeds[2:], "mean_reward", reps=REPS) is None


# -- the figures ------------------------------------------------------------------------------------------


def is_png(path: Path) -> bool:
    return path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_one_figure_per_training_scenario(models: Path, tmp_path: Path) -> None:
    # a seed without any wall time still draws in the step panels
    untimed = card("dqn", "random", 3, success_of("dqn", 3), reward_of("dqn", 3), wall=[None] * 4)
    write(models, "dqn-random-seed3.json", untimed)
    out = tmp_path / "figures"
    written = plot_learning_curves(out, models, reps=50)
    assert written == [out / "learning_curves_paper.png", out / "learning_curves_random.png"]
    for path in written:
        assert path.is_file() and is_png(path) and path.stat().st_size > 20_000
    assert not (out / "learning_curves_noisy.png").exists()  # its cards have no curve
    assert sorted(p.name for p in out.iterdir()) == ["learning_curves_paper.png", "learning_curves_random.png"]


def test_the_package_wrapper_plots_a_single_seed(tmp_path: Path) -> None:
    models = tmp_path / "models"
    write(models, "ppo-noisy-seed0.json", card("ppo", "noisy", 0, [0.1, 0.5, 0.9, 1.0], [-300.0, -90.0, -30.0, -20.0]))
    written = pushenv_agents.plot_learning_curves(tmp_path / "out", models_dir=models)
    assert written == [tmp_path / "out" / "learning_curves_noisy.png"]
    assert is_png(written[0]) and written[0].stat().st_size > 20_000


def test_no_learning_curve_at_all_is_file_not_found(models: Path, tmp_path: Path) -> None:
    for path in models.glob("*-seed*.json"):
        if path.name.startswith(("ppo-paper", "ppo-random", "dqn-paper", "dqn-random")):
            path.unlink()
    (models / "ppo-paper.json").unlink()
    with pytest.raises(FileNotFoundError, match="no learning curves"):
        plot_learning_curves(tmp_path / "out", models)
    assert not (tmp_path / "out").exists()
