"""What the commands share: argparse types that check a flag before any work, and the runner.

Every bad flag is an argparse error naming it (exit code 2, usage on stderr); an output that
cannot be written is found here, before the first episode, not after the last.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from pushenv.evaluation.runner import default_workers


def positive_int(text: str) -> int:
    """An integer >= 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1, got {value}")
    return value


def _writable_parent(path: Path) -> None:
    """ArgumentTypeError unless ``path`` could be created: its nearest existing ancestor is a
    writable folder."""
    ancestor = path.absolute().parent
    while not ancestor.exists():
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise argparse.ArgumentTypeError(f"{path}: {ancestor} is not a directory")
    if not os.access(ancestor, os.W_OK | os.X_OK):
        raise argparse.ArgumentTypeError(f"{path}: {ancestor} is not writable")


def output_dir(text: str) -> Path:
    """A folder that exists and is writable, or can be made."""
    if not text.strip():
        raise argparse.ArgumentTypeError("must name a folder, got an empty string")
    path = Path(text)
    if path.exists():
        if not path.is_dir():
            raise argparse.ArgumentTypeError(f"{path} exists and is not a directory")
        if not os.access(path, os.W_OK | os.X_OK):
            raise argparse.ArgumentTypeError(f"{path} is not writable")
        return path
    _writable_parent(path)
    return path


def output_file(text: str) -> Path:
    """A file path that can be written (a folder of that name is refused)."""
    if not text.strip():
        raise argparse.ArgumentTypeError("must name a file, got an empty string")
    path = Path(text)
    if path.is_dir():
        raise argparse.ArgumentTypeError(f"{path} is a directory")
    if path.exists() and not os.access(path, os.W_OK):
        raise argparse.ArgumentTypeError(f"{path} is not writable")
    _writable_parent(path)
    return path


def add_run_options(parser: argparse.ArgumentParser) -> None:
    """``--workers`` and ``--no-progress`` (the output directory is each command's own)."""
    parser.add_argument(
        "--workers", type=positive_int, default=None, help=f"worker processes (default: the cores, {default_workers()})"
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bars, the planners' builds included")


def check_run_options(args: argparse.Namespace) -> None:
    """ValueError for an ``--out`` that became unusable since parsing, before any work."""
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
