"""``python -m scripts.compare`` end to end on a small protocol, and its bad-input errors."""

from __future__ import annotations

import subprocess
import sys

import pytest
from conftest import paper_frame_kwargs

from pushenv.evaluation.manifest import check_folder
from pushenv.evaluation.protocols import get_protocol
from pushenv.io import load_json
from scripts import compare


def test_compare_writes_json_table_and_figures(tmp_path, capsys):
    code = compare.main(
        [
            "--protocols",
            "paper-small",
            "--policies",
            "straight",
            "--out",
            str(tmp_path),
            "--workers",
            "1",
            "--no-progress",
        ]
    )
    assert code == 0
    doc = load_json(tmp_path / "paper-small.json")
    assert doc["protocol"] == "paper-small" and doc["episodes"] == 5
    (summary,) = doc["summary"]
    assert summary["policy"] == "straight" and summary["successes"] == 1  # only phi_0 = 0 is dead ahead
    assert len(doc["runs"]["straight"]) == 5
    table = (tmp_path / "paper-small.md").read_text()
    assert "| straight | 5 | 1 | 20.0 %" in table
    for name in ("paper-small_success.png", "paper-small_trajectory_straight.png"):
        assert (tmp_path / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    out = capsys.readouterr().out
    assert "| straight | 5 | 1 |" in out and "manifest.json" in out
    assert "McNemar" not in out
    state = check_folder(tmp_path)
    assert state.complete and not state.foreign
    assert {"paper-small.json", "paper-small.md", "paper-small_success.png"} <= set(state.files)


def test_compare_writes_the_noise_sweep(tmp_path, capsys):
    """Protocols with the same starts at different noise give a sweep table and figure."""
    protocols = ["noisy-small", "noisy-3x-small"]
    args = ["--protocols", *protocols, "--policies", "straight", "--out", str(tmp_path), "--workers", "1"]
    assert compare.main([*args, "--no-progress"]) == 0
    docs = [load_json(tmp_path / f"{p}.json") for p in protocols]
    assert docs[1]["noise"]["push_deflection_std"] == pytest.approx(3 * docs[0]["noise"]["push_deflection_std"])
    table = (tmp_path / "noise_sweep.md").read_text()
    assert "`noisy-small` (5 %, 5 deg)" in table and "`noisy-3x-small` (15 %, 15 deg)" in table
    assert "| straight | 0/50, 0.0 %" in table
    assert (tmp_path / "noise_sweep.png").read_bytes()[:4] == b"\x89PNG"
    assert compare.noise_sweeps([get_protocol("random-small"), get_protocol("noisy-small")]) == []
    assert {"noise_sweep.md", "noise_sweep.png"} <= set(check_folder(tmp_path).files)


def test_compare_rejects_bad_names_before_any_work(tmp_path, capsys):
    assert compare.main(["--protocols", "paper", "nope", "--out", str(tmp_path)]) == 2
    assert "unknown protocol(s) ['nope']" in capsys.readouterr().err
    assert compare.main(["--protocols", "paper", "--policies", "straight", "bogus", "--out", str(tmp_path)]) == 2
    assert "unknown policy 'bogus'" in capsys.readouterr().err
    assert compare.main(["--policies", "missing/model.zip", "--out", str(tmp_path)]) == 2
    assert "model file 'missing/model.zip' not found" in capsys.readouterr().err
    assert not any(tmp_path.iterdir())


def test_compare_help_runs_as_a_module():
    result = subprocess.run([sys.executable, "-m", "scripts.compare", "--help"], capture_output=True, text=True)
    assert result.returncode == 0 and "--protocols" in result.stdout and "--quick" in result.stdout


def test_compare_runs_the_repush_family_end_to_end(tmp_path, capsys, coarse_planners, monkeypatch):
    """The re-push policies (value-based, fixed, push-only) on coarse grids, cached in a tmp dir,
    registered for this test as a user registers a policy."""
    import math

    from pushenv import policies

    policies.ids()
    monkeypatch.setattr(policies, "registry", dict(policies.registry))
    factory = "pushenv_planners.repush.factory:repush_policy"
    planners = paper_frame_kwargs(coarse_planners)  # the paper-frame rows: the approach grid is the push grid's
    policies.register("test-repush", factory, rule="repush", **planners)
    policies.register("test-fixed-10", factory, rule="fixed", deg=10.0, **planners)
    policies.register("test-push-only", factory, rule="push-only", **planners)
    out = tmp_path / "results"
    names = ["test-repush", "test-fixed-10", "test-push-only"]
    args = ["--protocols", "paper-small", "--policies", *names, "--out", str(out), "--workers", "1", "--no-progress"]
    assert compare.main(args) == 0
    doc = load_json(out / "paper-small.json")
    assert [s["policy"] for s in doc["summary"]] == names
    for s in doc["summary"]:
        assert s["episodes"] == 5 and 0 <= s["successes"] <= 5
        assert s["wilson_low"] <= s["success_rate"] <= s["wilson_high"]
    assert set(doc["mcnemar"]["test-repush"]) == {"test-fixed-10", "test-push-only"}
    for figure in ("paper-small_success.png", "test-repush_value_map.png", "test-repush_particles.png"):
        assert (out / figure).read_bytes()[:4] == b"\x89PNG"
    trajectory = doc["runs"]["test-repush"][0]
    assert trajectory["seed"] == 0 and not math.isnan(trajectory["steps"])
    assert any((tmp_path / "cache").glob("repush-*.npz"))  # the eq. 9 tables were cached
    assert "test-repush_value_map.png" in check_folder(out).files


def test_the_default_policies_are_checked_without_loading_an_agent_in_this_process():
    """The names are checked (an agent's model files exist) in the comparison's process; the
    agents' seeds are loaded only in the workers that run them, so torch is never imported here."""
    code = (
        "import sys\n"
        "from scripts import compare\n"
        "args = compare.build_parser().parse_args(['--protocols', 'random-small', '--no-progress'])\n"
        "protocols, specs, notes = compare.resolve(args)\n"
        "seeds = compare.specs_for(specs, 'random', False, [], None)[0]\n"
        "agents = [s.name for s in seeds if not compare.built_here(s)]\n"
        "print(len(agents), 'torch' in sys.modules, 'stable_baselines3' in sys.modules)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out[1:] == ["False", "False"], out
    from scripts.policies import agents_installed

    assert (int(out[0]) > 0) == agents_installed()  # the shipped models: ppo@0 .. dqn@4


def test_background_work_returns_its_value_or_raises_in_the_callers_thread():
    assert compare.Background(lambda: 41 + 1).result() == 42
    with pytest.raises(ZeroDivisionError):
        compare.Background(lambda: 1 / 0).result()
    calls = []
    later = compare.RunNow(lambda: calls.append(1) or len(calls))
    assert calls == [] and later.result() == 1  # runs when asked, in this thread


OWN_POLICY = '''
import numpy as np


class Same:
    """Always motion 0, one observation per call."""

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        return np.int64(0), state


def make(scenario, **kwargs):
    return Same()
'''


def test_the_console_entry_starts_the_worker_server_first_and_workers_find_the_working_folder(tmp_path):
    """``pushenv-compare`` (``pushenv_scripts.launch:compare``) starts the forkserver with the
    comparison's module preloaded before importing it; its two workers still import a factory
    that lives in the working folder, and the results are the one-worker run's."""
    (tmp_path / "ahead_policy.py").write_text(OWN_POLICY)
    command = "import sys; from pushenv_scripts.launch import compare; sys.exit(compare())"
    common = ["--protocols", "paper-small", "--policies", "straight", "ahead_policy:make", "--no-progress"]
    for workers in ("2", "1"):
        out = tmp_path / f"out{workers}"
        done = subprocess.run(
            [sys.executable, "-c", command, *common, "--workers", workers, "--out", str(out)],
            cwd=tmp_path,
            capture_output=True,
            text=True,
            timeout=300,
        )
        assert done.returncode == 0, done.stderr
    two, one = (load_json(tmp_path / f"out{w}" / "paper-small.json")["runs"] for w in ("2", "1"))
    assert two == one and set(two) == {"straight", "ahead_policy:make"}
    assert len(two["ahead_policy:make"]) == 5


def test_the_worker_server_preloads_the_comparison(monkeypatch):
    import multiprocessing.forkserver

    from scripts import launch

    started, preload = [], []
    monkeypatch.setattr(multiprocessing.forkserver, "ensure_running", lambda: started.append(True))
    monkeypatch.setattr(multiprocessing, "set_forkserver_preload", preload.extend)
    launch.start_worker_server()
    assert started == ([True] if "forkserver" in multiprocessing.get_all_start_methods() else [])
    assert preload == (list(launch.WORKER_PRELOAD) if started else [])
