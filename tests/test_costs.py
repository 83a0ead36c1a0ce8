"""``scripts.costs``: the agents' training compute read from their cards, the planner's build, success
from a ``scripts.unseen`` record, written as a table and a figure."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from pushenv.io import atomic_write_json, load_json
from scripts import costs

pytest.importorskip("stable_baselines3")


def _seed_zero_models(tmp_path: Path) -> Path:
    """A model folder with the shipped seed 0 of each agent on ``random`` (models and cards)."""
    import pushenv_agents

    models = tmp_path / "models"
    models.mkdir()
    for algo in ("ppo", "dqn", "bc"):
        for suffix in (".zip", ".json"):
            source = pushenv_agents.shipped_model_path(algo, "random", 0).with_suffix(suffix)
            shutil.copyfile(source, models / source.name)
    return models


def test_costs_table_and_figure_from_cards_and_a_record(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    models = _seed_zero_models(tmp_path)
    rates = {"ppo@0": 0.97, "dqn@0": 0.9, "bc@0": 0.95, "repush-best": 0.99}
    record = {"scenario": "random", "noise_scale": None, "seeds": [30_000, 30_009],
              "runs": {label: {"success_rate": rate} for label, rate in rates.items()}}  # fmt: skip
    atomic_write_json(tmp_path / "unseen.json", record)
    monkeypatch.setattr(costs, "planner_build_time", lambda scenario: (12.5, 1.0))
    argv = ["--scenario", "random", "--out", str(tmp_path / "out"), "--unseen-json", str(tmp_path / "unseen.json")]
    assert costs.main([*argv, "--agent-models", str(models), "--no-progress"]) == 0
    table = (tmp_path / "out" / "costs_random.md").read_text()
    bc = load_json(models / "bc-random-seed0.json")
    ppo = load_json(models / "ppo-random-seed0.json")
    steps, wall = bc["config"]["env_steps"], bc["config"]["budget_wall_time_s"]
    assert f"| bc | 1 | {steps:,} | {wall:.0f} | 95.0 | 95.0 |" in table
    assert f"| ppo | 1 | {ppo['config']['total_timesteps']:,} | {ppo['training_wall_time_s']:.0f} | 97.0 |" in table
    assert "| repush-best | - | 0 | 12 | 99.0 | 99.0 |" in table and "10 episodes seeded 30000..30009" in table
    assert (tmp_path / "out" / "costs_random.png").read_bytes()[:4] == b"\x89PNG"
    del record["runs"]["bc@0"]
    atomic_write_json(tmp_path / "unseen.json", record)
    assert costs.main([*argv, "--agent-models", str(models), "--no-progress"]) == 2  # a run missing: refused


def test_costs_figure_when_no_run_reaches_half(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Every run below 50 %: the figure's floor falls back to its default (the table and the figure
    are still written, the table after its figure)."""
    models = _seed_zero_models(tmp_path)
    runs = {label: {"success_rate": 0.1} for label in ("ppo@0", "dqn@0", "bc@0", "repush-best")}
    record = {"scenario": "random", "noise_scale": None, "seeds": [1, 2], "runs": runs}
    atomic_write_json(tmp_path / "unseen.json", record)
    monkeypatch.setattr(costs, "planner_build_time", lambda scenario: (1.0, 1.0))
    out = tmp_path / "out"
    argv = ["--scenario", "random", "--out", str(out), "--unseen-json", str(tmp_path / "unseen.json")]
    assert costs.main([*argv, "--agent-models", str(models), "--no-progress"]) == 0
    assert "| ppo | 1 |" in (out / "costs_random.md").read_text()
    assert (out / "costs_random.png").read_bytes()[:4] == b"\x89PNG"


def test_costs_refuses_an_unseen_record_that_is_not_a_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    for given, said in ((tmp_path / "missing.json", "does not exist"), (tmp_path, "is a directory")):
        with pytest.raises(SystemExit) as exit_:
            costs.main(["--scenario", "random", "--out", str(tmp_path / "out"), "--unseen-json", str(given)])
        assert exit_.value.code == 2
        err = capsys.readouterr().err
        assert "--unseen-json" in err and said in err
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())
