"""The one disk cache of pushenv: arrays that are costly to make, stored under a key of what made them.

``cached_arrays(name, description, build, directory, required, version)`` loads the arrays stored
for ``description``, or calls ``build()`` and stores its arrays. The planners' tables go through it
(``pushenv_planners.cache``, version ``pushenv_planners.cache.CODE_VERSION``) and so do the
comparison's drawn figures (``pushenv.evaluation.figures.memo_png``, versioned by the drawing
code's own source).

- **Key**: the SHA-256 (hex) of the JSON of ``{"code": version, **description}`` (numpy arrays
  and scalars as their values).
- **File**: ``<folder>/<name>-<first 16 hex digits of the key>.npz``, written atomically and
  checksummed by ``pushenv.io.save_arrays``. The file stores the full key and the description;
  a read checks the stored key, so a file under the expected name that holds another key (or
  none) is a miss and is rebuilt, never trusted by its name. A file that fails its checksum
  (``CorruptFileError``), cannot be read, or lacks one of the ``required`` arrays is rebuilt
  and overwritten too.
- **Folder** (``cache_folder``): the ``directory`` argument if given, else ``$PUSHENV_CACHE`` if
  set, else the user cache folder of ``platformdirs`` (``$XDG_CACHE_HOME/pushenv``, by default
  ``~/.cache/pushenv`` on Linux).
- **Bad locations**: where the folder cannot be created or written (a file in its place, no
  permission), the arrays are built in memory and a ``CacheWarning`` names the path and the
  reason; nothing raises.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import warnings
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path, PurePath
from typing import Any

import numpy as np
import platformdirs

from pushenv.io import CorruptFileError, load_arrays, save_arrays

__all__ = ["CacheWarning", "cache_dir", "cache_folder", "cache_key", "cache_path", "cached_arrays", "content_digest"]

APP_NAME = "pushenv"
KEY_ARRAY = "cache_key"  # the stored full key
DESCRIPTION_ARRAY = "cache_description"  # the stored JSON description (for people reading a file)


class CacheWarning(UserWarning):
    """The cache folder is unusable: the arrays were built in memory only."""


def cache_folder(directory: str | os.PathLike[str] | None = None) -> Path:
    """The folder of the cache: ``directory``, else ``$PUSHENV_CACHE``, else the user cache
    folder (``platformdirs.user_cache_dir("pushenv")``: ``$XDG_CACHE_HOME/pushenv`` on Linux)."""
    if directory is not None:
        if not isinstance(directory, (str, os.PathLike)):
            raise TypeError(f"cache_dir must be a path (str or os.PathLike), got {type(directory).__name__}")
        if not os.fspath(directory).strip():
            raise ValueError("cache_dir must name a folder, got an empty path (it would be the current folder)")
        return Path(directory)
    env = os.environ.get("PUSHENV_CACHE")
    return Path(env) if env else Path(platformdirs.user_cache_dir(APP_NAME, appauthor=False))


def cache_dir() -> Path:
    """The default cache folder (``cache_folder()`` without a ``directory``)."""
    return cache_folder()


def _canonical(description: dict[str, Any], version: str) -> str:
    return json.dumps({"code": version, **description}, sort_keys=True, default=_jsonable)


def cache_key(description: dict[str, Any], version: str) -> str:
    """SHA-256 (hex) of a JSON description plus the code version."""
    return hashlib.sha256(_canonical(description, version).encode()).hexdigest()


def content_digest(obj: Any) -> str:
    """SHA-256 (hex) of a value's content: arrays by dtype, shape and bytes; mappings by sorted
    key; sequences in order; dataclasses by their fields; paths by name; str, bytes, numbers, bool and None by
    value (with their type). For keys of entries made from large arrays (a figure's data)."""
    h = hashlib.sha256()
    _feed(h, obj)
    return h.hexdigest()


def _feed(h: Any, obj: Any) -> None:
    if isinstance(obj, np.ndarray):
        data = np.ascontiguousarray(obj)
        if data.dtype.hasobject:
            h.update(b"objects")
            _feed(h, data.tolist())
            return
        h.update(f"array {data.dtype.str} {data.shape}".encode())
        h.update(data.tobytes())
    elif isinstance(obj, Mapping):
        h.update(f"map {len(obj)}".encode())
        for key in sorted(obj, key=repr):
            _feed(h, key)
            _feed(h, obj[key])
    elif isinstance(obj, (list, tuple)):
        h.update(f"seq {len(obj)}".encode())
        for item in obj:
            _feed(h, item)
    elif dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        h.update(f"dataclass {type(obj).__qualname__}".encode())
        _feed(h, {f.name: getattr(obj, f.name) for f in dataclasses.fields(obj)})
    elif isinstance(obj, PurePath):
        _feed(h, f"path {obj}")
    elif isinstance(obj, bytes):
        h.update(f"bytes {len(obj)} ".encode() + obj)
    elif isinstance(obj, str):
        text = obj.encode()
        h.update(f"str {len(text)} ".encode() + text)
    elif obj is None or isinstance(obj, (bool, int, float, np.generic)):
        h.update(f"{type(obj).__name__} {obj!r};".encode())
    else:
        raise TypeError(f"content_digest: cannot digest {type(obj).__name__}")


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (np.floating, np.integer)):
        return obj.item()
    raise TypeError(f"cannot hash {type(obj).__name__} into a cache key")


def cache_path(
    name: str, description: dict[str, Any], version: str, directory: str | os.PathLike[str] | None = None
) -> Path:
    """Where the entry of ``description`` lives: ``<folder>/<name>-<key[:16]>.npz``."""
    return _entry_path(name, cache_key(description, version), directory)


def _entry_path(name: str, key: str, directory: str | os.PathLike[str] | None) -> Path:
    return cache_folder(directory) / f"{name}-{key[:16]}.npz"


def _read(path: Path, key: str, required: Iterable[str]) -> dict[str, np.ndarray] | None:
    """The arrays stored at ``path`` if it holds ``key`` and every required array, else None."""
    if not path.is_file():
        return None
    try:
        arrays = load_arrays(path)
    except (CorruptFileError, OSError, ValueError, KeyError):
        return None  # rebuilt and overwritten by the caller
    stored = arrays.pop(KEY_ARRAY, None)
    arrays.pop(DESCRIPTION_ARRAY, None)
    if stored is None or str(stored) != key or any(name not in arrays for name in required):
        return None
    return arrays


def _unusable(folder: Path) -> str | None:
    """Why ``folder`` cannot hold cache files (None if it can)."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        return "a file is in the way (not a folder)"
    except OSError as exc:
        return exc.strerror or type(exc).__name__
    if not folder.is_dir():
        return "not a folder"
    if not os.access(folder, os.W_OK | os.X_OK):
        return "not writable"
    return None


def _warn(path: Path, reason: str) -> None:
    warnings.warn(
        f"pushenv cache: cannot use {path} ({reason}); built in memory and not saved "
        "(pass cache_dir=..., or set PUSHENV_CACHE or XDG_CACHE_HOME to a writable folder)",
        CacheWarning,
        stacklevel=4,
    )


def cached_arrays(
    name: str,
    description: dict[str, Any],
    build: Callable[[], dict[str, np.ndarray]],
    directory: str | os.PathLike[str] | None = None,
    required: Iterable[str] = (),
    *,
    version: str,
    compress: bool = False,
) -> tuple[dict[str, np.ndarray], bool]:
    """Load the arrays stored for ``description`` (under code ``version``), or ``build()`` them
    and store them (deflated if ``compress``: either kind of file is read).

    Returns (arrays, hit). A missing, corrupt or foreign file (another key, no key, a required
    array missing) is rebuilt and overwritten; an unusable folder gives a ``CacheWarning`` and
    the arrays built in memory.
    """
    key = cache_key(description, version)
    path = _entry_path(name, key, directory)
    required = tuple(required)
    arrays = _read(path, key, required)
    if arrays is not None:
        return arrays, True
    reason = _unusable(path.parent)
    arrays = build()
    if reason is not None:
        _warn(path.parent, reason)
        return arrays, False
    stored = {**arrays, KEY_ARRAY: np.array(key), DESCRIPTION_ARRAY: np.array(_canonical(description, version))}
    try:
        save_arrays(path, stored, compress=compress)
    except OSError as exc:
        _warn(path, exc.strerror or type(exc).__name__)
    return arrays, False
