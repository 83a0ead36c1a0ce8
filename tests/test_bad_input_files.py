"""Corrupt, truncated or foreign files given to the planners, agents and comparison: detected, then
rebuilt (caches) or reported naming the file (models), never silently used.

pushenv.io's own detection is in tests/test_io.py and tests/test_bad_input.py; this file checks
that the parts built on it use it.
"""

import numpy as np
import pytest

from pushenv.io import load_arrays, save_arrays
from pushenv_planners import cache as dp_cache
from pushenv_planners import repush
from scripts import compare


def tiny_tables(marker: float) -> repush.RepushTables:
    """A small, valid RepushTables whose value table carries ``marker`` (to tell builds apart)."""
    k, m, a = 3, 4, 2
    return repush.RepushTables(
        r_grid=np.linspace(0.0, 100.0, k),
        spread_grid=np.linspace(0.0, 0.3, m),
        threshold_grid=np.array([0.1, np.inf]),
        value=np.full((k, m), marker),
        best=np.zeros((k, m), dtype=np.int64),
        next_spread=np.zeros((k, m, a), dtype=np.int64),
        phi0_index=1,
        reapproach_psi=np.linspace(0.0, 0.5, 5),
        reapproach_cost=np.arange(5.0),
        sweeps=7,
    )


class Builder:
    """Counts builds; each build returns tables marked with its build number."""

    def __init__(self) -> None:
        self.calls = 0

    def __call__(self) -> repush.RepushTables:
        self.calls += 1
        return tiny_tables(float(self.calls))


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("PUSHENV_CACHE", str(tmp_path))
    return tmp_path


def cache_file(cache_root):
    (path,) = [p for p in cache_root.iterdir() if p.suffix == ".npz"]
    return path


KEY = {"version": repush.CACHE_VERSION, "what": "test"}


def test_repush_cache_is_built_once_then_loaded(cache):
    build = Builder()
    first = repush.cached_tables(KEY, build)
    second = repush.cached_tables(KEY, build)
    assert build.calls == 1
    assert np.array_equal(second.value, first.value) and second.sweeps == 7
    assert [p.name for p in cache.iterdir()] == [cache_file(cache).name], "no temporary files left"


@pytest.mark.parametrize(
    "damage",
    [
        lambda data: data[: len(data) // 2],  # truncated (an interrupted copy)
        lambda data: b"",  # empty
        lambda data: b"not an npz at all",  # foreign
        lambda data: data[:-300] + bytes(300),  # zeroed tail
    ],
)
def test_a_damaged_repush_cache_is_rebuilt_not_used(cache, damage):
    build = Builder()
    repush.cached_tables(KEY, build)
    path = cache_file(cache)
    path.write_bytes(damage(path.read_bytes()))
    tables = repush.cached_tables(KEY, build)
    assert build.calls == 2 and tables.value[0, 0] == 2.0, "the damaged file was rebuilt"
    assert load_arrays(path)["value"][0, 0] == 2.0, "and the rebuilt tables replaced it"


def test_a_repush_cache_missing_a_table_is_rebuilt(cache):
    build = Builder()
    repush.cached_tables(KEY, build)
    path = cache_file(cache)
    arrays = load_arrays(path)
    del arrays["next_spread"]  # a valid, checksummed file of another layout
    save_arrays(path, arrays)
    tables = repush.cached_tables(KEY, build)
    assert build.calls == 2 and tables.next_spread.shape == (3, 4, 2)


def test_a_failed_build_leaves_no_cache_file(cache):
    def failing():
        raise RuntimeError("interrupted")

    with pytest.raises(RuntimeError):
        repush.cached_tables(KEY, failing)
    assert not cache.exists() or not any(cache.iterdir())


def test_compare_reports_a_corrupt_model_file_before_any_work(tmp_path, capsys):
    model = tmp_path / "ppo.zip"
    out = tmp_path / "results"
    for data in (b"garbage", b"PK\x03\x04" + bytes(100)):  # not a zip; a zip header with nothing behind it
        model.write_bytes(data)
        assert compare.main(["--protocols", "paper-small", "--policies", str(model), "--out", str(out)]) == 2
        err = capsys.readouterr().err
        assert "ppo.zip" in err and "error" in err
        assert not out.exists(), "nothing written"


# -- every file the project writes goes through pushenv.io ----------------------------------------

SOURCE_PACKAGES = ("pushenv", "planners", "agents", "scripts")
PATH_ARGUMENT_WRITERS = {"savefig": 0, "save": 0, "save_replay_buffer": 0, "savez": 0, "savez_compressed": 0}
RECEIVER_WRITERS = {"write_text", "write_bytes", "touch"}


def _direct_writes(tree) -> list[tuple[int, str]]:
    """Write calls whose target is not a name bound by ``with atomic_path(...) as name`` or to an
    in-memory buffer (a name assigned ``io.BytesIO()`` or ``io.StringIO()``: no file)."""
    import ast

    problems: list[tuple[int, str]] = []
    in_memory = frozenset(
        target.id
        for node in ast.walk(tree)
        if isinstance(node, ast.Assign)
        and isinstance(node.value, ast.Call)
        and (getattr(node.value.func, "attr", None) or getattr(node.value.func, "id", None)) in ("BytesIO", "StringIO")
        for target in node.targets
        if isinstance(target, ast.Name)
    )

    def visit(node, safe: frozenset) -> None:
        if isinstance(node, (ast.With, ast.AsyncWith)):
            bound = set()
            for item in node.items:
                call = item.context_expr
                name = getattr(getattr(call, "func", None), "id", None) or getattr(
                    getattr(call, "func", None), "attr", None
                )
                if name == "atomic_path" and isinstance(item.optional_vars, ast.Name):
                    bound.add(item.optional_vars.id)
            for child in node.items:
                visit(child, safe)
            for child in node.body:
                visit(child, safe | bound)
            return
        if isinstance(node, ast.Call):
            func = node.func
            target = None
            if isinstance(func, ast.Attribute) and func.attr in PATH_ARGUMENT_WRITERS and node.args:
                target = node.args[PATH_ARGUMENT_WRITERS[func.attr]]
                label = func.attr
            elif isinstance(func, ast.Attribute) and func.attr in RECEIVER_WRITERS:
                target, label = func.value, func.attr
            elif isinstance(func, ast.Attribute) and func.attr == "save" and getattr(func.value, "id", "") == "torch":
                target, label = node.args[1] if len(node.args) > 1 else None, "torch.save"
            elif isinstance(func, ast.Name) and func.id == "open" and len(node.args) >= 2:
                mode = node.args[1]
                if isinstance(mode, ast.Constant) and isinstance(mode.value, str) and set(mode.value) & set("wax+"):
                    target, label = node.args[0], "open"
            if target is not None and not (isinstance(target, ast.Name) and target.id in safe):
                problems.append((node.lineno, label))
        for child in ast.iter_child_nodes(node):
            visit(child, safe)

    visit(tree, in_memory)
    return problems


def test_every_file_write_goes_through_pushenv_io():
    """Static check over the project's source: caches, models, results and figures are written
    to a temporary from ``pushenv.io.atomic_path`` (or by pushenv.io's writers), never directly,
    so an interrupted run cannot leave a half-written file."""
    import ast
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    offenders = []
    files = [p for pkg in SOURCE_PACKAGES for p in sorted((root / pkg).rglob("*.py")) if p.name != "io.py"]
    assert len(files) > 10
    for path in files:
        for line, what in _direct_writes(ast.parse(path.read_text(), str(path))):
            offenders.append(f"{path.relative_to(root)}:{line} {what}")
    assert not offenders, offenders


def test_the_static_write_check_catches_direct_writes():
    import ast

    code = """
def f(fig, model, path, out):
    fig.savefig(path)
    buffer = io.BytesIO()
    fig.savefig(buffer)
    with atomic_path(out) as tmp:
        model.save(tmp)
        model.save(out)
    path.write_text("x")
    with open(path, "wb") as fh:
        fh.write(b"")
    with open(path) as fh:
        fh.read()
"""
    assert [what for _, what in _direct_writes(ast.parse(code))] == ["savefig", "save", "write_text", "open"]


# -- the planners' DP cache (planners/cache.py) -------------------------------------------------


class ArrayBuilder:
    def __init__(self) -> None:
        self.calls = 0

    def __call__(self) -> dict:
        self.calls += 1
        return {"value": np.full(50, float(self.calls)), "policy": np.arange(50, dtype=np.int16)}


DESCRIPTION = {"grid": [14, 12, 7], "scheme": "interp", "goal": [200.0, 200.0]}


def dp_file(directory):
    (path,) = [p for p in directory.iterdir() if p.suffix == ".npz"]
    return path


def test_dp_cache_builds_once_then_loads(tmp_path):
    build = ArrayBuilder()
    first, hit1 = dp_cache.cached_arrays("push", DESCRIPTION, build, tmp_path)
    second, hit2 = dp_cache.cached_arrays("push", DESCRIPTION, build, tmp_path)
    assert (hit1, hit2, build.calls) == (False, True, 1)
    assert np.array_equal(first["value"], second["value"]) and "cache_key" not in second
    other, hit3 = dp_cache.cached_arrays("push", {**DESCRIPTION, "scheme": "snap"}, build, tmp_path)
    assert not hit3 and build.calls == 2 and len(list(tmp_path.iterdir())) == 2, "another description, another file"


@pytest.mark.parametrize(
    "damage",
    [
        lambda data: data[: len(data) // 2],
        lambda data: b"",
        lambda data: b"garbage",
        lambda data: data[:-100] + bytes(100),
    ],
)
def test_a_damaged_dp_cache_is_rebuilt_and_overwritten(tmp_path, damage):
    build = ArrayBuilder()
    dp_cache.cached_arrays("push", DESCRIPTION, build, tmp_path)
    path = dp_file(tmp_path)
    path.write_bytes(damage(path.read_bytes()))
    arrays, hit = dp_cache.cached_arrays("push", DESCRIPTION, build, tmp_path)
    assert not hit and build.calls == 2 and arrays["value"][0] == 2.0
    assert load_arrays(path)["value"][0] == 2.0, "the bad file was overwritten"
    assert dp_cache.cached_arrays("push", DESCRIPTION, build, tmp_path)[1], "and is used from then on"


def test_a_stale_dp_cache_file_of_another_key_is_rebuilt(tmp_path):
    """A valid, checksummed file at the right name that stores another key (or none) is not used."""
    build = ArrayBuilder()
    dp_cache.cached_arrays("push", DESCRIPTION, build, tmp_path)
    path = dp_file(tmp_path)
    stale = load_arrays(path)
    stale["cache_key"] = np.array("0" * 64)
    save_arrays(path, stale)
    assert dp_cache.cached_arrays("push", DESCRIPTION, build, tmp_path)[1] is False and build.calls == 2
    keyless = load_arrays(path)
    del keyless["cache_key"]
    save_arrays(path, keyless)
    assert dp_cache.cached_arrays("push", DESCRIPTION, build, tmp_path)[1] is False and build.calls == 3


def test_the_dp_cache_key_covers_the_code_version(monkeypatch):
    key = dp_cache.cache_key(DESCRIPTION)
    monkeypatch.setattr(dp_cache, "CODE_VERSION", dp_cache.CODE_VERSION + "-next")
    assert dp_cache.cache_key(DESCRIPTION) != key


def test_a_failed_dp_build_leaves_no_file(tmp_path):
    def failing():
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        dp_cache.cached_arrays("push", DESCRIPTION, failing, tmp_path)
    assert not any(tmp_path.iterdir())


# -- planner names and arguments ------------------------------------------------------------------


def test_unknown_planner_names_are_listed():
    import pushenv

    with pytest.raises(ValueError, match=r"unknown policy 'pushh'. Did you mean 'push'.*\[.*'approach-push'.*\]"):
        pushenv.policies.make("pushh", "paper")
    with pytest.raises(ValueError, match="unknown scenario 'nope'"):
        pushenv.policies.make("push", "nope")
    with pytest.raises(ValueError, match="act must be one of"):
        pushenv.policies.make("push", "paper", act="greedy")


def test_planner_policies_reject_observations_of_the_wrong_shape(tmp_path):
    import pushenv
    from pushenv_planners.grid import table1_push_grid
    from pushenv_planners.mdp import approach_grid

    policy = pushenv.policies.make(
        "approach-push",
        "paper",
        push_grid=table1_push_grid(xy_divisions=14, theta_divisions=12, phi_divisions=7),
        approach_grid=approach_grid(extent=120.0, xy_divisions=25, theta_divisions=12),
        cache_dir=tmp_path,
        progress=False,
    )
    for bad in (np.zeros(9), np.zeros((3, 11)), np.zeros((2, 3, 10))):
        with pytest.raises(ValueError, match="observation must have shape"):
            policy.predict(bad)


def test_atomic_writes_get_the_permissions_of_a_plain_write(tmp_path):
    """BUG (pushenv/io.py atomic_path): the temporary comes from ``tempfile.mkstemp``, which creates
    it 0600, and ``os.replace`` keeps that mode, so every cache, result, figure and model the
    project writes is readable by its owner only, where a plain ``open(path, "w")`` gives
    0666 & ~umask (0644 under the usual umask). Fix: before ``os.replace``,
    ``os.chmod(tmp, 0o666 & ~umask)`` (the umask read with ``os.umask``), or the existing target's
    mode when one is replaced."""
    import stat

    from pushenv.io import atomic_write_json

    plain = tmp_path / "plain.json"
    plain.write_text("{}\n")
    atomic_write_json(tmp_path / "atomic.json", {})
    mode = {p.name: stat.S_IMODE(p.stat().st_mode) for p in (plain, tmp_path / "atomic.json")}
    assert mode["atomic.json"] == mode["plain.json"], {k: oct(v) for k, v in mode.items()}


# -- a killed training run resumes from its last checkpoint ------------------------------------

TINY_TRAIN = [
    "--algo", "ppo", "--scenario", "random", "--n-envs", "2", "--seed", "3",
    "--hp", "n_steps=64", "--hp", "batch_size=64", "--hp", "n_epochs=1", "--hp", "net_arch=16",
    "--eval-freq", "128", "--n-eval-episodes", "1", "--checkpoint-freq", "128",
    "--train-episode-steps", "50", "--no-progress-bar",
]  # fmt: skip


def test_a_killed_training_leaves_only_whole_files_and_resumes_from_its_last_checkpoint(tmp_path):
    """SIGKILL a real ``python -m scripts.train`` once it has written checkpoints: every file it
    left is whole (JSON parses, model zips pass their CRCs; temporaries are hidden dot-files the
    checkpoint scan ignores), and ``--resume`` continues from the newest checkpoint, not from 0."""
    import json
    import os
    import signal
    import subprocess
    import sys
    import time
    from pathlib import Path

    from pushenv_agents.loading import check_zip
    from pushenv_agents.train import checkpoints

    root = Path(__file__).resolve().parents[1]
    out = tmp_path / "run"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(root), os.environ.get("PYTHONPATH", "")])}
    cmd = [sys.executable, "-m", "scripts.train", *TINY_TRAIN, "--output-dir", str(out)]
    proc = subprocess.Popen(
        [*cmd, "--total-timesteps", "1000000"], cwd=root, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE
    )
    try:
        deadline = time.monotonic() + 120
        while len(checkpoints(out / "checkpoints")) < 2 and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.05)
        assert proc.poll() is None, proc.stderr.read().decode() if proc.stderr else ""
        assert len(checkpoints(out / "checkpoints")) >= 2, "no checkpoints within 120 s"
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    visible = [p for p in out.rglob("*") if p.is_file() and not p.name.startswith(".") and "tb" not in p.parts]
    for path in visible:
        if path.suffix == ".json":
            json.loads(path.read_text())
        elif path.suffix == ".zip":
            check_zip(path)
    last = checkpoints(out / "checkpoints")[0][0]
    target = last + 256
    resumed = subprocess.run(
        [*cmd, "--resume", "--total-timesteps", str(target)],
        cwd=root,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert resumed.returncode == 0, resumed.stderr
    assert f"from the checkpoint at {last} steps" in resumed.stdout + resumed.stderr
    import pushenv_agents

    assert pushenv_agents.load_agent(out / "final_model.zip", "random").model.num_timesteps >= target
    assert json.loads((out / "config.json").read_text())["total_timesteps"] == target
