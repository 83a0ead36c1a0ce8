"""A results folder's manifest: which run wrote which files, and whether it finished.

A command that writes a folder of results (``scripts.compare``, ``scripts.threshold_sweep``)
holds it through ``ResultsFolder``: an exclusive lock (a second run into the same folder is
refused), stale temporary files of a killed write removed, and ``manifest.json`` rewritten
after every file with the command, the versions, the run's settings and the SHA-256 of each
file written so far. Its ``status`` is ``"running"`` until the run ends, then ``"complete"``
(or ``"failed"`` with the error). A run killed part way leaves ``"running"`` and the list of
what finished; files in the folder that the manifest does not list, or whose hash differs,
are from another run. ``check_folder`` tells a complete set from a partial one.
"""

from __future__ import annotations

import datetime as _dt
import fcntl
import hashlib
import importlib.metadata
import os
import platform
import re
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import Any

from pushenv.io import CorruptFileError, atomic_write_json, load_json

__all__ = ["MANIFEST", "FolderState", "ResultsFolder", "check_folder", "versions"]

MANIFEST = "manifest.json"
LOCK = ".lock"
_TEMPORARY = re.compile(r"^\..+\.[a-z0-9_]{8}(\.[A-Za-z0-9]+)?$")  # pushenv.io.atomic_path's names
_PACKAGES = ("pushenv", "gymnasium", "numpy", "numba", "stable-baselines3", "torch", "matplotlib")


def versions() -> dict[str, str]:
    """Python and the installed versions of the packages that shape the numbers."""
    found = {"python": platform.python_version()}
    for name in _PACKAGES:
        try:
            found[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            continue
    return found


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


class ResultsFolder:
    """Hold ``out`` for one run: lock it, record every file written, mark the end.

    ``settings``: what the run was asked (protocols, policies, ...), kept in the manifest.
    ValueError if ``out`` cannot be a folder, or another run holds it.
    """

    def __init__(self, out: str | os.PathLike[str], settings: Mapping[str, Any], argv: Sequence[str] | None = None):
        self.out = Path(out)
        self.document: dict[str, Any] = {
            "status": "running",
            "command": list(sys.argv if argv is None else argv),
            "started": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
            "versions": versions(),
            "settings": dict(settings),
            "files": {},
        }
        self._lock: int | None = None

    def __enter__(self) -> ResultsFolder:
        if self.out.exists() and not self.out.is_dir():
            raise ValueError(f"{self.out} exists and is not a directory")
        self.out.mkdir(parents=True, exist_ok=True)
        fd = os.open(self.out / LOCK, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise ValueError(f"another run is writing into {self.out}; wait for it or choose another folder") from None
        self._lock = fd
        for path in self.out.iterdir():
            if path.is_file() and _TEMPORARY.match(path.name):
                path.unlink()
        self._write()
        return self

    def record(self, path: str | os.PathLike[str]) -> Path:
        """Add a file this run wrote (inside the folder) to the manifest, with its hash."""
        path = Path(path)
        name = path.resolve().relative_to(self.out.resolve()).as_posix()
        self.document["files"][name] = _sha256(path)
        self._write()
        return path

    def _write(self) -> None:
        atomic_write_json(self.out / MANIFEST, self.document)

    def __exit__(
        self, kind: type[BaseException] | None, error: BaseException | None, trace: TracebackType | None
    ) -> None:
        try:
            self.document["finished"] = _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
            if error is None:
                self.document["status"] = "complete"
            else:
                self.document["status"] = "failed"
                self.document["error"] = f"{type(error).__name__}: {error}"
            self._write()
        finally:
            if self._lock is not None:
                os.close(self._lock)
                self._lock = None


@dataclass
class FolderState:
    """What ``check_folder`` found in a results folder."""

    status: str  # the manifest's: "complete", "running" (killed part way, or still going), "failed"; "none"
    files: list[str] = field(default_factory=list)  # listed and intact
    changed: list[str] = field(default_factory=list)  # listed, but missing or with another hash
    foreign: list[str] = field(default_factory=list)  # present, not listed: another run's

    @property
    def complete(self) -> bool:
        """The run finished and every file it wrote is there as it wrote it."""
        return self.status == "complete" and not self.changed


def check_folder(out: str | os.PathLike[str]) -> FolderState:
    """Read ``out``'s manifest and check every file against it."""
    out = Path(out)
    manifest = out / MANIFEST
    present = sorted(
        p.relative_to(out).as_posix()
        for p in out.rglob("*")
        if p.is_file() and p.name not in (MANIFEST, LOCK) and not _TEMPORARY.match(p.name)
    )
    if not manifest.is_file():
        return FolderState("none", foreign=present)
    try:
        document = load_json(manifest)
        listed: dict[str, str] = dict(document["files"])
        status = str(document["status"])
    except (CorruptFileError, KeyError, TypeError, ValueError) as exc:
        raise CorruptFileError(f"{manifest}: not a results manifest ({exc})") from exc
    state = FolderState(status)
    for name, digest in listed.items():
        path = out / name
        (state.files if path.is_file() and _sha256(path) == digest else state.changed).append(name)
    state.foreign = [name for name in present if name not in listed]
    return state
