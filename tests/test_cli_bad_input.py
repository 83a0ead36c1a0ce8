"""The comparison CLI and the planners' cache name bad input before any work starts."""

import os
import subprocess
import sys

import numpy as np
import pytest

from pushenv_planners.cache import cached_arrays
from scripts.compare import main as compare_main


def test_compare_names_a_bad_policy_keyword(tmp_path, capsys):
    rc = compare_main(
        ["--policies", "straight:foo=1", "--protocols", "paper-small", "--out", str(tmp_path), "--no-progress"]
    )
    assert rc == 2 and "policy 'straight': bad keyword arguments ['foo']" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == [], "nothing written"


def test_compare_refuses_an_out_path_that_is_a_file(tmp_path, capsys):
    target = tmp_path / "results"
    target.write_text("not a directory")
    with pytest.raises(SystemExit) as exit_:
        compare_main(["--policies", "straight", "--protocols", "paper-small", "--out", str(target), "--no-progress"])
    assert exit_.value.code == 2 and "argument --out:" in capsys.readouterr().err
    assert target.read_text() == "not a directory"


def test_a_model_file_spelled_two_ways_is_one_policy(tmp_path, monkeypatch):
    from scripts.policies import refuse_repeats

    monkeypatch.chdir(tmp_path)
    refuse_repeats(["runs/a.zip", "runs/b.zip", "straight"])
    with pytest.raises(ValueError, match=r"repeats a policy: \['./runs/a.zip'\]"):
        refuse_repeats(["runs/a.zip", "./runs/a.zip", str(tmp_path / "runs" / "a.zip")])


def test_the_episodes_note_stays_with_the_default_policies(tmp_path):
    """``--episodes`` on a protocol of fixed episodes says so, also when ``--policies`` is left
    to its default (whose own notes, the agents skipped, come after it)."""
    from scripts import compare

    args = compare.build_parser().parse_args(["--protocols", "paper", "random", "--episodes", "10", "--no-progress"])
    _, _, notes = compare.resolve(args)
    assert "--episodes 10: paper keep their own episodes" in notes


@pytest.mark.parametrize(
    "command",
    [["scripts.compare", "--list-policies"], ["scripts.bench_env", "--steps", "10", "--repeats", "1"]],
)
def test_a_closed_stdout_pipe_ends_a_command_quietly(command):
    """``pushenv-compare --list-policies | head``: the reader gone, the command stops with the
    shell's SIGPIPE code and no traceback (``run_main`` and ``interruptible`` alike)."""
    with subprocess.Popen([sys.executable, "-m", *command], stdout=subprocess.PIPE, stderr=subprocess.PIPE) as proc:
        proc.stdout.close()  # before the command writes anything
        err = proc.stderr.read().decode()
    assert proc.returncode == 141, err
    assert "Traceback" not in err and "BrokenPipe" not in err, err


def test_a_closed_stdout_pipe_ends_training_quietly(tmp_path):
    """``pushenv-train ... | head`` with the reader gone before the last line: 141 and no traceback,
    the run whole on disk."""
    out = tmp_path / "run"
    command = ["scripts.train", "--algo", "dqn", "--scenario", "paper", "--n-envs", "2", "--total-timesteps", "64",
               "--output-dir", str(out), "--no-progress-bar"]  # fmt: skip
    with subprocess.Popen([sys.executable, "-m", *command], stdout=subprocess.PIPE, stderr=subprocess.PIPE) as proc:
        proc.stdout.close()
        err = proc.stderr.read().decode()
    assert proc.returncode == 141, err
    assert "Traceback" not in err and "BrokenPipe" not in err, err
    assert (out / "best_model.zip").is_file() and (out / "learning_curve.json").is_file()


@pytest.mark.parametrize(
    "command",
    [["scripts.compare", "--list-policies"], ["scripts.bench_env", "--steps", "10", "--repeats", "1"]],
)
def test_a_full_stdout_is_one_line_and_exit_code_1(command):
    """``pushenv-compare --list-policies > /dev/full``: no room for the output is said in one line
    (exit code 1), not a traceback nor Python's "Exception ignored" at exit."""
    with open("/dev/full", "wb") as full:
        done = subprocess.run([sys.executable, "-m", *command], stdout=full, stderr=subprocess.PIPE, text=True)
    assert done.returncode == 1, done.stderr
    assert done.stderr.startswith("error: ") and "No space left on device" in done.stderr, done.stderr
    assert "Traceback" not in done.stderr and "Exception ignored" not in done.stderr, done.stderr
    assert len(done.stderr.strip().splitlines()) == 1, done.stderr


def test_a_full_disk_keeps_what_a_command_printed_before(tmp_path):
    """A results file that finds the disk full, stdout a file with room: the table printed before
    the error is kept (block-buffered, as in a pipe), then the one line and exit code 1."""
    code = (
        "import errno, sys\n"
        "from scripts.cli import exit_code\n"
        "def run():\n"
        "    print('| the table |')\n"
        "    raise OSError(errno.ENOSPC, 'No space left on device')\n"
        "sys.exit(exit_code(run, kept=None))\n"
    )
    env = {**os.environ, "PYTHONUNBUFFERED": ""}
    env.pop("PYTHONUNBUFFERED")
    out = tmp_path / "out.txt"
    with open(out, "w") as stdout:
        done = subprocess.run([sys.executable, "-c", code], stdout=stdout, stderr=subprocess.PIPE, text=True, env=env)
    assert done.returncode == 1 and done.stderr == "error: [Errno 28] No space left on device\n", done.stderr
    assert out.read_text() == "| the table |\n"


def test_a_full_disk_while_a_command_writes_is_one_line_and_leaves_no_file(tmp_path, capsys):
    """ENOSPC from a results file: ``error: ...`` and 1; the temporary beside the target is gone."""
    import errno

    from pushenv import io
    from scripts.cli import exit_code

    target = tmp_path / "results.json"

    def write() -> int:  # a write that finds the disk full half-way
        with io.atomic_path(target) as tmp:
            tmp.write_bytes(b"{")
            raise OSError(errno.ENOSPC, "No space left on device")

    assert exit_code(write, kept=None) == 1
    assert capsys.readouterr().err == "error: [Errno 28] No space left on device\n"
    assert list(tmp_path.iterdir()) == []


def test_cache_dir_accepts_str_and_rejects_other_types(tmp_path):
    arrays, hit = cached_arrays("t", {"k": 1}, lambda: {"v": np.arange(3)}, str(tmp_path))
    assert not hit and list(arrays["v"]) == [0, 1, 2]
    _, hit = cached_arrays("t", {"k": 1}, lambda: {"v": np.arange(3)}, str(tmp_path))
    assert hit
    with pytest.raises(TypeError, match="cache_dir"):
        cached_arrays("t", {"k": 1}, lambda: {"v": np.arange(3)}, 5)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("module", "argv", "flag"),
    [
        ("compare", ["--workers", "0"], "--workers"),
        ("compare", ["--workers", "100000000000000000000000"], "--workers"),
        ("compare", ["--workers", str(64 * (os.cpu_count() or 1))], "--workers"),
        ("holdout", ["straight", "--scenario", "random", "--workers", str(64 * (os.cpu_count() or 1))], "--workers"),
        ("sweep", ["--out", "{file}-sweep", "--workers", str(64 * (os.cpu_count() or 1))], "--workers"),
        ("compare", ["--out", ""], "--out"),
        ("compare", ["--out", "/proc/pushenv-results"], "--out"),
        ("threshold_sweep", ["--workers", "-2"], "--workers"),
        ("threshold_sweep", ["--out", "{file}/sub"], "--out"),
        ("soak", ["--steps", "0"], "--steps"),
        ("soak", ["--vector-steps", "-1"], "--vector-steps"),
        ("soak", ["--num-envs", "x"], "--num-envs"),
        ("soak", ["--seed", "-1"], "--seed"),
        ("soak", ["--json", "{file}/counts.json"], "--json"),
        ("soak", ["--json", ""], "--json"),
        ("bench", ["--num-envs", "0"], "--num-envs"),
        ("bench", ["--repeats", "-3"], "--repeats"),
        ("bench_dp", ["--tol", "nan"], "--tol"),
        ("bench_dp", ["--tol", "0"], "--tol"),
        ("bench_dp", ["--seeds", "0"], "--seeds"),
        ("bench_dp", ["--json", "{file}/x.json"], "--json"),
        ("bench_env", ["--steps", "1.5"], "--steps"),
        ("demos", ["--policy", "straight", "--scenario", "paper", "--episodes", "-1"], "--episodes"),
        ("demos", ["--policy", "straight", "--scenario", "paper", "--episodes", "2", "--noise-levels", "0"],
         "--noise-levels"),
        ("train_bc", ["--scenario", "paper", "--seeds", "-1"], "--seeds"),
        ("train_bc", ["--scenario", "paper", "--seeds", "0", "--out", "{file}/sub"], "--out"),
        ("unseen", ["straight", "--scenario", "paper", "--episodes", "0"], "--episodes"),
        ("unseen", ["straight", "--scenario", "paper", "--figure", "misses.txt"], "--figure"),
        ("unseen", ["straight", "--scenario", "paper", "--figure", "misses"], "--figure"),
        ("costs", ["--out", "{file}/sub"], "--out"),
        ("paper_table2", ["--out", "{file}/sub"], "--out"),
        ("paper_table2", ["--out", ""], "--out"),
    ],
)
def test_every_bad_flag_of_every_command_is_an_argparse_error_naming_it(tmp_path, capsys, module, argv, flag):
    """Found while parsing, before any work: exit code 2 and the flag named on stderr."""
    import importlib

    blocker = tmp_path / "a-file"
    blocker.write_text("")
    argv = [a.replace("{file}", str(blocker)) for a in argv]
    main = importlib.import_module(f"scripts.{module}").main
    with pytest.raises(SystemExit) as exit_:
        main(argv)
    assert exit_.value.code == 2
    assert f"argument {flag}:" in capsys.readouterr().err
    assert blocker.read_text() == ""


@pytest.mark.parametrize("out", ["/proc/pushenv-run", "{file}/run"])
def test_train_refuses_an_output_dir_it_cannot_write_before_any_work(tmp_path, capsys, out):
    from scripts import train

    blocker = tmp_path / "a-file"
    blocker.write_text("")
    with pytest.raises(SystemExit) as exit_:
        train.main(["--algo", "ppo", "--scenario", "paper", "--output-dir", out.replace("{file}", str(blocker))])
    assert exit_.value.code == 2 and "--output-dir" in capsys.readouterr().err
    assert blocker.read_text() == ""


def test_a_broken_pipe_that_is_not_stdout_is_an_error(capsys):
    """A policy's own pipe breaking is no closed stdout: one line and exit code 1, not silence."""
    import argparse

    from scripts.cli import run_main

    def run(args):
        raise BrokenPipeError(32, "Broken pipe (a helper process of the policy)")

    assert run_main(argparse.ArgumentParser(), run, []) == 1
    assert "error: [Errno 32] Broken pipe (a helper process of the policy)" in capsys.readouterr().err
