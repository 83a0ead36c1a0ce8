"""The planners' one cache (``pushenv_planners.cache``): the DP tables and the re-push tables in the same
folder under the same key scheme, keys checked on read, damaged files rebuilt, bad folders
reported by a warning naming the path, the folder from XDG_CACHE_HOME."""

from __future__ import annotations

import json
import re
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

from pushenv.io import load_arrays, save_arrays
from pushenv_planners import cache
from pushenv_planners.mdp import ApproachProblem, approach_grid
from pushenv_planners.planner import ApproachPlanner
from pushenv_planners.repush import RepushTables, cached_tables

TINY_APPROACH = ApproachProblem(grid=approach_grid(xy_divisions=9, theta_divisions=6))


def tiny_tables(marker: float) -> RepushTables:
    k, m, a = 3, 4, 2
    return RepushTables(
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


class Counter:
    """A build that counts its calls and marks its arrays with the call number."""

    def __init__(self) -> None:
        self.calls = 0

    def arrays(self) -> dict[str, np.ndarray]:
        self.calls += 1
        return {"v": np.full(3, float(self.calls))}

    def tables(self) -> RepushTables:
        self.calls += 1
        return tiny_tables(float(self.calls))


def _entries(folder: Path) -> list[Path]:
    return sorted(folder.glob("*.npz"))


def test_dp_and_repush_tables_share_folder_and_key_scheme(tmp_path):
    planner = ApproachPlanner(TINY_APPROACH, "snap", cache_dir=tmp_path, progress=False)
    cached_tables({"what": "test"}, Counter().tables, tmp_path)
    names = [p.name for p in _entries(tmp_path)]
    assert len(names) == 2 and all(re.fullmatch(r"(approach|repush)-[0-9a-f]{16}\.npz", n) for n in names), names
    assert sorted(p.name for p in tmp_path.iterdir()) == names, "no temporary files left"
    for path in _entries(tmp_path):
        arrays = load_arrays(path)
        key = str(arrays["cache_key"])
        assert re.fullmatch(r"[0-9a-f]{64}", key) and path.stem.endswith(key[:16])  # the full key is stored
        description = json.loads(str(arrays["cache_description"]))
        assert description["code"] == cache.CODE_VERSION
    again = ApproachPlanner(TINY_APPROACH, "snap", cache_dir=tmp_path, progress=False)
    assert again.stats.cache_hit and np.array_equal(again.values, planner.values)


def _foreign(path: Path, key: str | None) -> None:
    """Replace the entry at ``path`` by a valid, checksummed file holding ``key`` (None: no key)."""
    arrays = load_arrays(path)
    arrays.pop("cache_key")
    if key is not None:
        arrays["cache_key"] = np.array(key)
    save_arrays(path, arrays)


@pytest.mark.parametrize("stored", ["0" * 64, None], ids=["another-key", "no-key"])
def test_a_file_under_the_expected_name_with_another_key_is_rebuilt(tmp_path, stored):
    build = Counter()
    cache.cached_arrays("t", {"k": 1}, build.arrays, tmp_path)
    (path,) = _entries(tmp_path)
    _foreign(path, stored)
    arrays, hit = cache.cached_arrays("t", {"k": 1}, build.arrays, tmp_path)
    assert not hit and build.calls == 2 and arrays["v"][0] == 2.0, "not trusted by its name"
    assert str(load_arrays(path)["cache_key"]) == cache.cache_key({"k": 1}), "and overwritten"
    _, hit = cache.cached_arrays("t", {"k": 1}, build.arrays, tmp_path)
    assert hit and build.calls == 2


@pytest.mark.parametrize("stored", ["0" * 64, None], ids=["another-key", "no-key"])
def test_a_repush_file_with_another_key_is_rebuilt(tmp_path, stored):
    build = Counter()
    cached_tables({"what": "test"}, build.tables, tmp_path)
    (path,) = _entries(tmp_path)
    _foreign(path, stored)
    tables = cached_tables({"what": "test"}, build.tables, tmp_path)
    assert build.calls == 2 and tables.value[0, 0] == 2.0


def test_a_dp_file_with_another_key_is_rebuilt(tmp_path):
    ApproachPlanner(TINY_APPROACH, "snap", cache_dir=tmp_path, progress=False)
    (path,) = _entries(tmp_path)
    _foreign(path, "f" * 64)
    again = ApproachPlanner(TINY_APPROACH, "snap", cache_dir=tmp_path, progress=False)
    assert not again.stats.cache_hit


@pytest.mark.parametrize("kind", ["arrays", "repush"])
def test_a_corrupt_file_is_rebuilt_for_every_table(tmp_path, kind):
    build = Counter()

    def run() -> float:
        if kind == "arrays":
            return float(cache.cached_arrays("t", {"k": 1}, build.arrays, tmp_path)[0]["v"][0])
        return float(cached_tables({"what": "test"}, build.tables, tmp_path).value[0, 0])

    run()
    (path,) = _entries(tmp_path)
    path.write_bytes(path.read_bytes()[:-200])
    assert run() == 2.0 and build.calls == 2
    assert run() == 2.0 and build.calls == 2, "the rebuilt file replaced the corrupt one"


def test_a_file_where_the_folder_should_be_warns_and_builds_in_memory(tmp_path):
    blocker = tmp_path / "not-a-folder"
    blocker.write_text("x")
    build = Counter()
    with pytest.warns(cache.CacheWarning, match=re.escape(str(blocker))):
        arrays, hit = cache.cached_arrays("t", {"k": 1}, build.arrays, blocker)
    assert not hit and arrays["v"][0] == 1.0
    with pytest.warns(cache.CacheWarning, match="not-a-folder"):
        tables = cached_tables({"what": "test"}, build.tables, blocker / "deeper")
    assert tables.value[0, 0] == 2.0
    with pytest.warns(cache.CacheWarning, match="not-a-folder"):
        planner = ApproachPlanner(TINY_APPROACH, "snap", cache_dir=blocker, progress=False)
    assert not planner.stats.cache_hit and planner.values.shape == (TINY_APPROACH.grid.size,)
    assert blocker.read_text() == "x"


def test_an_unwritable_entry_warns_and_builds_in_memory(tmp_path):
    """A folder in the way of the entry's file: the write fails, the table is still returned."""
    path = cache.cache_path("t", {"k": 1}, tmp_path)
    (path / "occupied").mkdir(parents=True)
    with pytest.warns(cache.CacheWarning, match=re.escape(str(path))):
        arrays, hit = cache.cached_arrays("t", {"k": 1}, Counter().arrays, tmp_path)
    assert not hit and arrays["v"][0] == 1.0
    assert sorted(p.name for p in tmp_path.iterdir()) == [path.name], "no temporary files left"


def test_an_unwritable_folder_warns_and_builds_in_memory():
    """/proc takes no new folder, whoever asks (root included): the table is built in memory."""
    folder = Path("/proc/pushenv-cache")
    with pytest.warns(cache.CacheWarning, match=re.escape(str(folder))):
        arrays, hit = cache.cached_arrays("t", {"k": 1}, Counter().arrays, folder)
    assert not hit and arrays["v"][0] == 1.0 and not folder.exists()


@pytest.mark.skipif(sys.platform != "linux", reason="XDG_CACHE_HOME is the Linux convention")
def test_the_default_folder_honours_xdg_cache_home(tmp_path, monkeypatch):
    monkeypatch.delenv("PUSHENV_CACHE", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cache.cache_folder() == tmp_path / "xdg" / "pushenv" == cache.cache_dir()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        cache.cached_arrays("t", {"k": 1}, Counter().arrays)
    assert len(_entries(tmp_path / "xdg" / "pushenv")) == 1
    monkeypatch.setenv("PUSHENV_CACHE", str(tmp_path / "own"))
    assert cache.cache_folder() == tmp_path / "own"
    assert cache.cache_folder(tmp_path / "given") == tmp_path / "given"  # an argument beats both
    with pytest.raises(TypeError, match="cache_dir"):
        cache.cache_folder(5)
