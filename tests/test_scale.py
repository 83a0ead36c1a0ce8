"""The Ray backend: the same documents as the local pool, its tasks in Ray's workers, bad flags.

One local Ray of 2 CPUs for the module. A planner name registered here exists only in this
process, so the Ray workers get it from a setup hook (a closure: pickled by value).
"""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from pushenv.io import load_json
from scripts import compare

ray = pytest.importorskip("ray")

TIME_FIELDS = ("created_utc", "wall_seconds", "workers", "compute_seconds")  # when, how long, on what


@pytest.fixture(scope="module")
def local_ray(coarse):
    def register(kwargs=coarse):
        import warnings

        from pushenv import policies

        with warnings.catch_warnings():  # Ray may run the hook in a process that has it already
            warnings.simplefilter("ignore")
            policies.register("test-approach-push", "pushenv_planners.loading:approach_push_policy", **kwargs)

    register()
    ray.init(
        num_cpus=2,
        include_dashboard=False,
        log_to_driver=False,
        runtime_env={"worker_process_setup_hook": register},
    )
    yield ray
    ray.shutdown()


def _without_times(value):
    if isinstance(value, dict):
        return {k: _without_times(v) for k, v in value.items() if k not in TIME_FIELDS}
    if isinstance(value, list):
        return [_without_times(v) for v in value]
    return value


def _documents(out, names):
    docs = {}
    for name in names:
        doc = load_json(out / f"{name}.json")
        assert doc["runs"] and "compute_seconds" in doc["summary"][0], name
        docs[name] = _without_times(doc)
    return docs


def test_compare_on_ray_writes_the_documents_of_the_local_pool(local_ray, tmp_path, capsys):
    """Bit for bit: every episode, summary and test (locally in-process: the test planner lives here)."""
    protocol, policies = "paper-small", ["straight", "test-approach-push"]
    common = ["--protocols", protocol, "--policies", *policies, "--no-progress"]
    assert compare.main([*common, "--out", str(tmp_path / "local"), "--workers", "1"]) == 0
    assert compare.main([*common, "--out", str(tmp_path / "ray"), "--ray", "--workers", "2"]) == 0
    out = capsys.readouterr().out
    assert "workers: 1\n" in out and "workers: 2 on Ray\n" in out
    local, on_ray = _documents(tmp_path / "local", [protocol]), _documents(tmp_path / "ray", [protocol])
    assert local == on_ray
    assert load_json(tmp_path / "ray" / f"{protocol}.json")["workers"] == 2
    assert [r["policy"] for r in on_ray[protocol]["summary"]] == policies
    assert on_ray[protocol]["summary"][1]["successes"] > 0, "the planner pushes the object home"


def test_ray_backend_runs_each_task_once_in_a_worker_with_one_thread(local_ray):
    from scripts.backends import RayBackend

    backend = RayBackend(workers=2)
    assert backend.workers == 2
    results = list(backend.map_unordered(lambda x: (x, os.getpid(), os.environ.get("OMP_NUM_THREADS")), range(7)))
    assert sorted(r[0] for r in results) == list(range(7))
    assert all(pid != os.getpid() for _, pid, _ in results) and {r[2] for r in results} == {"1"}
    backend.close()
    assert ray.is_initialized(), "a backend does not shut down a Ray it did not start"


def test_an_error_in_a_task_reaches_the_caller(local_ray):
    from scripts.backends import RayBackend

    with pytest.raises(ZeroDivisionError):
        list(RayBackend().map_unordered(lambda x: 1 // x, [1, 0, 2]))


@pytest.mark.parametrize("module", ["compare", "threshold_sweep", "sweep"])
def test_an_unreachable_address_is_an_argparse_error(tmp_path, capsys, module):
    import importlib

    main = importlib.import_module(f"scripts.{module}").main
    with pytest.raises(SystemExit) as exit_:
        main(["--out", str(tmp_path / "out"), "--ray-address", "127.0.0.1:1"])
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert "argument --ray-address: no Ray cluster answers at 127.0.0.1:1" in err
    assert not (tmp_path / "out").exists(), "nothing made before the flags are checked"


_WITHOUT_RAY = """
import contextlib, io, sys
sys.modules["ray"] = None  # as if Ray were not installed
from scripts import compare, sweep
for main in (compare.main, sweep.main):
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.suppress(SystemExit):
        main(["--out", sys.argv[1], "--ray"])
    print(err.getvalue().strip().splitlines()[-1])
"""


def test_ray_flag_without_ray_says_how_to_install_it(tmp_path):
    """In a fresh process where ``import ray`` fails: compare and sweep refuse ``--ray`` while parsing."""
    result = subprocess.run(
        [sys.executable, "-c", _WITHOUT_RAY, str(tmp_path)], capture_output=True, text=True, timeout=120
    )
    assert result.returncode == 0, result.stderr
    lines = result.stdout.strip().splitlines()
    message = 'error: argument --ray: Ray is not installed; install it with pip install "pushenv[ray]"'
    assert lines == [f"pushenv-compare: {message}", f"pushenv-sweep: {message}"]
    assert list(tmp_path.iterdir()) == []


def test_an_unreachable_ray_address_variable_is_an_argparse_error(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("RAY_ADDRESS", "127.0.0.1:1")
    with pytest.raises(SystemExit) as exit_:
        compare.main(["--out", str(tmp_path / "out"), "--ray"])
    assert exit_.value.code == 2
    assert "argument --ray: RAY_ADDRESS='127.0.0.1:1': no Ray cluster answers" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()
