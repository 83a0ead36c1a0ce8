"""Shipping checks every model and card before it replaces anything, and replaces them together.

A fake sweep is built from copies of a shipped model and hand-written training records
(milliseconds); nothing is trained.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

import pushenv_agents
from pushenv.io import atomic_write_json, load_json
from pushenv_agents.ship import ship
from scripts import ship_sweep

GOOD = pushenv_agents.shipped_model_path("ppo", "paper", 0)
OTHER = pushenv_agents.shipped_model_path("ppo", "paper", 1)


def trial(sweep: Path, trial_id: str, model: Path | bytes | None = GOOD, finished: bool = True) -> Path:
    algo, scenario, seed = trial_id.split("-")[:3]
    folder = sweep / trial_id
    folder.mkdir(parents=True)
    atomic_write_json(folder / "config.json", {"algo": algo, "scenario": scenario, "seed": int(seed[4:])})
    if isinstance(model, Path):
        shutil.copyfile(model, folder / "best_model.zip")
    elif isinstance(model, bytes):
        (folder / "best_model.zip").write_bytes(model)
    if finished:
        summary = {"successes": 4, "episodes": 5, "success_rate": 0.8}
        atomic_write_json(folder / "eval.json", {"trial": trial_id, "protocols": {"paper-small": {"summary": summary}}})
    return folder


def sweep_of(folder: Path, trials: list[str], **record: object) -> Path:
    document = {"grid": {"protocols": ["paper-small"]}, "command": ["sweep"], "trials": {t: {} for t in trials}}
    atomic_write_json(folder / "sweep.json", {**document, **record})
    return folder


@pytest.fixture
def shipped(tmp_path: Path) -> Path:
    """A model folder holding a good ppo-paper-seed0 and ppo-paper-seed1 with their cards."""
    into = tmp_path / "models"
    sweep = sweep_of(tmp_path / "first", ["ppo-paper-seed0", "ppo-paper-seed1"])
    trial(sweep, "ppo-paper-seed0", OTHER)
    trial(sweep, "ppo-paper-seed1", OTHER)
    ship_sweep.ship_sweep(sweep, into)
    return into


def snapshot(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


@pytest.mark.parametrize(
    "damage",
    [
        GOOD.read_bytes()[: len(GOOD.read_bytes()) // 2],  # truncated
        b"",
        b"PK\x05\x06" + b"\0" * 18,  # an empty zip
    ],
)
def test_a_damaged_model_never_replaces_a_good_one_nor_its_card(damage: bytes, shipped: Path, tmp_path: Path) -> None:
    before = snapshot(shipped)
    sweep = sweep_of(tmp_path / "second", ["ppo-paper-seed0", "ppo-paper-seed1"])
    trial(sweep, "ppo-paper-seed0", GOOD)  # a good trial, listed first
    trial(sweep, "ppo-paper-seed1", damage)
    with pytest.raises(ValueError, match=r"trial ppo-paper-seed1: .*best_model.zip: not a model that loads"):
        ship_sweep.ship_sweep(sweep, shipped)
    assert snapshot(shipped) == before  # nothing shipped, not even the good trial; no temporaries left


def test_a_trial_missing_its_model_or_with_a_bad_card_ships_nothing(shipped: Path, tmp_path: Path) -> None:
    before = snapshot(shipped)
    sweep = sweep_of(tmp_path / "second", ["ppo-paper-seed0", "ppo-paper-seed1"])
    trial(sweep, "ppo-paper-seed0", GOOD)
    trial(sweep, "ppo-paper-seed1", None)
    with pytest.raises(ValueError, match="trial ppo-paper-seed1: .*no best_model.zip"):
        ship_sweep.ship_sweep(sweep, shipped)
    assert snapshot(shipped) == before
    shutil.copyfile(GOOD, sweep / "ppo-paper-seed1" / "best_model.zip")
    (sweep / "ppo-paper-seed1" / "learning_curve.json").write_text('{"points": 3}')
    with pytest.raises(ValueError, match="trial ppo-paper-seed1: .*cannot make a model card"):
        ship_sweep.ship_sweep(sweep, shipped)
    assert snapshot(shipped) == before


def test_a_good_sweep_replaces_model_and_card_together(shipped: Path, tmp_path: Path) -> None:
    sweep = sweep_of(tmp_path / "second", ["ppo-paper-seed0"])
    trial(sweep, "ppo-paper-seed0", GOOD)
    ship_sweep.ship_sweep(sweep, shipped)
    assert (shipped / "ppo-paper-seed0.zip").read_bytes() == GOOD.read_bytes()
    card = load_json(shipped / "ppo-paper-seed0.json")
    import hashlib

    assert card["model_sha256"] == hashlib.sha256(GOOD.read_bytes()).hexdigest()
    assert sorted(p.name for p in shipped.iterdir()) == [
        "ppo-paper-seed0.json", "ppo-paper-seed0.zip", "ppo-paper-seed1.json", "ppo-paper-seed1.zip",
    ]  # fmt: skip


def test_ship_alone_checks_first(shipped: Path, tmp_path: Path) -> None:
    before = snapshot(shipped)
    run = trial(tmp_path / "runs", "ppo-paper-seed0", GOOD.read_bytes()[:1000])
    with pytest.raises(ValueError, match="not a model that loads"):
        ship(run, "ppo-paper-seed0", shipped)
    assert snapshot(shipped) == before


@pytest.mark.parametrize(
    "trial_id",
    ["ppo-paper-seed0-/../../outside", "ppo-paper-seed0-a/b", "ppo-paper-seed0-\n", "ppo-paper-seed0-x y"],
)
def test_a_trial_id_that_walks_out_of_the_sweep_is_refused(trial_id: str, tmp_path: Path) -> None:
    sweep = sweep_of(tmp_path / "sweep", [trial_id])
    with pytest.raises(ValueError, match="is not named <algo>-<scenario>-seed<k>"):
        ship_sweep.ship_sweep(sweep, tmp_path / "models")
    assert not (tmp_path / "models").exists()


def test_a_trial_folder_that_is_a_link_is_refused(tmp_path: Path) -> None:
    elsewhere = trial(tmp_path / "elsewhere", "ppo-paper-seed0", GOOD)
    sweep = sweep_of(tmp_path / "sweep", ["ppo-paper-seed0"])
    (sweep / "ppo-paper-seed0").symlink_to(elsewhere, target_is_directory=True)
    with pytest.raises(ValueError, match="is a link or not a folder"):
        ship_sweep.ship_sweep(sweep, tmp_path / "models")


@pytest.mark.parametrize(
    ("record", "problem"),
    [
        ({"command": 5}, "its command is no list of strings"),
        ({"command": "abc"}, "its command is no list of strings"),
        ({"command": ["sweep", 3]}, "its command is no list of strings"),
        ({"grid": {}}, "its grid names no protocols"),
        ({"grid": {"protocols": "paper-small"}}, "its grid names no protocols"),
        ({"grid": 5}, "its grid names no protocols"),
    ],
)
def test_a_sweep_record_of_the_wrong_types_ships_nothing_and_names_it(
    record: dict, problem: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    sweep = sweep_of(tmp_path / "sweep", ["ppo-paper-seed0"], **record)
    trial(sweep, "ppo-paper-seed0", GOOD)
    with pytest.raises(SystemExit) as exit_:
        ship_sweep.main([str(sweep), "--into", str(tmp_path / "models")])
    assert exit_.value.code == 2
    assert f"error: {sweep / 'sweep.json'}: not a sweep record ({problem})" in capsys.readouterr().err
    assert not (tmp_path / "models").exists()


@pytest.mark.parametrize(
    "document",
    [
        {},
        {"trial": "ppo-paper-seed1", "protocols": {}},  # another trial's, no protocol
        {"trial": "ppo-paper-seed1", "protocols": {"paper-small": {}}},  # no summary
        {"trial": "ppo-paper-seed0", "protocols": {"paper-small": {"summary": {}}}},  # another trial's
    ],
)
def test_a_trial_the_sweep_would_run_again_is_unfinished_and_not_shipped(document: dict, tmp_path: Path) -> None:
    command = ["scripts/sweep.py", "--out", "runs/a b", "--seeds", "0", "1"]
    sweep = sweep_of(tmp_path / "sweep", ["ppo-paper-seed0", "ppo-paper-seed1"], command=command)
    trial(sweep, "ppo-paper-seed0", GOOD)
    atomic_write_json(trial(sweep, "ppo-paper-seed1", GOOD) / "eval.json", document)
    shipped, unfinished = ship_sweep.ship_sweep(sweep, tmp_path / "models")
    assert [p.name for p in shipped] == ["ppo-paper-seed0.zip"] and unfinished == ["ppo-paper-seed1"]
    card = load_json(tmp_path / "models" / "ppo-paper-seed0.json")
    assert card["command"] == "pushenv-sweep --out 'runs/a b' --seeds 0 1"  # argv[0]: the module
