"""``python -m scripts.sweep``: a grid of tiny trainings on a local Ray of 2 CPUs, killed and
resumed, with a failing trial, and its bad flags."""

from __future__ import annotations

import fcntl
import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from pushenv.io import load_json
from scripts import sweep
from scripts.sweep_grid import Trial

ray = pytest.importorskip("ray")
pytest.importorskip("stable_baselines3")

TINY = ["--n-envs", "2", "--total-timesteps", "128", "--eval-freq", "64", "--n-eval-episodes", "1"]
TINY += ["--checkpoint-freq", "32", "--protocols", "paper-small", "--no-progress"]


@pytest.fixture(scope="module")
def local_ray():
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()


def _wait_for(condition, timeout: float, proc: subprocess.Popen) -> None:
    end = time.monotonic() + timeout
    while not condition():
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < end, "timed out"
        time.sleep(0.1)


def test_a_killed_sweep_resumes_and_reruns_nothing_finished(tmp_path, capsys):
    """SIGKILL mid-way through the second trial (local pool of 1: in the command's process)."""
    out = tmp_path / "sweep"
    command = [sys.executable, "-m", "scripts.sweep", "--out", str(out), *TINY, "--seeds", "0", "1"]
    command += ["--hp", "n_steps=32", "batch_size=64", "--workers", "1", "--total-timesteps", "512"]
    first, second = out / "ppo-paper-seed0-batch_size=64-n_steps=32", out / "ppo-paper-seed1-batch_size=64-n_steps=32"
    proc = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        _wait_for(lambda: (first / "eval.json").exists(), 120, proc)
        _wait_for(lambda: (second / "config.json").exists(), 60, proc)  # the second trial is training
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.communicate()
    assert not (second / "eval.json").exists()
    trained = (second / "trained.json").exists()  # killed while evaluating: then only that runs again
    started = (second / "config.json").stat().st_mtime_ns
    finished = {name: (first / name).stat().st_mtime_ns for name in ("eval.json", "best_model.zip", "config.json")}

    assert sweep.main(command[3:]) == 0  # the same command again (in this process: the pool of 1 runs here)
    printed = capsys.readouterr().out
    assert "2 trials, 1 finished already" in printed and "running 1 trial(s)" in printed
    assert {name: (first / name).stat().st_mtime_ns for name in finished} == finished  # not run again
    document = load_json(out / "sweep.json")
    assert document["status"] == "complete"
    assert [t["status"] for t in document["trials"].values()] == ["done", "done"]
    if trained:
        assert (second / "config.json").stat().st_mtime_ns == started, "a finished training is not rerun"
    else:
        assert load_json(second / "config.json")["resumed_by"], "the killed trial was resumed by the training code"
    assert load_json(second / "eval.json")["protocols"]["paper-small"]["summary"]["episodes"] == 5
    assert "| batch_size=64, n_steps=32 | 1 | " in (out / "sweep.md").read_text()


def test_a_failing_trial_is_reported_and_the_others_finish(local_ray, tmp_path, capsys):
    out = tmp_path / "sweep"
    argv = ["--out", str(out), *TINY, "--hp", "n_steps=32", "batch_size=1", "batch_size=32", "--ray"]
    assert sweep.main(argv) == 1
    err = capsys.readouterr().err
    bad, good = "ppo-paper-seed0-batch_size=1-n_steps=32", "ppo-paper-seed0-batch_size=32-n_steps=32"
    assert f"trial {bad} failed: AssertionError: `batch_size` must be greater than 1" in err
    trials = load_json(out / "sweep.json")["trials"]
    assert trials[bad]["status"] == "failed" and "batch_size" in trials[bad]["error"]
    assert trials[good]["status"] == "done" and trials[good]["eval"]["paper-small"]["summary"]["episodes"] == 5
    assert load_json(out / "sweep.json")["status"] == "failed"
    assert "| batch_size=1, n_steps=32 | 0 | failed |" in (out / "sweep.md").read_text()

    finished = (out / good / "eval.json").stat().st_mtime_ns
    assert sweep.main(argv) == 1  # only the failed trial runs again
    assert "2 trials, 1 finished already" in capsys.readouterr().out
    assert (out / good / "eval.json").stat().st_mtime_ns == finished

    assert sweep.main([*argv, "--seeds", "0", "1"]) == 2  # another grid into the same folder
    assert "holds a sweep of another grid (differs in ['seeds'])" in capsys.readouterr().err

    fd = os.open(out / ".lock", os.O_RDWR)
    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)  # a sweep holds the folder
    try:
        assert sweep.main(argv) == 2
        assert "another sweep is running in" in capsys.readouterr().err
    finally:
        os.close(fd)


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--algos", "a2c"], "argument --algos: invalid choice: 'a2c'"),
        (["--seeds", "0", "-1"], "argument --seeds: must be an integer >= 0, got -1"),
        (["--total-timesteps", "0"], "argument --total-timesteps: must be an integer >= 1"),
        (["--protocols", "nope"], "argument --protocols: invalid choice: 'nope'"),
        (["--hp", "bogus=1"], "'bogus' is no hyperparameter of ['ppo']"),
        (["--hp", "n_steps=1.5"], "--hp n_steps='1.5': expected an integer"),
        (["--hp", "n_steps=0"], "PPOConfig.n_steps must be a positive integer, got 0"),
        (["--hp", "n_steps=8", "n_steps=8"], "--hp n_steps: a value is given twice"),
        (["--grid", "missing.toml"], "--grid missing.toml: cannot read it"),
        (["--hp", "activation=a/b", "activation=a_b"], "would share the folder ppo-paper-seed0-activation=a_b"),
    ],
)
def test_bad_flags_are_argparse_errors_before_any_work(tmp_path, capsys, argv, message):
    with pytest.raises(SystemExit) as exit_:
        sweep.main(["--out", str(tmp_path / "out"), *argv])
    assert exit_.value.code == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "out").exists(), "nothing made before the flags are checked"


def test_a_grid_file_gives_the_trials_of_the_flags(tmp_path):
    grid = tmp_path / "grid.toml"
    grid.write_text('algos = ["ppo", "dqn"]\nseeds = [0, 1]\n[hp]\nn_epochs = [3, 5]\nnet_arch = [[16, 16]]\n')
    from_file = sweep.grid_of(sweep.build_parser().parse_args(["--out", str(tmp_path / "a"), "--grid", str(grid)]))
    flags = ["--algos", "ppo", "dqn", "--seeds", "0", "1", "--hp", "n_epochs=3", "n_epochs=5", "net_arch=16,16"]
    from_flags = sweep.grid_of(sweep.build_parser().parse_args(["--out", str(tmp_path / "b"), *flags]))
    assert from_file.as_dict() == from_flags.as_dict()
    ids = [t.id for t in from_flags.trials()]
    assert ids[:2] == ["ppo-paper-seed0-n_epochs=3-net_arch=16x16", "ppo-paper-seed1-n_epochs=3-net_arch=16x16"]
    assert len(ids) == 2 * 2 + 2  # n_epochs is PPO's only: DQN runs once per seed
    assert "dqn-paper-seed1-net_arch=16x16" in ids
    json.dumps(from_flags.as_dict())
    bad = tmp_path / "bad.json"
    bad.write_text('{"algoz": ["ppo"]}')
    with pytest.raises(ValueError, match=r"unknown key\(s\) \['algoz'\]"):
        sweep.grid_of(sweep.build_parser().parse_args(["--out", str(tmp_path / "c"), "--grid", str(bad)]))


def test_the_sweep_runs_as_a_module():
    result = subprocess.run([sys.executable, "-m", "scripts.sweep", "--help"], capture_output=True, text=True)
    assert result.returncode == 0 and "--hp" in result.stdout and "--ray-address" in result.stdout
    assert Path(sweep.__file__).name == "sweep.py"


LONG_HP = ["batch_size=64", "n_epochs=1", "clip_range=0.212345678901234", "ent_coef=0.00123456789012345"]
LONG_HP += ["gae_lambda=0.951234567890123", "gamma=0.999123456789012", "learning_rate=0.000312345678901234"]
LONG_HP += ["max_grad_norm=0.512345678901234", "net_arch=16,16,16,16,16,16,16,16", "vf_coef=0.512345678901234"]


def test_a_trial_id_too_long_for_a_file_name_is_cut_and_ends_in_a_hash(tmp_path, capsys):
    """A name past 255 characters keeps its first 238 and ends in 16 hex digits of the whole
    name's SHA-256; the trial trains, and the same command again finds it finished."""
    out = tmp_path / "sweep"
    argv = ["--out", str(out), *TINY, "--workers", "1", "--hp", "n_steps=32", *LONG_HP]
    assert sweep.main(argv) == 0, capsys.readouterr().err
    (folder,) = [p for p in out.iterdir() if p.is_dir()]
    assert len(folder.name) == 255 and folder.name.startswith("ppo-paper-seed0-batch_size=64-clip_range=0.2123")
    assert re.fullmatch(r".*[^-]-[0-9a-f]{16}", folder.name) and (folder / "eval.json").is_file()
    assert sweep.main(argv) == 0
    assert "1 trials, 1 finished already" in capsys.readouterr().out
    grid = sweep.grid_of(sweep.build_parser().parse_args([*argv[:2], "--hp", "n_steps=32", *LONG_HP, "vf_coef=0.6"]))
    ids = [t.id for t in grid.trials()]  # alike up to the cut: the hashes tell them apart
    assert ids[0][:238] == ids[1][:238] and ids[0] != ids[1] and ids[0] == folder.name
    short = Trial("ppo", "paper", 0, (("batch_size", 64), ("n_steps", 32)))
    assert short.id == "ppo-paper-seed0-batch_size=64-n_steps=32"  # a name that fits is as it always was


@pytest.mark.parametrize(
    ("grid", "message"),
    [
        ({"algos": ["a2c"]}, "--algos: 'a2c' is not one of ['ppo', 'dqn']"),
        ({"algos": "ppo"}, 'algos must be a list of values, got "ppo"'),
        ({"algos": [["ppo"]]}, "--algos: \"['ppo']\" is not one of"),
        ({"algos": None}, "algos must be a list of values, got null"),
        ({"seeds": 3}, "seeds must be a list of values, got 3"),
        ({"scenarios": {"paper": 1}}, "scenarios must be a list of values"),
        ({"protocols": "paper-small"}, "protocols must be a list of values"),
        ({"hp": False}, "hp must map each name to a list of values, got false"),
        ({"hp": ""}, "hp must map each name to a list of values"),
        ({"hp": 0}, "hp must map each name to a list of values"),
        ({"hp": []}, "hp must map each name to a list of values"),
        ({"hp": None}, "hp must map each name to a list of values"),
    ],
)
@pytest.mark.parametrize("hp", [[], ["--hp", "n_steps=64"]])
def test_a_grid_file_of_the_wrong_types_is_an_argparse_error_naming_it(tmp_path, capsys, grid, message, hp):
    path = tmp_path / "grid.json"
    path.write_text(json.dumps(grid))
    with pytest.raises(SystemExit) as exit_:  # a tiny training, were it accepted
        sweep.main(["--out", str(tmp_path / "out"), *TINY, "--workers", "1", "--grid", str(path), *hp])
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert f"error: --grid {path}: {message}" in err and "Traceback" not in err
    assert not (tmp_path / "out").exists()
