"""Solved tables cached on disk, keyed by a hash of everything that shapes them.

The key hashes the problem's description (grid, frame, goal, physics constants, costs), the
motions table, the scheme and interpolation, the solver tolerance and ``CODE_VERSION`` (bump it
whenever the model or the solver changes). Files go through ``pushenv.io.save_arrays`` (atomic,
checksummed); a file that fails its checksum (``CorruptFileError``), cannot be read, or stores
another key is rebuilt and overwritten, never used.

Directory: ``$PUSHENV_CACHE`` if set, else ``~/.cache/pushenv``.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from pushenv.io import CorruptFileError, load_arrays, save_arrays

__all__ = ["CODE_VERSION", "cache_dir", "cache_key", "cached_arrays"]

CODE_VERSION = "planners-5"  # bump when the MDP model, the schemes or the solver change


def cache_dir() -> Path:
    """The cache directory: ``$PUSHENV_CACHE`` or ``~/.cache/pushenv``."""
    env = os.environ.get("PUSHENV_CACHE")
    return Path(env) if env else Path.home() / ".cache" / "pushenv"


def cache_key(description: dict[str, Any]) -> str:
    """SHA-256 (hex) of a JSON description plus the code version."""
    blob = json.dumps({"code": CODE_VERSION, **description}, sort_keys=True, default=_jsonable)
    return hashlib.sha256(blob.encode()).hexdigest()


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (np.floating, np.integer)):
        return obj.item()
    raise TypeError(f"cannot hash {type(obj).__name__} into a cache key")


def cached_arrays(
    name: str,
    description: dict[str, Any],
    build: Callable[[], dict[str, np.ndarray]],
    directory: str | os.PathLike[str] | None = None,
) -> tuple[dict[str, np.ndarray], bool]:
    """Load the arrays stored for ``description``, or ``build()`` and store them.

    Returns (arrays, hit). A missing, corrupt or stale file (another key) is rebuilt.
    """
    if directory is not None and not isinstance(directory, (str, os.PathLike)):
        raise TypeError(f"cache_dir must be a path (str or os.PathLike), got {type(directory).__name__}")
    key = cache_key(description)
    path = (cache_dir() if directory is None else Path(directory)) / f"{name}-{key[:16]}.npz"
    if path.exists():
        try:
            arrays = load_arrays(path)
            stored = arrays.pop("cache_key", None)
            if stored is not None and str(stored) == key:
                return arrays, True
        except (CorruptFileError, OSError, ValueError, KeyError):
            pass  # rebuilt below, overwriting the bad file
    arrays = build()
    save_arrays(path, {**arrays, "cache_key": np.array(key)})
    return arrays, False
