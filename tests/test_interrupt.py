"""Ctrl-C ends every command with exit code 130 and one line saying what was kept, no traceback,
nothing half-written."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from pushenv.evaluation.manifest import LOCK, MANIFEST, check_folder
from pushenv.io import load_json


def interrupt(*args: Any, **kwargs: Any) -> None:
    raise KeyboardInterrupt


def call(main: Any, argv: list[str]) -> Any:
    """``main(argv)``; a KeyboardInterrupt escaping it fails the test (instead of stopping pytest)."""
    try:
        return main(argv)
    except KeyboardInterrupt:
        pytest.fail("the command let the KeyboardInterrupt out (a traceback)")


def one_line(err: str) -> str:
    lines = [line for line in err.splitlines() if line.strip()]
    assert "Traceback" not in err and len(lines) == 1, err
    assert lines[0].startswith("interrupted: ")
    return lines[0]


def test_compare_interrupted_says_what_it_kept(tmp_path: Path, monkeypatch, capsys) -> None:
    from scripts import compare

    monkeypatch.setattr(compare, "run_protocol", interrupt)
    out = tmp_path / "out"
    argv = ["--protocols", "paper-small", "--policies", "straight", "--out", str(out), "--no-progress"]
    code = call(compare.main, argv)
    assert code == 130
    assert "manifest.json" in one_line(capsys.readouterr().err)
    assert load_json(out / MANIFEST)["status"] == "interrupted" and not check_folder(out).complete


@pytest.mark.parametrize("workers", ["2", "1"])
def test_compare_interrupted_in_a_later_protocol_keeps_the_earlier_ones_report(
    workers: str, tmp_path: Path, monkeypatch, capsys
) -> None:
    """The first protocol's report (written while the second runs, with two workers) is finished
    and listed before the folder is closed as interrupted."""
    from scripts import compare

    real = compare.run_protocol

    def second_interrupted(name: str, *args: Any, **kwargs: Any) -> Any:
        if name != "paper-small":
            raise KeyboardInterrupt
        return real(name, *args, **kwargs)

    monkeypatch.setattr(compare, "run_protocol", second_interrupted)
    out = tmp_path / "out"
    argv = ["--protocols", "paper-small", "random-small", "--policies", "straight", "--out", str(out)]
    assert call(compare.main, [*argv, "--no-progress", "--workers", workers]) == 130
    manifest = load_json(out / MANIFEST)
    assert manifest["status"] == "interrupted"
    listed = set(manifest["files"])
    want = {"paper-small.json", "paper-small.md", "paper-small_success.png", "paper-small_trajectory_straight.png"}
    assert want <= listed and {p.name for p in out.iterdir()} - {MANIFEST, LOCK} == listed
    state = check_folder(out)
    assert not state.complete and not state.changed and set(state.files) == listed
    assert "| straight | 5 | 1 |" in capsys.readouterr().out  # its table was printed


@pytest.mark.parametrize(
    ("module", "target", "argv"),
    [
        ("scripts.threshold_sweep", "run", ["--out", "{tmp}/t"]),
        ("scripts.holdout", "run", ["straight", "--scenario", "random"]),
        ("scripts.soak", "soak_single", ["--steps", "10", "--vector-steps", "0"]),
        ("scripts.record", "record", ["--policy", "straight", "--protocol", "paper", "--episode", "1", "--out",
                                      "{tmp}/e.gif"]),
        ("scripts.bench_env", "gym", ["--steps", "10", "--repeats", "1"]),
        ("pushenv_agents.train", "train", ["--output-dir", "{tmp}/run", "--total-timesteps", "64"]),
        ("scripts.demos", "collect", ["--policy", "straight", "--scenario", "paper", "--episodes", "2", "--root",
                                      "{tmp}/d"]),
        ("scripts.train_bc", "demonstrations", ["--scenario", "paper", "--seeds", "0", "--out", "{tmp}/bc"]),
        ("scripts.unseen", "play", ["straight", "--scenario", "paper", "--episodes", "2"]),
        ("scripts.costs", "agent_costs", ["--scenario", "paper", "--out", "{tmp}/costs"]),
        ("scripts.paper_table2", "run_rows", ["--out", "{tmp}/table2"]),
    ],
)  # fmt: skip
def test_every_command_interrupted_exits_130_in_one_line(
    module: str, target: str, argv: list[str], tmp_path: Path, monkeypatch, capsys
) -> None:
    import importlib

    mod = importlib.import_module(module)
    if target == "gym":

        class NoGym:
            make = staticmethod(interrupt)

        monkeypatch.setattr(mod, "gym", NoGym)
    else:
        monkeypatch.setattr(mod, target, interrupt)
    assert call(mod.main, [a.replace("{tmp}", str(tmp_path)) for a in argv]) == 130
    one_line(capsys.readouterr().err)
    assert not (tmp_path / "e.gif").exists()
    assert not [p for p in tmp_path.rglob("*") if ".pushenv-tmp-" in p.name]


SLOW_POLICY = """
import time

import numpy as np


class Slow:
    \"\"\"Straight ahead, 50 ms a call: the episodes outlast the test's wait, however fast the env.\"\"\"

    def predict(self, observation, state=None, episode_start=None, deterministic=False):
        time.sleep(0.05)
        observation = np.asarray(observation)
        return (np.full(len(observation), 6) if observation.ndim == 2 else np.asarray(6)), state


def make(scenario):
    return Slow()
"""


def test_a_real_ctrl_c_to_the_comparison_and_its_workers(tmp_path: Path) -> None:
    """SIGINT to the whole process group (as a terminal's Ctrl-C): the workers stay quiet, the
    command says once what it kept."""
    out = tmp_path / "out"
    (tmp_path / "slow_policies.py").write_text(SLOW_POLICY)
    command = [sys.executable, "-m", "scripts.compare", "--protocols", "random", "noisy", "--episodes", "1000"]
    command += ["--policies", "slow_policies:make", "--out", str(out), "--workers", "2", "--no-progress"]
    env = {**os.environ, "PYTHONUNBUFFERED": "1", "PYTHONPATH": os.pathsep.join([str(tmp_path), *sys.path])}
    root = Path(__file__).resolve().parents[1]
    proc = subprocess.Popen(
        command,
        cwd=root,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),  # as a shell starts it (xdist ignores it)
    )
    try:
        assert proc.stdout is not None
        line = proc.stdout.readline()
        assert line.startswith("policies: "), line
        import time

        time.sleep(1.5)  # the workers are running episodes
        os.killpg(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 130, err
    one_line(err)
    assert load_json(out / MANIFEST)["status"] == "interrupted"


def test_an_interrupted_comparison_waits_for_its_side_figures(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Ctrl-C while the episodes run: the figures drawn in a thread meanwhile are finished before
    the command leaves (a thread left running meets the interpreter's exit inside compiled code)."""
    import threading
    import time

    from scripts import compare

    finished = threading.Event()

    def slow_side_figures(*args: object, **kwargs: object) -> list[Path]:
        time.sleep(1.0)
        finished.set()
        return []

    def interrupted(*args: object, **kwargs: object) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(compare, "side_figures", slow_side_figures)
    monkeypatch.setattr(compare, "run_protocol", interrupted)
    monkeypatch.setattr(compare, "overlapping", lambda backend: True)  # the figures in a thread
    argv = ["--protocols", "paper", "--policies", "straight", "--out", str(tmp_path / "out"), "--workers", "1"]
    args = compare.build_parser().parse_args([*argv, "--no-progress"])
    with pytest.raises(KeyboardInterrupt):
        compare.run(args)
    assert finished.is_set()
