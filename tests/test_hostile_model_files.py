"""Model files made to run code, exhaust memory or crash the reader: each refused in one clear
error naming the file, before anything it names is imported and before anything large is read.

The files are copies of a shipped model with one thing changed, built here in milliseconds.
"""

from __future__ import annotations

import json
import random
import sys
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import pushenv_agents
from pushenv.io import CorruptFileError
from pushenv_agents.loading import MAX_DATA_BYTES, read_model_file
from scripts import compare

SHIPPED = pushenv_agents.shipped_model_path("ppo", "paper")


def rebuild(target: Path, edit_data: Any = None, members: dict[str, Any] | None = None, source: Path = SHIPPED) -> Path:
    """A copy of ``source`` with ``edit_data(data)`` applied and ``members`` replaced (name -> bytes,
    or (bytes, compression method))."""
    members = dict(members or {})
    with zipfile.ZipFile(source) as zin, zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            content: Any = zin.read(item.filename)
            if item.filename == "data" and edit_data is not None:
                data = json.loads(content)
                edit_data(data)
                content = json.dumps(data).encode()
            content = members.pop(item.filename, content)
            method = zipfile.ZIP_DEFLATED
            if isinstance(content, tuple):
                content, method = content
            zout.writestr(zipfile.ZipInfo(item.filename), content, compress_type=method)
        for name, content in members.items():
            zout.writestr(name, content)
    return target


@pytest.fixture
def probe_module(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> tuple[str, Path]:
    """A module on the path that leaves a marker file when imported."""
    name = f"pushenv_probe_{tmp_path.name.replace('-', '_')}"
    marker = tmp_path / "imported"
    (tmp_path / f"{name}.py").write_text(f"open({str(marker)!r}, 'w').close()\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    return name, marker


@pytest.mark.parametrize(
    "entry",
    [
        {"env": "{module}:X-v0"},  # SB3 makes an env of a string "env": gym.make imports the module
        {"env": "{module}:X-v0", "policy": "{module}:Y"},
        {"_vec_normalize_env": "{module}:X-v0"},
    ],
)
def test_an_entry_naming_a_module_imports_nothing(
    entry: dict[str, str], probe_module: tuple[str, Path], tmp_path: Path
) -> None:
    module, marker = probe_module
    named = {key: value.format(module=module) for key, value in entry.items()}
    evil = rebuild(tmp_path / "evil.zip", lambda data: data.update(named))
    with pytest.raises(CorruptFileError, match="not one an SB3 PPO model saves") as error:
        pushenv_agents.load_agent(evil)
    assert "evil.zip" in str(error.value) and sorted(named)[0] in str(error.value)
    assert not marker.exists() and module not in sys.modules


def test_the_comparison_on_a_file_naming_a_module_imports_nothing(
    probe_module: tuple[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    module, marker = probe_module
    evil = rebuild(tmp_path / "evil.zip", lambda data: data.update(env=f"{module}:X-v0"))
    out = tmp_path / "out"
    assert compare.main(["--protocols", "paper-small", "--policies", str(evil), "--out", str(out)]) == 2
    assert "evil.zip" in capsys.readouterr().err
    assert not marker.exists() and module not in sys.modules


@pytest.mark.parametrize(
    ("change", "named"),
    [
        ({"predict": 0}, "'predict'"),  # a method of the model, replaced by the file
        ({"__class__": "x"}, "'__class__'"),
        ({"policy": None}, "'policy'"),
        ({"n_steps": "64"}, "'n_steps' is '64', not an integer"),  # SB3's own entries: their kinds
        ({"gamma": [0.99]}, "'gamma' is [0.99], not a number"),
        ({"seed": 2**40}, "'seed'"),
        ({"verbose": True}, "'verbose'"),
        ({"_last_obs": [1, 2]}, "'_last_obs'"),
        ({"rollout_buffer_kwargs": {"device": "cuda"}}, "'rollout_buffer_kwargs'"),
        ({"n_envs": 0}, "'n_envs'"),
    ],
)
def test_only_sb3s_entries_of_their_kinds_are_loaded(change: dict[str, Any], named: str, tmp_path: Path) -> None:
    bad = rebuild(tmp_path / "bad.zip", lambda data: data.update(change))
    with pytest.raises(CorruptFileError, match=named.replace("[", r"\[").replace("]", r"\]")) as error:
        pushenv_agents.load_agent(bad)
    assert "bad.zip" in str(error.value)


def test_a_dqn_entry_of_the_wrong_kind_is_refused(tmp_path: Path) -> None:
    bad = rebuild(
        tmp_path / "bad.zip",
        lambda data: data.update(replay_buffer_kwargs={"device": "cuda"}),
        source=pushenv_agents.shipped_model_path("dqn", "paper"),
    )
    with pytest.raises(CorruptFileError, match="'replay_buffer_kwargs'"):
        pushenv_agents.load_agent(bad)


def test_loading_leaves_the_callers_generators_alone() -> None:
    import torch

    random.seed(11)
    np.random.seed(12)  # noqa: NPY002 (the global generator is what is checked)
    torch.manual_seed(13)
    before = (random.random(), np.random.random(), torch.rand(1).item())  # noqa: NPY002
    random.seed(11)
    np.random.seed(12)  # noqa: NPY002
    torch.manual_seed(13)
    pushenv_agents.load_agent(SHIPPED)  # the file says seed 0
    assert (random.random(), np.random.random(), torch.rand(1).item()) == before  # noqa: NPY002


# -- sizes and zip features ----------------------------------------------------------------------------


def test_a_data_member_past_its_bound_is_refused_from_its_header(tmp_path: Path) -> None:
    big = rebuild(tmp_path / "big.zip", members={"data": b"{" + b" " * (MAX_DATA_BYTES + 10) + b"}"})
    assert big.stat().st_size < SHIPPED.stat().st_size + 100_000  # whitespace compresses: a small file
    with pytest.raises(CorruptFileError, match="'data' holds .* bytes, more than") as error:
        read_model_file(big)
    assert "big.zip" in str(error.value)
    with pytest.raises(CorruptFileError, match="big.zip"):
        pushenv_agents.load_agent(big)


def patch_headers(path: Path, member: str, field: int, value: int, width: int) -> bytes:
    """``path``'s bytes with ``member``'s local-header field at offset ``field`` (and its central
    directory copy, two bytes further) set to ``value``."""
    raw = bytearray(path.read_bytes())
    with zipfile.ZipFile(path) as zf:
        offset = zf.getinfo(member).header_offset
    raw[offset + field : offset + field + width] = value.to_bytes(width, "little")
    start = 0
    while (start := raw.find(b"PK\x01\x02", start)) >= 0:
        name_length = int.from_bytes(raw[start + 28 : start + 30], "little")
        if raw[start + 46 : start + 46 + name_length] == member.encode():
            raw[start + field + 2 : start + field + 2 + width] = value.to_bytes(width, "little")
        start += 4
    return bytes(raw)


def test_a_member_whose_header_understates_its_size_is_read_only_to_its_bound(tmp_path: Path) -> None:
    """A header claiming a small member: decompression stops at the claimed size and the CRC fails."""
    big = rebuild(tmp_path / "big.zip", members={"system_info.txt": b" " * 3_000_000})
    lying = tmp_path / "lying.zip"
    lying.write_bytes(patch_headers(big, "system_info.txt", 22, 10, 4))
    with pytest.raises(CorruptFileError, match="lying.zip"):
        read_model_file(lying)


def test_a_tensor_member_larger_than_its_network_needs_is_refused_unread(tmp_path: Path) -> None:
    big = rebuild(tmp_path / "big.zip", members={"policy.pth": b"\0" * 40_000_000})
    assert big.stat().st_size < SHIPPED.stat().st_size + 100_000
    with pytest.raises(CorruptFileError, match="'policy.pth' holds 40000000 bytes, more than"):
        pushenv_agents.load_agent(big)


def test_a_member_sb3_does_not_write_is_refused(tmp_path: Path) -> None:
    extra = rebuild(tmp_path / "extra.zip", members={"payload.pth": b"x"})
    with pytest.raises(CorruptFileError, match="'payload.pth' that SB3 does not write"):
        pushenv_agents.load_agent(extra)


@pytest.mark.parametrize("depth", [100, 200_000])
def test_deeply_nested_data_is_refused_not_a_recursion_error(depth: int, tmp_path: Path) -> None:
    nested = ("[" * depth + "]" * depth).encode()
    deep = rebuild(tmp_path / "deep.zip", members={"data": b'{"policy_kwargs": {"net_arch": ' + nested + b"}}"})
    with pytest.raises(CorruptFileError, match="deep.zip.*nested deeper than"):
        pushenv_agents.load_agent(deep)


@pytest.mark.parametrize("method", [zipfile.ZIP_BZIP2, zipfile.ZIP_LZMA])
def test_a_compression_sb3_does_not_write_is_refused_naming_the_file(method: int, tmp_path: Path) -> None:
    odd = rebuild(tmp_path / "odd.zip", members={"policy.pth": (SHIPPED_POLICY(), method)})
    with pytest.raises(CorruptFileError, match=f"odd.zip: member 'policy.pth' uses zip compression method {method}"):
        pushenv_agents.load_agent(odd)


def SHIPPED_POLICY() -> bytes:  # noqa: N802
    with zipfile.ZipFile(SHIPPED) as zf:
        return zf.read("policy.pth")


@pytest.mark.parametrize(("field", "value", "message"), [(8, 99, "compression method 99"), (6, 1, "encrypted")])
def test_an_unknown_compression_method_or_the_encrypted_flag_is_refused(
    field: int, value: int, message: str, tmp_path: Path
) -> None:
    bad = tmp_path / "bad.zip"
    bad.write_bytes(patch_headers(rebuild(tmp_path / "good.zip"), "policy.pth", field, value, 2))
    with pytest.raises(CorruptFileError, match=f"bad.zip.*{message}"):
        pushenv_agents.load_agent(bad)


def test_a_damaged_member_is_refused(tmp_path: Path) -> None:
    good = rebuild(tmp_path / "good.zip")
    raw = bytearray(good.read_bytes())
    with zipfile.ZipFile(good) as zf:
        info = zf.getinfo("policy.pth")
    raw[info.header_offset + 30 + len("policy.pth") + 200] ^= 0xFF
    (tmp_path / "bad.zip").write_bytes(bytes(raw))
    with pytest.raises(CorruptFileError, match="bad.zip"):
        pushenv_agents.load_agent(tmp_path / "bad.zip")


# -- the other JSON files read from a user's disk --------------------------------------------------------


@pytest.mark.parametrize("suffix", [".json", ".toml"])
def test_a_deeply_nested_grid_file_is_a_clear_error(suffix: str, tmp_path: Path) -> None:
    from scripts.sweep_grid import grid_from_file

    depth = 100_000
    grid = tmp_path / f"grid{suffix}"
    nested = "[" * depth + "]" * depth
    grid.write_text(f'{{"seeds": {nested}}}' if suffix == ".json" else f"seeds = {nested}\n")
    with pytest.raises(ValueError, match=f"--grid {grid}: cannot read it .*nested deeper than"):
        grid_from_file(grid)


def test_a_deeply_nested_manifest_is_a_corrupt_file_not_a_recursion_error(tmp_path: Path) -> None:
    from pushenv.evaluation.manifest import check_folder

    depth = 100_000
    (tmp_path / "manifest.json").write_text('{"files": ' + "[" * depth + "]" * depth + "}")
    with pytest.raises(CorruptFileError, match="manifest.json.*nested deeper than"):
        check_folder(tmp_path)


def test_a_json_file_that_is_a_folder_or_a_fifo_is_a_corrupt_file_not_a_hang(tmp_path: Path) -> None:
    import os

    from pushenv.io import load_json

    (tmp_path / "folder.json").mkdir()
    os.mkfifo(tmp_path / "fifo.json")  # opening it for reading would wait for a writer forever
    for name in ("folder.json", "fifo.json"):
        with pytest.raises(CorruptFileError, match=f"{name}: not a regular file"):
            load_json(tmp_path / name)
    with pytest.raises(FileNotFoundError):
        load_json(tmp_path / "missing.json")


def test_a_json_file_past_its_bound_is_refused_unread(tmp_path: Path) -> None:
    from pushenv.io import load_json

    big = tmp_path / "big.json"
    big.write_bytes(b"[" + b" " * 2_000 + b"]")
    with pytest.raises(CorruptFileError, match="larger than 1000 bytes"):
        load_json(big, max_bytes=1000)
    assert load_json(big, max_bytes=3000) == []
