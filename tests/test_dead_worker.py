"""A worker process of the local pool that dies (SIGKILL, as the out-of-memory killer sends)
stops the call with one clear error instead of leaving it waiting for ever.

Each check runs in a subprocess with a time limit, so that a pool that waits again fails the
test instead of hanging the suite; the tasks live in a module written beside the script, which
the pool's workers import.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

TIMEOUT = 60  # [s] for a subprocess that ends in a few seconds when the pool is right
ROOT = Path(__file__).resolve().parents[1]

TASKS = """
import multiprocessing
import os
import signal
import time

import numpy as np


def die_on_3(x):
    if x == 3:
        os.kill(os.getpid(), signal.SIGKILL)
    time.sleep(0.05)
    return x


def exit_on_1(x):
    if x == 1:
        os._exit(3)
    return x


def bad_on_2(x):
    if x == 2:
        raise ValueError("task 2 is bad")
    return x


class OddError(Exception):
    \"\"\"An exception whose __init__ takes other arguments than its args: pickle cannot rebuild it.\"\"\"

    def __init__(self, step, reason):
        super().__init__(f"step {step}: {reason}")


def odd_on_2(x):
    if x == 2:
        raise OddError(2, "no plan")
    return x


def sleep_for(seconds):
    time.sleep(seconds)
    return seconds


class Killer:
    \"\"\"Straight ahead, except that its first call in a worker process kills that process.\"\"\"

    def predict(self, observation, state=None, episode_start=None, deterministic=False):
        if multiprocessing.parent_process() is not None:
            os.kill(os.getpid(), signal.SIGKILL)
        observation = np.asarray(observation)
        return (np.full(len(observation), 6) if observation.ndim == 2 else np.asarray(6)), state


def make(scenario):
    return Killer()


class RayKiller(Killer):
    \"\"\"Its first call in a Ray worker kills that worker (Ray sets RAY_RAYLET_PID in its workers only).\"\"\"

    def predict(self, observation, state=None, episode_start=None, deterministic=False):
        if "RAY_RAYLET_PID" in os.environ:
            os.kill(os.getpid(), signal.SIGKILL)
        return super().predict(observation, state, episode_start, deterministic)


def make_on_ray(scenario):
    return RayKiller()
"""

CHECKS = """
import sys
import time

import dying_tasks as tasks
from pushenv.evaluation.runner import LocalPool, WorkerDied


def killed():
    started = time.monotonic()
    with LocalPool(2) as pool:
        try:
            sorted(pool.map_unordered(tasks.die_on_3, range(8)))
        except WorkerDied as exc:
            assert not isinstance(exc, ValueError), type(exc).__mro__  # not bad input
            print(f"{time.monotonic() - started:.1f}")
            print(exc)
        else:
            raise AssertionError("no error")
        try:
            list(pool.map_unordered(tasks.die_on_3, [0, 1]))
        except WorkerDied as exc:
            print(exc)
        pool.close()
        print(sorted(pool.map_unordered(tasks.die_on_3, [0, 1, 2])))  # new workers after close()


def exited():
    with LocalPool(2) as pool:
        try:
            list(pool.map_unordered(tasks.exit_on_1, range(4)))
        except WorkerDied as exc:
            print(exc)


def raised_by(task, kind):
    with LocalPool(2) as pool:
        try:
            list(pool.map_unordered(task, range(6)))
        except WorkerDied:
            raise
        except kind as exc:
            print(type(exc).__name__, exc)
        print(sorted(pool.map_unordered(task, [0, 1, 3])))  # the pool still works


def raised():
    raised_by(tasks.bad_on_2, ValueError)


def raised_odd():
    raised_by(tasks.odd_on_2, RuntimeError)


def closed():
    pool = LocalPool(2)
    results = pool.map_unordered(tasks.sleep_for, [0.0, 30.0, 30.0])
    print(next(results))
    started = time.monotonic()
    pool.close()  # the two 30 s tasks are running: stopped, not waited for
    print(f"{time.monotonic() - started:.1f}")


if __name__ == "__main__":  # not in the workers, which run this file as __mp_main__
    globals()[sys.argv[1]]()
"""


def run_checks(tmp_path: Path, name: str) -> list[str]:
    """The lines ``CHECKS`` prints for check ``name``; fails on a non-zero exit or after ``TIMEOUT`` s."""
    (tmp_path / "dying_tasks.py").write_text(TASKS)
    (tmp_path / "checks.py").write_text(CHECKS)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(tmp_path), str(ROOT), *sys.path])}
    done = subprocess.run(
        [sys.executable, str(tmp_path / "checks.py"), name],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=TIMEOUT,
    )
    assert done.returncode == 0, done.stderr
    return done.stdout.splitlines()


def test_a_worker_killed_by_sigkill_stops_the_call_with_a_clear_error(tmp_path: Path) -> None:
    seconds, message, later, after_close = run_checks(tmp_path, "killed")
    assert float(seconds) < 20
    assert message.startswith("a worker process died (killed by signal 9, SIGKILL; out of memory?) while running ")
    assert "die_on_3" in message and "of 8 tasks done" in message
    assert message.endswith("the results written so far are whole")
    assert later.startswith("a worker process died (killed by signal 9") and "(0 of 2 tasks done)" in later
    assert after_close == "[0, 1, 2]"


def test_a_worker_that_exits_names_its_exit_code(tmp_path: Path) -> None:
    (message,) = run_checks(tmp_path, "exited")
    assert message.startswith("a worker process died (exit code 3) while running exit_on_1 (")


def test_an_error_in_a_task_is_raised_as_it_is_and_the_pool_goes_on(tmp_path: Path) -> None:
    error, after = run_checks(tmp_path, "raised")
    assert error == "ValueError task 2 is bad"
    assert after == "[0, 1, 3]"


def test_close_stops_the_running_tasks(tmp_path: Path) -> None:
    first, seconds = run_checks(tmp_path, "closed")
    assert first == "0.0"
    assert float(seconds) < 10


def test_a_command_whose_worker_is_killed_exits_1_in_one_line(tmp_path: Path) -> None:
    """``scripts.holdout`` with two workers, each killed by its policy's first call: one line
    naming what happened and what ran, exit code 1, no traceback."""
    (tmp_path / "dying_tasks.py").write_text(TASKS)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(tmp_path), *sys.path])}
    command = [sys.executable, "-m", "scripts.holdout", "dying_tasks:make", "--scenario", "random"]
    command += ["--episodes", "50", "--workers", "2", "--no-progress"]
    done = subprocess.run(command, cwd=ROOT, env=env, capture_output=True, text=True, timeout=TIMEOUT)
    lines = [line for line in done.stderr.splitlines() if line.strip()]
    assert done.returncode == 1, done.stderr
    assert "Traceback" not in done.stderr and len(lines) == 1, done.stderr
    assert lines[0].startswith("error: a worker process died (killed by signal 9, SIGKILL; out of memory?)")
    assert "while running the episodes of holdout-random (" in lines[0]


def test_a_ray_worker_that_dies_is_the_same_one_line(tmp_path: Path) -> None:
    """On Ray (which retries a task whose worker died, 3 times) the same: one line, exit code 1."""
    import pytest

    pytest.importorskip("ray")
    (tmp_path / "dying_tasks.py").write_text(TASKS)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(tmp_path), *sys.path])}
    command = [sys.executable, "-m", "scripts.holdout", "dying_tasks:make_on_ray", "--scenario", "random"]
    command += ["--episodes", "20", "--ray", "--workers", "2", "--no-progress"]
    done = subprocess.run(command, cwd=ROOT, env=env, capture_output=True, text=True, timeout=4 * TIMEOUT)
    errors = [line for line in done.stderr.splitlines() if line.startswith("error:")]
    assert done.returncode == 1, done.stderr
    assert "Traceback" not in done.stderr, done.stderr
    assert errors == [errors[0]] and errors[0].startswith("error: a worker process died (on Ray: WorkerCrashedError)")
    assert "while running the episodes of holdout-random (" in errors[0]


def test_an_error_pickle_cannot_carry_back_is_named_not_taken_for_a_dead_worker(tmp_path: Path) -> None:
    error, after = run_checks(tmp_path, "raised_odd")
    assert error == "RuntimeError OddError: step 2: no plan"
    assert after == "[0, 1, 3]"
