"""The docs are true: docstring examples and README code blocks run; licence and citation files parse."""

import doctest
import re
from pathlib import Path

import pytest

import pushenv.env

ROOT = Path(__file__).resolve().parent.parent


def test_env_docstring_examples_run():
    result = doctest.testmod(pushenv.env)
    assert result.attempted > 0 and result.failed == 0


def readme_block(name: str) -> str:
    """The code block after ``<!-- doc-test: name -->`` in README.md."""
    text = (ROOT / "README.md").read_text()
    match = re.search(rf"<!-- doc-test: {re.escape(name)} -->\n```python\n(.*?)\n```", text, re.DOTALL)
    assert match, f"README.md has no python block marked doc-test: {name}"
    return match.group(1)


def shrink(code: str, old: str, new: str) -> str:
    """``code`` with its budget ``old`` replaced by ``new`` (which must occur exactly once)."""
    assert code.count(old) == 1, f"budget {old!r} not found once in the README block"
    return code.replace(old, new)


def test_readme_sb3_block_runs():
    pytest.importorskip("stable_baselines3")
    code = shrink(readme_block("sb3"), "total_timesteps=20_000", "total_timesteps=512")
    namespace: dict = {}
    exec(compile(code, "README.md:sb3", "exec"), namespace)
    assert namespace["model"].num_timesteps == 512
    assert 0 <= int(namespace["action"]) < pushenv.N_MOTIONS and "is_success" in namespace["info"]


def test_readme_cleanrl_block_runs(capsys):
    pytest.importorskip("torch")
    code = shrink(readme_block("cleanrl"), "range(2_000)", "range(450)")
    namespace: dict = {}
    exec(compile(code, "README.md:cleanrl", "exec"), namespace)
    # 450 steps of 8 envs: every first episode has ended by the 400-step limit at the latest.
    assert namespace["episodes"] >= 8 and 0 <= namespace["successes"] <= namespace["episodes"]
    out = capsys.readouterr().out
    assert out.count(" steps\n") == namespace["episodes"]
    assert f"successes in {namespace['episodes']} episodes" in out


def test_licence_is_mit_and_pyproject_says_so():
    text = (ROOT / "LICENSE").read_text()
    assert text.startswith("MIT License") and "Copyright (c) 2026 the pushenv developers" in text
    tomllib = pytest.importorskip("tomllib")
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert project["license"] == "MIT" and project["license-files"] == ["LICENSE"]
    assert not any(c.startswith("License ::") for c in project["classifiers"])  # setuptools refuses both


def test_citation_file_parses_and_matches_the_package():
    text = (ROOT / "CITATION.cff").read_text()
    try:
        import yaml
    except ImportError:  # a plain check of the top-level keys
        keys = {line.split(":", 1)[0] for line in text.splitlines() if line and not line[0].isspace()}
        assert {"cff-version", "title", "version", "authors", "references"} <= keys
        return
    cff = yaml.safe_load(text)
    tomllib = pytest.importorskip("tomllib")
    version = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["version"]
    assert cff["cff-version"] == "1.2.0" and cff["type"] == "software"
    assert str(cff["version"]) == version and cff["license"] == "MIT"
    assert cff["authors"] and all("name" in a or "family-names" in a for a in cff["authors"])
    (paper,) = cff["references"]
    assert paper["title"] == "Planning of Pushing Manipulation by a Mobile Robot Considering Cost of Recovery Motion"
    assert [a["family-names"] for a in paper["authors"]] == ["Saito", "Kobayashi", "Naruse"]
    assert paper["year"] == 2014 and paper["publisher"]["name"] == "SCITEPRESS"
