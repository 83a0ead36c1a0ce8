"""Solved tables cached on disk: every table the planners build goes through ``pushenv.cache``.

Every entry (the DP tables of ``pushenv_planners.planner`` and ``pushenv_planners.workspace``, the
re-push tables of ``pushenv_planners.repush.tables``) goes through
``cached_arrays(name, description, build, directory)``, which is ``pushenv.cache.cached_arrays``
under this module's ``CODE_VERSION`` (bump it whenever the model or a solver changes): the key is
the SHA-256 of the description (problem, grid, physics constants, costs, motions, scheme,
tolerance, ...) and the code version; files are ``<folder>/<name>-<key[:16]>.npz``, atomic and
checksummed, the full key checked on read, a corrupt or foreign file rebuilt; the folder is
``directory`` (a planner's ``cache_dir``) if given, else ``$PUSHENV_CACHE``, else the user cache
folder; an unusable folder gives a ``CacheWarning`` and the table built in memory. ``pushenv.cache`` says each in full.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

import numpy as np

from pushenv import cache as _cache
from pushenv.cache import CacheWarning, cache_dir, cache_folder

__all__ = [
    "CODE_VERSION",
    "CacheWarning",
    "cache_dir",
    "cache_folder",
    "cache_key",
    "cache_path",
    "cached_arrays",
]

CODE_VERSION = "planners-5"  # bump when the MDP model, the schemes or the solver change


def cache_key(description: dict[str, Any]) -> str:
    """SHA-256 (hex) of a JSON description plus the planners' code version."""
    return _cache.cache_key(description, CODE_VERSION)


def cache_path(name: str, description: dict[str, Any], directory: str | os.PathLike[str] | None = None) -> Path:
    """Where the entry of ``description`` lives: ``<folder>/<name>-<key[:16]>.npz``."""
    return _cache.cache_path(name, description, CODE_VERSION, directory)


def cached_arrays(
    name: str,
    description: dict[str, Any],
    build: Callable[[], dict[str, np.ndarray]],
    directory: str | os.PathLike[str] | None = None,
    required: Iterable[str] = (),
    compress: bool = False,
) -> tuple[dict[str, np.ndarray], bool]:
    """``pushenv.cache.cached_arrays`` under the planners' ``CODE_VERSION``: (arrays, hit)."""
    return _cache.cached_arrays(name, description, build, directory, required, version=CODE_VERSION, compress=compress)
