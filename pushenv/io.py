"""Atomic, checked files: every file the project writes goes through here.

A file is written to a temporary name in its own directory, flushed to disk and renamed over
the target (``os.replace`` is atomic on POSIX), so an interrupted run leaves either the old file
or the new one, never half of one. Array bundles carry a SHA-256 of their content, checked on
load: a truncated or altered file raises ``CorruptFileError`` instead of being used.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import os
import re
import secrets
import stat
import tempfile
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "CorruptFileError",
    "atomic_path",
    "atomic_write_bytes",
    "atomic_write_text",
    "atomic_write_json",
    "save_arrays",
    "load_arrays",
    "load_json",
    "TEMPORARY_MARK",
    "is_temporary",
    "exclusive_lock",
    "atomic_group",
    "complete_groups",
    "parse_json",
    "read_bounded",
    "nested_deeper_than",
    "JSON_MAX_DEPTH",
    "JSON_MAX_BYTES",
]

JSON_MAX_DEPTH = 64  # nesting of arrays and objects a JSON file the project reads may have
JSON_MAX_BYTES = 64 * 2**20  # size of a JSON file the project reads (its own are kilobytes)

_CHECKSUM_KEY = "__sha256__"
TEMPORARY_MARK = ".pushenv-tmp-"  # in every temporary's name: what tells ours from a user's dot-files
_TEMPORARY = re.compile(r"^\..+" + re.escape(TEMPORARY_MARK) + r"[A-Za-z0-9_]{8}(\.[^.]*)?$")

try:  # POSIX; elsewhere (Windows) msvcrt's lock: a missing fcntl never makes a module unimportable
    import fcntl as _fcntl
except ImportError:  # pragma: no cover - not POSIX
    _fcntl = None  # type: ignore[assignment]


class CorruptFileError(ValueError):
    """A file the project wrote is unreadable, truncated or fails its checksum."""


def _current_umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str], suffix: str | None = None) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success it replaces ``path`` atomically.

    For writers that want a file name (``savefig``, SB3's ``model.save``). ``suffix`` defaults to
    the target's, since some writers choose the format by extension.
    """
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(
        dir=target.parent, prefix=f".{target.name}{TEMPORARY_MARK}", suffix=target.suffix if suffix is None else suffix
    )
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        yield tmp
        with open(tmp, "rb") as fh:
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o666 & ~_current_umask())  # mkstemp makes 0600; a plain write would not
        os.replace(tmp, target)
    finally:
        if tmp.exists():
            tmp.unlink()


def is_temporary(path: str | os.PathLike[str]) -> bool:
    """Whether ``path`` is a temporary of ``atomic_path`` left by a killed write: a regular file (not
    a link) named ``.<target>.pushenv-tmp-<8 characters><suffix>``. A user's dot-file
    (``.env.template``, ``.my.settings.json``) is not."""
    p = Path(path)
    return bool(_TEMPORARY.match(p.name)) and _is_regular(p)


def _is_regular(path: Path) -> bool:
    """Whether ``path`` is a regular file itself (a link is not)."""
    try:
        return stat.S_ISREG(os.lstat(path).st_mode)
    except OSError:
        return False


def _lock_fd(fd: int, path: Path) -> None:
    """Lock ``fd`` exclusively without waiting: BlockingIOError if another process holds it."""
    if _fcntl is not None:
        _fcntl.flock(fd, _fcntl.LOCK_EX | _fcntl.LOCK_NB)
        return
    import importlib

    try:
        msvcrt: Any = importlib.import_module("msvcrt")
    except ImportError:  # neither: the folder is used unlocked, as before locks existed
        import warnings

        warnings.warn(f"{path}: no file locking on this platform; one run at a time", RuntimeWarning, stacklevel=3)
        return
    try:
        msvcrt.locking(fd, msvcrt.LK_NBLCK, 1)
    except OSError:
        raise BlockingIOError(f"{path} is held by another process") from None


@contextlib.contextmanager
def exclusive_lock(path: str | os.PathLike[str]) -> Iterator[None]:
    """Hold the lock file ``path`` (created if missing) for the block; ``BlockingIOError`` if another
    process holds it, ``ValueError`` naming it if it is a link, a folder or not a regular file (a
    lock is never followed elsewhere). fcntl locks on POSIX, msvcrt on Windows; the lock goes with
    the process, so a killed run leaves none."""
    p = Path(path)
    if p.is_symlink() or (p.exists() and not p.is_file()):
        kind = "a symbolic link" if p.is_symlink() else "a folder" if p.is_dir() else "not a regular file"
        raise ValueError(f"{p} is {kind}, not a lock file this project made; remove it or choose another folder")
    try:
        fd = os.open(p, os.O_RDWR | os.O_CREAT | getattr(os, "O_NOFOLLOW", 0), 0o644)
    except OSError as exc:
        raise ValueError(f"{p}: cannot open the lock file ({exc.strerror})") from None
    try:
        _lock_fd(fd, p)
        yield
    finally:
        os.close(fd)


_GROUP_JOURNAL = re.compile(r"^\.pushenv-group-[0-9a-f]{16}\.json$")
_GROUP_JOURNAL_MAX_BYTES = 2**20


def _is_group_journal(path: Path) -> bool:
    """Whether ``path`` is a journal of ``atomic_group``: a regular file named
    ``.pushenv-group-<16 hex digits>.json`` (a name only this module makes)."""
    return bool(_GROUP_JOURNAL.match(path.name)) and _is_regular(path)


def complete_groups(folder: str | os.PathLike[str]) -> list[Path]:
    """Finish the groups of ``atomic_group`` that a killed process left half-replaced in
    ``folder``; return the targets replaced now (in the order staged).

    A group's journal lists its (temporary, target) pairs; it is written complete before the
    first rename and removed after the last, so a journal on disk means some renames may not
    have happened: each temporary still there replaces its target (renames already done left no
    temporary), then the journal goes. Only names this module makes are acted on: a pair is
    taken only if both are plain names in ``folder`` and the temporary is
    ``.<target>.pushenv-tmp-...``; a journal that does not parse, or a pair that is not ours,
    is left as it is. Idempotent; a folder that is missing or unreadable completes nothing."""
    where = Path(folder)
    try:
        journals = sorted(p for p in where.iterdir() if _is_group_journal(p))
    except OSError:
        return []
    done: list[Path] = []
    for journal in journals:
        try:
            pairs = parse_json(read_bounded(journal, _GROUP_JOURNAL_MAX_BYTES, "group journal"), journal)
        except (OSError, CorruptFileError):
            continue
        if not isinstance(pairs, list) or not all(_ours(pair) for pair in pairs):
            continue
        for tmp_name, target_name in pairs:
            tmp = where / tmp_name
            if is_temporary(tmp):
                os.replace(tmp, where / target_name)
                done.append(where / target_name)
        journal.unlink()
    return done


def _ours(pair: Any) -> bool:
    """Whether a journal entry is a (temporary, target) pair that ``atomic_group`` wrote."""
    if not (isinstance(pair, list) and len(pair) == 2 and all(isinstance(n, str) for n in pair)):
        return False
    tmp_name, target_name = pair
    plain = all(n and n == Path(n).name and n not in (".", "..") for n in pair)
    return plain and tmp_name.startswith(f".{target_name}{TEMPORARY_MARK}") and bool(_TEMPORARY.match(tmp_name))


@contextlib.contextmanager
def atomic_group() -> Iterator[Callable[[str | os.PathLike[str], bytes], Path]]:
    """Several files replaced together, all or none, even if the process is killed.

    ``stage(path, data)`` writes ``data`` to a temporary beside ``path`` (flushed to disk) and
    returns it, for the caller to check. When the block ends without an error, a journal of the
    (temporary, target) pairs is written in each target folder (atomically), then every
    temporary replaces its target in the order staged, then the journals go. On an error no
    target is replaced and the temporaries are removed. A process killed between the journal
    and its last rename leaves the journal: ``complete_groups(folder)`` rolls the group forward,
    and the first ``stage`` into a folder calls it, as do the readers that rely on a group
    (``pushenv_agents.plots.read_learning_curves``)."""
    staged: list[tuple[Path, Path]] = []
    seen: set[Path] = set()

    def stage(path: str | os.PathLike[str], data: bytes) -> Path:
        target = Path(path)
        target.parent.mkdir(parents=True, exist_ok=True)
        if target.parent not in seen:
            seen.add(target.parent)
            complete_groups(target.parent)  # an earlier group killed half-way is finished first
        fd, tmp_name = tempfile.mkstemp(
            dir=target.parent, prefix=f".{target.name}{TEMPORARY_MARK}", suffix=target.suffix
        )
        staged.append((Path(tmp_name), target))
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp_name, 0o666 & ~_current_umask())
        return Path(tmp_name)

    journals: list[Path] = []
    renaming = False
    try:
        yield stage
        folders: dict[Path, list[list[str]]] = {}
        for tmp, target in staged:
            folders.setdefault(target.parent, []).append([tmp.name, target.name])
        for folder, pairs in folders.items():
            journal = folder / f".pushenv-group-{secrets.token_hex(8)}.json"
            atomic_write_json(journal, pairs)
            journals.append(journal)
        renaming = True  # from here on the group is committed: complete_groups finishes it
        for tmp, target in staged:
            os.replace(tmp, target)
        for journal in journals:
            journal.unlink()
    finally:
        if not renaming:  # an error before the renames: the group did not happen
            for path in [tmp for tmp, _ in staged] + journals:
                if path.exists():
                    path.unlink()


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> None:
    """Write ``data`` to ``path`` atomically."""
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        fh.write(data)


def atomic_write_text(path: str | os.PathLike[str], text: str) -> None:
    """Write UTF-8 ``text`` to ``path`` atomically."""
    atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_json(path: str | os.PathLike[str], obj: Any) -> None:
    """Write ``obj`` as indented JSON atomically (NaN and infinity are refused)."""
    atomic_write_text(path, json.dumps(obj, indent=2, sort_keys=False, allow_nan=False) + "\n")


def nested_deeper_than(value: Any, max_depth: int) -> bool:
    """Whether ``value`` nests arrays/objects deeper than ``max_depth`` (an iterative walk)."""
    stack: list[tuple[Any, int]] = [(value, 1)]
    while stack:
        item, depth = stack.pop()
        children = item.values() if isinstance(item, dict) else item if isinstance(item, list) else None
        if children is None:
            continue
        if depth > max_depth:
            return True
        stack.extend((child, depth + 1) for child in children if isinstance(child, (dict, list)))
    return False


def parse_json(text: str | bytes, source: str | os.PathLike[str], max_depth: int = JSON_MAX_DEPTH) -> Any:
    """``text`` as JSON; ``CorruptFileError`` naming ``source`` if it is not UTF-8, does not parse,
    or nests arrays and objects deeper than ``max_depth`` (never a RecursionError)."""
    try:
        if isinstance(text, bytes):
            text = text.decode("utf-8")
        value = json.loads(text)
    except (UnicodeDecodeError, ValueError) as exc:  # JSONDecodeError, and integers of too many digits
        raise CorruptFileError(f"{source}: not valid JSON ({str(exc)[:200]})") from None
    except RecursionError:
        raise CorruptFileError(f"{source}: JSON nested deeper than {max_depth} levels; not read") from None
    if nested_deeper_than(value, max_depth):
        raise CorruptFileError(f"{source}: JSON nested deeper than {max_depth} levels; not read")
    return value


def read_bounded(path: str | os.PathLike[str], limit: int, what: str = "file") -> bytes:
    """The bytes of the regular file ``path``, at most ``limit`` of them: ``CorruptFileError``
    naming it if it is larger (read once, never more than ``limit + 1`` bytes) or not a regular
    file (a folder, a FIFO that would block the read); ``FileNotFoundError`` if it is missing."""
    p = Path(path)
    if not stat.S_ISREG(os.stat(p).st_mode):  # FileNotFoundError if missing
        raise CorruptFileError(f"{p}: not a regular file (a folder or a device), not a {what}")
    with open(p, "rb") as fh:
        content = fh.read(limit + 1)
    if len(content) > limit:
        raise CorruptFileError(f"{p}: larger than {limit} bytes, the bound of a {what}; not read")
    return content


def load_json(path: str | os.PathLike[str], max_bytes: int = JSON_MAX_BYTES) -> Any:
    """Read JSON; ``CorruptFileError`` naming the file if it does not parse, is larger than
    ``max_bytes``, nests deeper than ``JSON_MAX_DEPTH`` or is not a regular file."""
    return parse_json(read_bounded(path, max_bytes, "JSON file"), path)


def _digest(arrays: Mapping[str, np.ndarray]) -> str:
    h = hashlib.sha256()
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        h.update(name.encode())
        h.update(str(a.dtype).encode())
        h.update(str(a.shape).encode())
        h.update(a.tobytes())
    return h.hexdigest()


def save_arrays(path: str | os.PathLike[str], arrays: Mapping[str, np.ndarray], compress: bool = False) -> None:
    """Save named arrays as an ``.npz`` with a content checksum, atomically; ``compress``: zip's
    deflate (``np.savez_compressed``: for tables with many repeated values)."""
    if _CHECKSUM_KEY in arrays:
        raise ValueError(f"array name {_CHECKSUM_KEY!r} is reserved")
    buffer = io.BytesIO()
    payload = {k: np.asarray(v) for k, v in arrays.items()}
    payload[_CHECKSUM_KEY] = np.array(_digest(payload))
    (np.savez_compressed if compress else np.savez)(buffer, **payload)  # type: ignore[arg-type]
    atomic_write_bytes(path, buffer.getvalue())


def load_arrays(path: str | os.PathLike[str]) -> dict[str, np.ndarray]:
    """Load arrays saved by ``save_arrays``; ``CorruptFileError`` if unreadable or altered."""
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
    except FileNotFoundError:
        raise
    except Exception as exc:  # zipfile, zlib, pickle and value errors all mean the same here
        raise CorruptFileError(f"{path}: unreadable array file ({type(exc).__name__}: {exc})") from exc
    stored = arrays.pop(_CHECKSUM_KEY, None)
    if stored is None or str(stored) != _digest(arrays):
        raise CorruptFileError(f"{path}: checksum missing or wrong; the file is corrupt")
    return arrays
