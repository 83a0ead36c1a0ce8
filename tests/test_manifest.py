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
    (tmp_path / ".random.md.pushenv-tmp-abcd1234.md").write_text("half a temporary file of a killed write")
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
    assert not (tmp_path / ".random.md.pushenv-tmp-abcd1234.md").exists()  # the killed write's leftover was removed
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


# -- files that are not ours ------------------------------------------------------------------------


def test_a_run_removes_only_temporaries_of_its_own_making(tmp_path):
    """Users' dot-files that look like temporaries (a dot, a name, eight characters, a suffix) stay;
    a killed write's temporary (pushenv.io's marked name) goes."""
    from pushenv.io import atomic_path

    mine = [".env.template", ".my.settings.json", ".notes.markdown", ".a.md.abcd1234.md", ".x.pushenv-tmp-ab.md"]
    for name in mine:
        (tmp_path / name).write_text("the user's")
    with atomic_path(tmp_path / "a.md") as tmp:  # the name of a temporary, as a killed write leaves it
        leftover = tmp.name
    (tmp_path / leftover).write_text("half a file")
    (tmp_path / "elsewhere.txt").write_text("the user's")
    os.symlink(tmp_path / "elsewhere.txt", tmp_path / ".b.md.pushenv-tmp-abcd1234.md")  # a link: not ours
    with ResultsFolder(tmp_path, {}):
        pass
    for name in mine:
        assert (tmp_path / name).read_text() == "the user's", name
    assert not (tmp_path / leftover).exists()
    assert (tmp_path / ".b.md.pushenv-tmp-abcd1234.md").is_symlink() and (tmp_path / "elsewhere.txt").exists()


@pytest.mark.parametrize("name", ["../outside.txt", "/etc/hostname", "sub/../../outside.txt", "link/x.txt", "", "."])
def test_a_manifest_listing_a_file_outside_the_folder_is_not_a_manifest(tmp_path, name):
    import hashlib
    import json

    out = tmp_path / "out"
    out.mkdir()
    outside = tmp_path / "outside.txt"
    outside.write_text("not in the set")
    (tmp_path / "x.txt").write_text("x")
    os.symlink(tmp_path, out / "link")
    digest = hashlib.sha256(outside.read_bytes()).hexdigest()
    (out / MANIFEST).write_text(json.dumps({"status": "complete", "files": {name: digest}}))
    with pytest.raises(ValueError, match="not a results manifest"):
        check_folder(out)


def test_a_listed_file_that_is_a_link_is_not_intact(tmp_path):
    import hashlib
    import json

    (tmp_path / "real.md").write_text("r")
    os.symlink(tmp_path / "real.md", tmp_path / "a.md")
    digest = hashlib.sha256(b"r").hexdigest()
    (tmp_path / MANIFEST).write_text(json.dumps({"status": "complete", "files": {"a.md": digest}}))
    state = check_folder(tmp_path)
    assert state.changed == ["a.md"] and not state.complete


@pytest.mark.parametrize("kind", ["symlink", "folder"])
def test_a_lock_that_is_a_link_or_a_folder_is_refused_and_nothing_made_elsewhere(tmp_path, kind):
    out = tmp_path / "out"
    out.mkdir()
    target = tmp_path / "elsewhere"
    if kind == "symlink":
        os.symlink(target, out / ".lock")
    else:
        (out / ".lock").mkdir()
    refused = pytest.raises(ValueError, match=r"\.lock is a (symbolic link|folder), not a lock file")
    with refused, ResultsFolder(out, {}):
        pass
    assert not target.exists() and not (out / MANIFEST).exists()


def test_a_sweep_lock_that_is_a_link_is_refused(tmp_path):
    from scripts.sweep import locked

    out = tmp_path / "out"
    out.mkdir()
    os.symlink(tmp_path / "elsewhere", out / ".lock")
    with pytest.raises(ValueError, match="symbolic link"), locked(out):
        pass
    assert not (tmp_path / "elsewhere").exists()


@pytest.mark.parametrize("kind", ["folder", "symlink"])
def test_a_manifest_that_is_a_folder_or_a_link_is_a_clear_error(tmp_path, kind):
    if kind == "folder":
        (tmp_path / MANIFEST).mkdir()
    else:
        (tmp_path / "m.json").write_text("{}")
        os.symlink(tmp_path / "m.json", tmp_path / MANIFEST)
    with (
        pytest.raises(ValueError, match="manifest.json is (not a regular file|a symbolic link)"),
        ResultsFolder(tmp_path, {}),
    ):
        pass
    with pytest.raises(ValueError, match="not a results manifest"):
        check_folder(tmp_path)


def test_the_comparison_into_a_folder_with_a_manifest_folder_exits_2(tmp_path, capsys):
    from scripts import compare

    (tmp_path / MANIFEST).mkdir()
    assert compare.main(["--protocols", "paper-small", "--policies", "straight", "--out", str(tmp_path)]) == 2
    assert "manifest.json" in capsys.readouterr().err


def test_the_comparison_imports_and_holds_a_folder_where_fcntl_does_not_exist(tmp_path):
    """Without fcntl (not POSIX) the commands import; the lock then is msvcrt's, or none with a warning."""
    code = (
        "import sys, warnings\n"
        "sys.modules['fcntl'] = None\n"  # import fcntl now raises ImportError
        "import scripts.compare, scripts.sweep, scripts.threshold_sweep\n"
        "from pushenv.evaluation.manifest import ResultsFolder, check_folder\n"
        "with warnings.catch_warnings(record=True) as caught:\n"
        "    warnings.simplefilter('always')\n"
        f"    with ResultsFolder({str(tmp_path)!r}, {{}}):\n"
        "        pass\n"
        "assert any('no file locking' in str(w.message) for w in caught), caught\n"
        f"assert check_folder({str(tmp_path)!r}).complete\n"
        "print('ok')\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0 and done.stdout.strip() == "ok", done.stderr
