"""``python -m scripts.compare`` end to end on a small protocol, and its bad-input errors."""

from __future__ import annotations

import subprocess
import sys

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
    assert "| straight | 5 | 1 |" in out and "paper-small_success.png" in out


def test_compare_rejects_bad_names_before_any_work(tmp_path, capsys):
    assert compare.main(["--protocols", "paper", "nope", "--out", str(tmp_path)]) == 2
    assert "unknown protocol(s) ['nope']" in capsys.readouterr().err
    assert compare.main(["--protocols", "paper", "--policies", "straight", "bogus", "--out", str(tmp_path)]) == 2
    assert "'bogus': unknown policy" in capsys.readouterr().err
    assert compare.main(["--policies", "missing/model.zip", "--out", str(tmp_path)]) == 2
    assert "model file not found" in capsys.readouterr().err
    assert not any(tmp_path.iterdir())


def test_compare_help_runs_as_a_module():
    result = subprocess.run([sys.executable, "-m", "scripts.compare", "--help"], capture_output=True, text=True)
    assert result.returncode == 0 and "--protocols" in result.stdout and "--quick" in result.stdout
