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
import tempfile
from collections.abc import Iterator, Mapping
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
]

_CHECKSUM_KEY = "__sha256__"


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
        dir=target.parent, prefix=f".{target.name}.", suffix=target.suffix if suffix is None else suffix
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


def load_json(path: str | os.PathLike[str]) -> Any:
    """Read JSON; ``CorruptFileError`` naming the file if it does not parse."""
    try:
        return json.loads(Path(path).read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise CorruptFileError(f"{path}: not valid JSON ({exc})") from exc


def _digest(arrays: Mapping[str, np.ndarray]) -> str:
    h = hashlib.sha256()
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        h.update(name.encode())
        h.update(str(a.dtype).encode())
        h.update(str(a.shape).encode())
        h.update(a.tobytes())
    return h.hexdigest()


def save_arrays(path: str | os.PathLike[str], arrays: Mapping[str, np.ndarray]) -> None:
    """Save named arrays as an ``.npz`` with a content checksum, atomically."""
    if _CHECKSUM_KEY in arrays:
        raise ValueError(f"array name {_CHECKSUM_KEY!r} is reserved")
    buffer = io.BytesIO()
    payload = {k: np.asarray(v) for k, v in arrays.items()}
    payload[_CHECKSUM_KEY] = np.array(_digest(payload))
    np.savez(buffer, **payload)  # type: ignore[arg-type]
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
