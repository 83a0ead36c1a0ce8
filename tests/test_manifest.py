"""A results folder tells a complete run from a partial one, and from another run's files."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from pushenv.evaluation.manifest import MANIFEST, ResultsFolder, check_folder
from pushenv.io import atomic_write_text, load_json


def test_a_finished_run_is_complete_and_lists_every_file_with_its_hash(tmp_path):
    with ResultsFolder(tmp_path, {"protocols": ["paper"]}, argv=["compare"]) as folder:
        atomic_write_text(tmp_path / "a.md", "a\n")
        folder.record(tmp_path / "a.md")
        assert load_json(tmp_path / MANIFEST)["status"] == "running"
    state = check_folder(tmp_path)
    assert state.complete and state.files == ["a.md"] and not state.changed and not state.foreign
    document = load_json(tmp_path / MANIFEST)
    assert document["command"] == ["compare"] and document["settings"] == {"protocols": ["paper"]}
    assert {"python", "numpy", "gymnasium"} <= set(document["versions"])
    (tmp_path / "a.md").write_text("edited\n")
    assert not check_folder(tmp_path).complete and check_folder(tmp_path).changed == ["a.md"]


def test_a_failed_run_says_so_with_its_error(tmp_path):
    with pytest.raises(RuntimeError), ResultsFolder(tmp_path, {}):
        raise RuntimeError("boom")
    document = load_json(tmp_path / MANIFEST)
    assert document["status"] == "failed" and document["error"] == "RuntimeError: boom"
    assert not check_folder(tmp_path).complete


def test_a_second_run_into_the_same_folder_is_refused(tmp_path):
    with ResultsFolder(tmp_path, {}), pytest.raises(ValueError, match="another run is writing into"):
        with ResultsFolder(tmp_path, {}):
            pass


def test_a_run_killed_part_way_into_an_older_run_leaves_a_partial_set_that_says_so(tmp_path):
    """SIGKILL after the first file: the older run's other files are told apart as foreign."""
    with ResultsFolder(tmp_path, {"run": 1}) as folder:
        for name in ("paper.md", "random.md"):
            atomic_write_text(tmp_path / name, f"old {name}\n")
            folder.record(tmp_path / name)
    (tmp_path / ".random.md.abcd1234.md").write_text("half a temporary file of a killed write")
    code = (
        "import sys, time\n"
        "from pushenv.evaluation.manifest import ResultsFolder\n"
        "from pushenv.io import atomic_write_text\n"
        f"out = {str(tmp_path)!r}\n"
        "with ResultsFolder(out, {'run': 2}) as folder:\n"
        "    atomic_write_text(out + '/paper.md', 'new paper.md\\n')\n"
        "    folder.record(out + '/paper.md')\n"
        "    print('written', flush=True)\n"
        "    time.sleep(60)\n"
    )
    child = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    assert child.stdout is not None and child.stdout.readline().strip() == "written"
    os.kill(child.pid, signal.SIGKILL)
    child.wait(timeout=30)
    state = check_folder(tmp_path)
    assert state.status == "running" and not state.complete
    assert state.files == ["paper.md"] and state.foreign == ["random.md"]
    assert not (tmp_path / ".random.md.abcd1234.md").exists()  # the killed write's leftover was removed
    with ResultsFolder(tmp_path, {"run": 3}):  # the killed run's lock went with it
        pass
    assert load_json(tmp_path / MANIFEST)["settings"] == {"run": 3}


def test_a_folder_without_a_manifest_has_only_foreign_files(tmp_path):
    (tmp_path / "x.json").write_text("{}")
    state = check_folder(tmp_path)
    assert state.status == "none" and state.foreign == ["x.json"] and not state.complete
    (tmp_path / MANIFEST).write_text("[1, 2")
    with pytest.raises(ValueError, match="not a results manifest"):
        check_folder(tmp_path)


def test_an_output_that_is_a_file_is_refused(tmp_path):
    target = tmp_path / "file"
    target.write_text("")
    with pytest.raises(ValueError, match="exists and is not a directory"), ResultsFolder(target, {}):
        pass
    assert Path(target).read_text() == ""
