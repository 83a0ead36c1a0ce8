"""A resumed sweep takes every trial's state from its folder, not from what sweep.json last said.

The trials' files are written here as a killed run leaves them (no training: milliseconds).
"""

from __future__ import annotations

from pathlib import Path

import pytest

from pushenv.io import atomic_write_json, load_json
from scripts import sweep

pytest.importorskip("stable_baselines3")

FLAGS = ["--algos", "ppo", "--scenarios", "paper", "--seeds", "0", "1", "--protocols", "paper-small"]
FLAGS += ["--total-timesteps", "128", "--workers", "1", "--no-progress"]


def tasks(out: Path) -> list[sweep.TrialTask]:
    args = sweep.build_parser().parse_args(["--out", str(out), *FLAGS])
    return sweep.tasks_of(sweep.grid_of(args), out)


def finish(task: sweep.TrialTask, successes: int) -> None:
    """The files of a trial that trained and evaluated: trained.json, then eval.json."""
    folder = Path(task.folder)
    atomic_write_json(folder / "trained.json", {"trial": task.trial_id, "train_seconds": 12.0})
    summary = {"successes": successes, "episodes": 5, "success_rate": successes / 5}
    document = {"trial": task.trial_id, "protocols": {"paper-small": {"summary": summary}}}
    atomic_write_json(folder / "eval.json", document)


def killed_record(out: Path, trials: dict[str, dict]) -> None:
    args = sweep.build_parser().parse_args(["--out", str(out), *FLAGS])
    grid = sweep.grid_of(args)
    sweep.write_record(out, grid, trials, "running", ["sweep"])


def test_a_trial_finished_on_disk_but_pending_in_the_record_is_done_on_resume(tmp_path: Path, capsys) -> None:
    """Killed between a trial's eval.json and the sweep.json update (both trials, here)."""
    out = tmp_path / "sweep"
    first, second = tasks(out)
    finish(first, 3)
    finish(second, 4)
    done = {"status": "done", "eval": load_json(Path(first.folder) / "eval.json")["protocols"]}
    killed_record(out, {first.trial_id: done, second.trial_id: {"status": "pending"}})
    assert sweep.main(["--out", str(out), *FLAGS]) == 0  # nothing to train
    assert "2 trials, 2 finished already" in capsys.readouterr().out
    document = load_json(out / "sweep.json")
    assert document["status"] == "complete"
    assert {t: r["status"] for t, r in document["trials"].items()} == {first.trial_id: "done", second.trial_id: "done"}
    assert document["trials"][second.trial_id]["eval"]["paper-small"]["summary"]["successes"] == 4
    assert document["trials"][first.trial_id]["eval"]["paper-small"]["summary"]["successes"] == 3  # from disk
    table = (out / "sweep.md").read_text()
    assert "3/5, 60.0 %" in table and "4/5, 80.0 %" in table and "pending" not in table


def test_a_trial_done_in_the_record_without_its_eval_is_run_again(tmp_path: Path) -> None:
    out = tmp_path / "sweep"
    first, second = tasks(out)
    finish(first, 3)
    records = {first.trial_id: {"status": "done"}, second.trial_id: {"status": "done", "eval": {"x": 1}}}
    trials, todo = sweep.state_on_disk(out, [first, second], records)
    assert [t.trial_id for t in todo] == [second.trial_id]
    assert trials[second.trial_id] == {"status": "pending"}
    assert trials[first.trial_id]["status"] == "done" and trials[first.trial_id]["train_seconds"] == 12.0
    (Path(first.folder) / "eval.json").write_text('{"trial": "another", "protocols": {"paper-small": {}}}')
    assert [t.trial_id for t in sweep.state_on_disk(out, [first, second], records)[1]] == [
        first.trial_id, second.trial_id,
    ]  # fmt: skip


def test_the_final_status_is_derived_from_every_trial() -> None:
    assert sweep.final_status({"a": {"status": "done"}, "b": {"status": "done"}}) == "complete"
    assert sweep.final_status({"a": {"status": "done"}, "b": {"status": "pending"}}) == "incomplete"
    assert sweep.final_status({"a": {"status": "failed"}, "b": {"status": "pending"}}) == "failed"
