"""Corrupt, truncated or foreign files given to the planners, agents and comparison: detected, then
rebuilt (caches) or reported naming the file (models), never silently used.

pushenv.io's own detection is in tests/test_io.py and tests/test_bad_input.py; this file checks
that the parts built on it use it.
"""

import numpy as np
import pytest

from planners import repush
from pushenv.io import load_arrays, save_arrays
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
    monkeypatch.setenv("PUSHENV_CACHE_DIR", str(tmp_path))
    return tmp_path / "repush"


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
    """Write calls whose target is not a name bound by ``with atomic_path(...) as name``."""
    import ast

    problems: list[tuple[int, str]] = []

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

    visit(tree, frozenset())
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
