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


def grid_of_flags(*extra: str) -> sweep.Grid:
    return sweep.grid_of(sweep.build_parser().parse_args(["--out", "unused", *FLAGS, *extra]))


@pytest.mark.parametrize(
    ("document", "problem"),
    [
        ({"trials": 5}, "its 'trials' is no object"),
        ({"trials": "x"}, "its 'trials' is no object"),
        ({"grid": 5}, "its 'grid' is no object"),
        ({"grid": "abc"}, "its 'grid' is no object"),
        ({"grid": ["algos"]}, "its 'grid' is no object"),
        ({"grid": None}, "its 'grid' is no object"),
        ([1], "a JSON list, not an object"),
    ],
)
def test_a_sweep_record_of_the_wrong_types_is_one_line_and_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], document: object, problem: str
) -> None:
    out = tmp_path / "sweep"
    out.mkdir()
    if isinstance(document, dict):
        document = {"grid": grid_of_flags().as_dict(), "trials": {}, **document}
    atomic_write_json(out / "sweep.json", document)
    before = (out / "sweep.json").read_bytes()
    assert sweep.main(["--out", str(out), *FLAGS]) == 2
    err = capsys.readouterr().err
    assert err == f"error: {out / 'sweep.json'}: not a sweep record ({problem})\n"
    assert (out / "sweep.json").read_bytes() == before, "nothing rewritten"


def test_the_order_of_an_axis_makes_no_other_grid(tmp_path: Path) -> None:
    """``--seeds 0 1`` then ``--seeds 1 0`` (or the protocols, the hyperparameter values in
    another order) into one folder: the same trials; the record keeps the order it was given."""
    out = tmp_path / "sweep"
    first = grid_of_flags(
        "--seeds", "0", "1", "--hp", "n_steps=32", "n_steps=64", "--protocols", "paper-small", "random-small"
    )
    sweep.write_record(out, first, {}, "running", ["sweep"])
    assert load_json(out / "sweep.json")["grid"]["seeds"] == [0, 1]
    again = grid_of_flags(
        "--seeds", "1", "0", "--hp", "n_steps=64", "n_steps=32", "--protocols", "random-small", "paper-small"
    )
    assert [t.id for t in again.trials()] == [t.id for t in first.trials()]
    assert sweep.previous(out, again) == {}
    other = grid_of_flags(
        "--seeds", "1", "2", "--hp", "n_steps=64", "n_steps=32", "--protocols", "random-small", "paper-small"
    )
    with pytest.raises(ValueError, match=r"another grid \(differs in \['seeds'\]\)"):
        sweep.previous(out, other)


@pytest.mark.parametrize(
    "protocols",
    [
        {"paper-small": {}},
        {"paper-small": {"summary": {}}},
        {"paper-small": {"summary": {"successes": 3, "episodes": 5, "success_rate": "x"}}},
        {"paper-small": {"summary": {"successes": "3", "episodes": 5, "success_rate": 0.6}}},
        {"paper-small": {"summary": {"successes": 3, "episodes": True, "success_rate": 0.6}}},
        {"paper-small": {"summary": {"successes": 6, "episodes": 5, "success_rate": 1.2}}},
        {"paper-small": []},
    ],
)
def test_an_eval_json_the_tables_cannot_read_is_pending_and_run_again(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch, protocols: dict
) -> None:
    """Its training finished (trained.json): only the evaluation runs again (here a stand-in)."""
    from scripts import trial

    out = tmp_path / "sweep"
    first, second = tasks(out)
    finish(first, 3)
    finish(second, 4)
    atomic_write_json(Path(second.folder) / "eval.json", {"trial": second.trial_id, "protocols": protocols})
    assert not trial.eval_is_valid(Path(second.folder) / "eval.json", second.trial_id, second.protocols)
    killed_record(out, {t.trial_id: {"train_seconds": 12.0} for t in (first, second)})

    def no_training(task: sweep.TrialTask, out: Path) -> float:
        raise AssertionError("a finished training is not run again")

    summary = {"successes": 2, "episodes": 5, "success_rate": 0.4}
    monkeypatch.setattr(trial, "_train", no_training)
    monkeypatch.setattr(trial, "_evaluate", lambda task, out: {"paper-small": {"summary": summary, "successes": []}})
    assert sweep.main(["--out", str(out), *FLAGS]) == 0
    assert "2 trials, 1 finished already" in capsys.readouterr().out
    assert load_json(Path(second.folder) / "eval.json")["protocols"]["paper-small"]["summary"] == summary
    table = (out / "sweep.md").read_text()
    assert "3/5, 60.0 %" in table and "2/5, 40.0 %" in table


@pytest.mark.parametrize("seconds", ["abc", None, -1, True, [1]])
def test_a_train_time_the_tables_cannot_show_is_unknown_not_a_crash(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], seconds: object
) -> None:
    """In trained.json (a finished trial: shown as ``-``) and in sweep.json (then trained.json's)."""
    out = tmp_path / "sweep"
    first, second = tasks(out)
    finish(first, 3)
    finish(second, 4)
    atomic_write_json(Path(first.folder) / "trained.json", {"trial": first.trial_id, "train_seconds": seconds})
    trials = {first.trial_id: {}, second.trial_id: {"train_seconds": seconds}}  # sweep.json edited by hand
    atomic_write_json(out / "sweep.json", {"status": "running", "grid": grid_of_flags().as_dict(), "trials": trials})
    assert sweep.main(["--out", str(out), *FLAGS]) == 0, capsys.readouterr().err
    trials = load_json(out / "sweep.json")["trials"]
    assert "train_seconds" not in trials[first.trial_id] and trials[second.trial_id]["train_seconds"] == 12.0
    table = (out / "sweep.md").read_text()
    assert "| defaults | 0 | 3/5, 60.0 % | - |" in table and "| defaults | 1 | 4/5, 80.0 % | 12 |" in table


def test_a_trained_json_that_is_not_valid_is_trained_again(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Not a finished training: the trial trains (resumes) and records a number."""
    from scripts import trial

    out = tmp_path / "sweep"
    task = tasks(out)[0]
    Path(task.folder).mkdir(parents=True)
    atomic_write_json(Path(task.folder) / "trained.json", {"trial": task.trial_id, "train_seconds": "abc"})
    trained: list[str] = []
    monkeypatch.setattr(trial, "_train", lambda task, out: trained.append(task.trial_id) or 3.0)
    summary = {"successes": 2, "episodes": 5, "success_rate": 0.4}
    monkeypatch.setattr(trial, "_evaluate", lambda task, out: {"paper-small": {"summary": summary, "successes": []}})
    record = trial.run_trial(task)
    assert record["status"] == "done" and record["train_seconds"] == 3.0 and trained == [task.trial_id]
    assert load_json(Path(task.folder) / "trained.json")["train_seconds"] == 3.0
