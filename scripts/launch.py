"""``pushenv-compare``'s entry point: the worker server starts before the comparison's imports.

A local comparison runs its chunks in worker processes forked from multiprocessing's forkserver
(``pushenv.evaluation.runner.LocalPool``). Left to itself, the server starts with the pool,
after this process has imported the comparison's code (about 2.5 s on the 2-core machine), and
then imports that code again before the first worker can fork: the two imports one after the
other, with a core idle. Started first, with the comparison's module as its preload, the server
imports it on the other core while this process does, and every worker forks with it loaded.
With ``--workers 1`` or ``--ray`` the server is not used (its import ran on a core the command
leaves idle at start).
"""

from __future__ import annotations

import multiprocessing
import multiprocessing.forkserver
import os
import sys
from collections.abc import Sequence

WORKER_PRELOAD = ("pushenv_scripts.compare",)  # imports everything a comparison's worker runs


def working_folder_first() -> None:
    """The working folder first on ``sys.path``, as ``python -m`` puts it, so that a policy given
    as ``module:attr`` may live there; worker processes (and the forkserver) inherit the path."""
    if os.getcwd() not in sys.path:
        sys.path.insert(0, os.getcwd())


def start_worker_server() -> None:
    """Start the forkserver now (if the platform has one), preloading ``WORKER_PRELOAD``; the pool
    started later forks its workers from it."""
    if "forkserver" not in multiprocessing.get_all_start_methods():
        return
    working_folder_first()  # the server keeps the path it starts with
    multiprocessing.set_forkserver_preload(list(WORKER_PRELOAD))
    multiprocessing.forkserver.ensure_running()


def compare(argv: Sequence[str] | None = None) -> int:
    """``pushenv-compare``: ``pushenv_scripts.compare.main(argv)`` once the worker server is starting."""
    start_worker_server()
    from pushenv_scripts.compare import main

    return main(argv)
