"""The comparison CLI and the planners' cache name bad input before any work starts."""

import numpy as np
import pytest

from planners.cache import cached_arrays
from scripts.compare import main as compare_main


def test_compare_names_a_bad_policy_keyword(tmp_path, capsys):
    rc = compare_main(
        ["--policies", "straight:foo=1", "--protocols", "paper-small", "--out", str(tmp_path), "--no-progress"]
    )
    assert rc == 2 and "straight(foo=1)" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == [], "nothing written"


def test_compare_refuses_an_out_path_that_is_a_file(tmp_path, capsys):
    target = tmp_path / "results"
    target.write_text("not a directory")
    with pytest.raises(SystemExit) as exit_:
        compare_main(["--policies", "straight", "--protocols", "paper-small", "--out", str(target), "--no-progress"])
    assert exit_.value.code == 2 and "argument --out:" in capsys.readouterr().err
    assert target.read_text() == "not a directory"


def test_cache_dir_accepts_str_and_rejects_other_types(tmp_path):
    arrays, hit = cached_arrays("t", {"k": 1}, lambda: {"v": np.arange(3)}, str(tmp_path))
    assert not hit and list(arrays["v"]) == [0, 1, 2]
    _, hit = cached_arrays("t", {"k": 1}, lambda: {"v": np.arange(3)}, str(tmp_path))
    assert hit
    with pytest.raises(TypeError, match="cache_dir"):
        cached_arrays("t", {"k": 1}, lambda: {"v": np.arange(3)}, 5)  # type: ignore[arg-type]
