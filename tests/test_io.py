"""Atomic writes and corruption detection of pushenv.io."""

import json

import numpy as np
import pytest

from pushenv.io import CorruptFileError, atomic_path, atomic_write_json, load_arrays, load_json, save_arrays


def test_arrays_round_trip_and_corruption_is_detected(tmp_path):
    path = tmp_path / "table.npz"
    save_arrays(path, {"v": np.arange(1000.0), "pi": np.array([3, 1, 4])})
    loaded = load_arrays(path)
    assert np.array_equal(loaded["v"], np.arange(1000.0)) and list(loaded["pi"]) == [3, 1, 4]
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])  # truncated
    with pytest.raises(CorruptFileError, match="table.npz"):
        load_arrays(path)
    path.write_bytes(b"garbage")
    with pytest.raises(CorruptFileError):
        load_arrays(path)


def test_altered_content_fails_the_checksum(tmp_path):
    path = tmp_path / "t.npz"
    save_arrays(path, {"v": np.zeros(10)})
    arrays = dict(np.load(path))
    arrays["v"] = np.ones(10)
    np.savez(path, **arrays)
    with pytest.raises(CorruptFileError, match="checksum"):
        load_arrays(path)


def test_interrupted_write_leaves_the_old_file(tmp_path):
    path = tmp_path / "r.json"
    atomic_write_json(path, {"ok": 1})
    with pytest.raises(RuntimeError), atomic_path(path) as tmp:
        tmp.write_text("{half")
        raise RuntimeError("interrupted")
    assert json.loads(path.read_text()) == {"ok": 1}
    assert [p.name for p in tmp_path.iterdir()] == ["r.json"], "no temporary file left behind"


def test_bad_json_is_reported(tmp_path):
    path = tmp_path / "r.json"
    path.write_text("{")
    with pytest.raises(CorruptFileError, match="r.json"):
        load_json(path)
    with pytest.raises(ValueError):
        atomic_write_json(path, {"x": float("nan")})
