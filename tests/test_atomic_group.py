"""Files replaced together stay together: a process killed half-way through ``atomic_group``'s
renames leaves a journal that the next writer or reader rolls forward, and a model card is never
read as the card of another model."""

from __future__ import annotations

import hashlib
import json
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

import pushenv_agents
from pushenv.io import atomic_group, atomic_write_json, complete_groups, is_temporary
from pushenv_agents.plots import read_learning_curves

KILL_AFTER_FIRST_RENAME = textwrap.dedent(
    """
    import os, sys
    from pathlib import Path
    import pushenv.io as io

    real_replace = os.replace
    calls = []

    def replace_then_die(src, dst):
        real_replace(src, dst)
        if Path(dst).name.startswith(".pushenv-group-"):
            return  # the journal itself, written before the group's renames
        calls.append(dst)
        if len(calls) == 1:
            os._exit(9)  # killed between the first and the second rename

    io.os.replace = replace_then_die
    folder = Path(sys.argv[1])
    with io.atomic_group() as stage:
        for name in sys.argv[2:]:
            stage(folder / name, f"new {name}".encode())
    """
)


def killed_group(folder: Path, *names: str) -> None:
    """Run a group over ``names`` in ``folder`` in a child process killed after its first rename."""
    done = subprocess.run([sys.executable, "-c", KILL_AFTER_FIRST_RENAME, str(folder), *names], check=False)
    assert done.returncode == 9


def leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.startswith("."))


def test_a_group_killed_between_its_renames_is_rolled_forward(tmp_path: Path) -> None:
    for name in ("a.zip", "a.json"):
        (tmp_path / name).write_text(f"old {name}")
    killed_group(tmp_path, "a.zip", "a.json")
    # half replaced on disk: the model is new, the card still the old one, and the journal says so
    assert (tmp_path / "a.zip").read_text() == "new a.zip"
    assert (tmp_path / "a.json").read_text() == "old a.json"
    assert any(name.startswith(".pushenv-group-") for name in leftovers(tmp_path))

    assert complete_groups(tmp_path) == [tmp_path / "a.json"]
    assert (tmp_path / "a.json").read_text() == "new a.json"
    assert leftovers(tmp_path) == []
    assert complete_groups(tmp_path) == []  # idempotent


def test_the_next_group_in_the_folder_finishes_the_killed_one_first(tmp_path: Path) -> None:
    killed_group(tmp_path, "m.zip", "m.json")
    with atomic_group() as stage:
        stage(tmp_path / "other.txt", b"x")
    assert (tmp_path / "m.json").read_text() == "new m.json"
    assert leftovers(tmp_path) == []


def test_an_error_in_the_block_replaces_nothing_and_leaves_nothing(tmp_path: Path) -> None:
    (tmp_path / "a.txt").write_text("old")
    with pytest.raises(RuntimeError), atomic_group() as stage:
        stage(tmp_path / "a.txt", b"new")
        stage(tmp_path / "b.txt", b"new")
        raise RuntimeError("a check failed")
    assert (tmp_path / "a.txt").read_text() == "old"
    assert not (tmp_path / "b.txt").exists()
    assert leftovers(tmp_path) == []


def test_a_journal_that_names_files_not_ours_touches_nothing(tmp_path: Path) -> None:
    inside = tmp_path / "models"
    inside.mkdir()
    (tmp_path / "outside.txt").write_text("user's")
    (inside / ".notes.txt").write_text("user's dot-file")
    (inside / "card.json").write_text("user's card")
    journal = inside / ".pushenv-group-0123456789abcdef.json"
    for pairs in (
        [["../outside.txt", "card.json"]],
        [[".notes.txt", "card.json"]],
        [[".card.json.pushenv-tmp-abcdefgh.json", "../outside.txt"]],
        {"not": "a list"},
    ):
        journal.write_text(json.dumps(pairs))
        assert complete_groups(inside) == []
        assert journal.exists()  # not ours to act on, not ours to delete
    assert (tmp_path / "outside.txt").read_text() == "user's"
    assert (inside / ".notes.txt").read_text() == "user's dot-file"
    assert (inside / "card.json").read_text() == "user's card"
    journal.write_text("{ not json")
    assert complete_groups(inside) == []


def card_of(model: Path, digest: str | None) -> dict[str, object]:
    card = json.loads(model.with_suffix(".json").read_text())
    card["model_sha256"] = digest
    return card


def test_a_card_of_another_model_is_refused_naming_both_files(tmp_path: Path) -> None:
    shipped = pushenv_agents.shipped_model_path("ppo", "paper", 0)
    model = tmp_path / shipped.name
    model.write_bytes(shipped.read_bytes())
    card = tmp_path / shipped.with_suffix(".json").name
    atomic_write_json(card, card_of(shipped, hashlib.sha256(shipped.read_bytes()).hexdigest()))
    assert [s.seed for s in read_learning_curves(tmp_path)[("paper", "ppo")]] == [0]

    atomic_write_json(card, card_of(shipped, "0" * 64))
    with pytest.raises(ValueError, match=rf"{card.name} describes another model than .*{model.name}"):
        read_learning_curves(tmp_path)


def test_a_ship_killed_between_model_and_card_reads_as_the_new_pair(tmp_path: Path) -> None:
    """The learning-curve reader finishes the group before it reads a card."""
    shipped = pushenv_agents.shipped_model_path("ppo", "paper", 0)
    new_model = pushenv_agents.shipped_model_path("ppo", "paper", 1).read_bytes()
    (tmp_path / shipped.name).write_bytes(shipped.read_bytes())
    atomic_write_json(tmp_path / "old.json", card_of(shipped, hashlib.sha256(shipped.read_bytes()).hexdigest()))
    (tmp_path / "old.json").rename(tmp_path / shipped.with_suffix(".json").name)
    new_card = card_of(shipped, hashlib.sha256(new_model).hexdigest())
    staged = {shipped.name: new_model, shipped.with_suffix(".json").name: json.dumps(new_card).encode()}
    # stage both by hand as the killed process did: journal written, first rename done
    tmps = []
    for name, data in staged.items():
        tmp = tmp_path / f".{name}.pushenv-tmp-abcd{len(tmps):04d}{Path(name).suffix}"
        tmp.write_bytes(data)
        assert is_temporary(tmp)
        tmps.append([tmp.name, name])
    (tmp_path / ".pushenv-group-00000000000000aa.json").write_text(json.dumps(tmps))
    (tmp_path / tmps[0][0]).replace(tmp_path / shipped.name)

    grouped = read_learning_curves(tmp_path)  # would refuse the stale card without the roll-forward
    assert [s.seed for s in grouped[("paper", "ppo")]] == [0]
    assert leftovers(tmp_path) == []
