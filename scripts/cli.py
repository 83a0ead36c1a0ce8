"""What the evaluation commands (``scripts.compare``, ``scripts.threshold_sweep``) share."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence
from typing import Any

from pushenv.evaluation.runner import default_workers


def add_run_options(parser: argparse.ArgumentParser) -> None:
    """``--workers`` and ``--no-progress`` (the output directory is each command's own)."""
    parser.add_argument(
        "--workers", type=int, default=None, help=f"worker processes (default: the cores, {default_workers()})"
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")


def check_run_options(args: argparse.Namespace) -> None:
    """ValueError for ``--workers`` below 1 or an ``--out`` that is a file, before any work."""
    if args.workers is not None and args.workers < 1:
        raise ValueError(f"--workers must be >= 1, got {args.workers}")
    if args.out.exists() and not args.out.is_dir():
        raise ValueError(f"--out {args.out} exists and is not a directory")


def run_main(
    parser: argparse.ArgumentParser, run: Callable[[argparse.Namespace], Any], argv: Sequence[str] | None
) -> int:
    """Parse ``argv`` and run; bad input (ValueError) is one line on stderr and exit code 2."""
    args = parser.parse_args(argv)
    try:
        run(args)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0
