"""Odd input is refused, naming it, instead of being taken silently."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

import pushenv_agents
from scripts import compare


def test_an_empty_output_dir_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch) -> None:
    from pushenv_agents.train import main

    monkeypatch.chdir(tmp_path)
    for empty in ("", "  "):
        with pytest.raises(SystemExit) as exit_:
            main(["--output-dir", empty])
        assert exit_.value.code == 2 and "--output-dir must name a folder" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("empty", ["", " ", Path("")])
def test_an_empty_cache_dir_is_refused(empty: str | Path, tmp_path: Path, monkeypatch) -> None:
    from pushenv_planners.cache import cache_folder

    monkeypatch.chdir(tmp_path)
    if isinstance(empty, Path):  # Path("") is ".": a folder named explicitly, taken
        assert cache_folder(empty) == Path(".")
        return
    with pytest.raises(ValueError, match="cache_dir must name a folder"):
        cache_folder(empty)


def test_a_protocol_given_twice_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    argv = ["--protocols", "paper-small", "paper-small", "--policies", "straight", "--out", str(out)]
    assert compare.main(argv) == 2
    assert "--protocols repeats a protocol" in capsys.readouterr().err
    assert not out.exists()


def test_two_model_files_whose_labels_share_a_file_name_are_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    model = pushenv_agents.shipped_model_path("ppo", "paper")
    (tmp_path / "a").mkdir()
    shutil.copyfile(model, tmp_path / "a" / "m.zip")
    shutil.copyfile(model, tmp_path / "a_m.zip")
    out = tmp_path / "out"
    first, second = str(tmp_path / "a" / "m.zip"), str(tmp_path / "a_m.zip")
    argv = ["--protocols", "paper-small", "--policies", first, second, "--out", str(out)]
    assert compare.main(argv) == 2
    assert "would share the figure file name" in capsys.readouterr().err
    assert not out.exists()


def test_a_grid_past_int64_nodes_is_refused_and_size_is_exact() -> None:
    from pushenv_planners.grid import Axis, Grid

    with pytest.raises(ValueError, match="nodes, more than"):
        Grid((Axis("x", 0, 1, 2**32), Axis("y", 0, 1, 2**32), Axis("t", 0, 1, 4)))
    big = Grid((Axis("x", 0, 1, 2**20), Axis("y", 0, 1, 2**20), Axis("t", 0, 1, 4)))
    assert big.size == 2**42 and isinstance(big.size, int)
