"""The docs are true: docstring examples run; licence and citation files parse."""

import doctest
from pathlib import Path

import pytest

import pushenv.env

ROOT = Path(__file__).resolve().parent.parent


def test_env_docstring_examples_run():
    result = doctest.testmod(pushenv.env)
    assert result.attempted > 0 and result.failed == 0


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
