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

import contextlib
import datetime as _dt
import hashlib
import importlib.metadata
import os
import platform
import sys
import threading
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import Any

from pushenv.io import CorruptFileError, atomic_write_json, exclusive_lock, is_temporary, load_json

__all__ = ["MANIFEST", "FolderState", "ResultsFolder", "check_folder", "versions"]

MANIFEST = "manifest.json"
LOCK = ".lock"
_SHA256 = frozenset("0123456789abcdef")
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
        self._lock: contextlib.ExitStack | None = None
        self._writing = threading.Lock()  # the comparison records files from a report thread too

    def __enter__(self) -> ResultsFolder:
        if self.out.exists() and not self.out.is_dir():
            raise ValueError(f"{self.out} exists and is not a directory")
        self.out.mkdir(parents=True, exist_ok=True)
        manifest = self.out / MANIFEST
        if manifest.is_symlink() or (manifest.exists() and not manifest.is_file()):
            raise ValueError(
                f"{manifest} is {'a symbolic link' if manifest.is_symlink() else 'not a regular file'}, not a results "
                "manifest; remove it or choose another folder"
            )
        stack = contextlib.ExitStack()
        try:
            stack.enter_context(exclusive_lock(self.out / LOCK))
        except BlockingIOError:
            raise ValueError(f"another run is writing into {self.out}; wait for it or choose another folder") from None
        self._lock = stack
        for path in self.out.iterdir():
            if is_temporary(path):  # a killed write's temporary: a name only pushenv.io makes
                path.unlink()
        self._write()
        return self

    def record(self, path: str | os.PathLike[str]) -> Path:
        """Add a file this run wrote (inside the folder) to the manifest, with its hash."""
        path = Path(path)
        name = path.resolve().relative_to(self.out.resolve()).as_posix()
        digest = _sha256(path)
        with self._writing:
            self.document["files"][name] = digest
            self._write()
        return path

    def _write(self) -> None:
        """The manifest, atomically (callers hold ``_writing`` once threads may record)."""
        atomic_write_json(self.out / MANIFEST, self.document)

    def __exit__(
        self, kind: type[BaseException] | None, error: BaseException | None, trace: TracebackType | None
    ) -> None:
        try:
            with self._writing:
                self.document["finished"] = _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
                if error is None:
                    self.document["status"] = "complete"
                elif isinstance(error, KeyboardInterrupt):
                    self.document["status"] = "interrupted"  # Ctrl-C: the files listed are whole, the set is not
                else:
                    self.document["status"] = "failed"
                    self.document["error"] = f"{type(error).__name__}: {error}"
                self._write()
        finally:
            if self._lock is not None:
                self._lock.close()
                self._lock = None


@dataclass
class FolderState:
    """What ``check_folder`` found in a results folder."""

    status: str  # the manifest's: "complete", "running" (killed part way, or still going), "interrupted", "failed";
    # "none" without a manifest
    files: list[str] = field(default_factory=list)  # listed and intact
    changed: list[str] = field(default_factory=list)  # listed, but missing or with another hash
    foreign: list[str] = field(default_factory=list)  # present, not listed: another run's

    @property
    def complete(self) -> bool:
        """The run finished and every file it wrote is there as it wrote it."""
        return self.status == "complete" and not self.changed


def _listed_name(out: Path, name: Any) -> Path | None:
    """The file a manifest entry names, if it is a plain relative path inside ``out`` (no ``..``,
    not absolute, no link on the way out of the folder); else None."""
    if not isinstance(name, str) or not name or "\\" in name or "\0" in name:
        return None
    relative = Path(name)
    if relative.is_absolute() or any(part in ("", ".", "..") for part in name.split("/")):
        return None
    path = out / relative
    try:
        path.resolve().relative_to(out.resolve())
    except (ValueError, OSError, RuntimeError):
        return None
    return path


def _regular_file(path: Path) -> bool:
    return path.is_file() and not path.is_symlink()


def check_folder(out: str | os.PathLike[str]) -> FolderState:
    """Read ``out``'s manifest and check every file against it. CorruptFileError naming the
    manifest if it is not one this project writes: not a JSON object of a status and files, a
    file name outside the folder (``../x``, an absolute path, through a link), a hash that is no
    SHA-256, or ``manifest.json`` a folder or a link. A listed file counts as intact only if it
    is a regular file inside the folder with that hash."""
    out = Path(out)
    manifest = out / MANIFEST
    present = sorted(
        p.relative_to(out).as_posix()
        for p in out.rglob("*")
        if _regular_file(p) and p.name not in (MANIFEST, LOCK) and not is_temporary(p)
    )
    if manifest.is_symlink() or (manifest.exists() and not manifest.is_file()):
        raise CorruptFileError(f"{manifest}: not a results manifest (a folder or a link, not a file)")
    if not manifest.exists():
        return FolderState("none", foreign=present)
    try:
        document = load_json(manifest)
        listed: dict[str, str] = dict(document["files"])
        status = str(document["status"])
    except (CorruptFileError, KeyError, TypeError, ValueError) as exc:
        raise CorruptFileError(f"{manifest}: not a results manifest ({exc})") from exc
    for name, digest in listed.items():
        if _listed_name(out, name) is None:
            shown = str(name)[:80]
            raise CorruptFileError(f"{manifest}: not a results manifest (it lists {shown!r}, outside the folder)")
        if not (isinstance(digest, str) and len(digest) == 64 and set(digest) <= _SHA256):
            raise CorruptFileError(f"{manifest}: not a results manifest (the hash of {name!r} is no SHA-256)")
    state = FolderState(status)
    for name, digest in listed.items():
        path = out / name
        (state.files if _regular_file(path) and _sha256(path) == digest else state.changed).append(name)
    state.foreign = [name for name in present if name not in listed]
    return state
