"""What the commands share: argparse types that check a flag before any work, and the runner.

Every bad flag is an argparse error naming it (exit code 2, usage on stderr); an output that
cannot be written is found here, before the first episode, not after the last.
"""

from __future__ import annotations

import argparse
import errno
import functools
import math
import os
import select
import sys
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, TypeVar

from pushenv.evaluation.protocols import DEFAULT_EPISODES, MAX_EPISODES, SEEDED, Protocol, get_protocol
from pushenv.evaluation.runner import WorkerDied, default_workers

from .backends import add_backend_options
from .launch import working_folder_first


def _int_at_least(text: str, low: int) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer >= {low}, got {text!r}") from None
    if value < low:
        raise argparse.ArgumentTypeError(f"must be an integer >= {low}, got {value}")
    return value


def positive_int(text: str) -> int:
    """An integer >= 1."""
    return _int_at_least(text, 1)


def episode_count(text: str) -> int:
    """A number of episodes for a seeded protocol: an integer from 1 to ``MAX_EPISODES``."""
    value = _int_at_least(text, 1)
    if value > MAX_EPISODES:
        raise argparse.ArgumentTypeError(f"must be at most {MAX_EPISODES} (the seeds of random would reach noisy's)")
    return value


def add_episodes_option(parser: argparse.ArgumentParser) -> None:
    """``--episodes N``: the size of the seeded protocols (``sized_protocol``)."""
    parser.add_argument(
        "--episodes",
        type=episode_count,
        default=None,
        metavar="N",
        help=f"episodes of each seeded protocol ({', '.join(SEEDED)}; seeds following on, so the first "
        f"{DEFAULT_EPISODES} are the default ones; at most {MAX_EPISODES}); the other protocols keep theirs",
    )


def sized_protocol(name: str, episodes: int | None) -> Protocol:
    """The protocol ``name``, with ``episodes`` episodes if it is a seeded one (``--episodes``)."""
    return get_protocol(name, episodes if name in SEEDED else None)


MAX_WORKERS = 4096  # tasks at once, even on a Ray cluster: a protocol of 10 000 episodes has at most 40 chunks a policy
MAX_LOCAL_WORKERS_PER_CORE = 4  # worker processes on this machine (each imports torch: about 0.3 GB), per core


def worker_count(text: str) -> int:
    """``--workers``: an integer from 1 to ``MAX_WORKERS``."""
    value = _int_at_least(text, 1)
    if value > MAX_WORKERS:
        raise argparse.ArgumentTypeError(f"must be at most {MAX_WORKERS}, got {value}")
    return value


def check_local_workers(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """Exit through ``parser.error`` if ``--workers`` asks for more processes on this machine than
    ``MAX_LOCAL_WORKERS_PER_CORE`` per core (they would start, each importing the project, and
    wait for the cores); with ``--ray``/``--ray-address`` the cluster's CPUs decide."""
    workers = getattr(args, "workers", None)
    if workers is None or getattr(args, "ray", False) or getattr(args, "ray_address", None):
        return
    cores = os.cpu_count() or 1
    if workers > MAX_LOCAL_WORKERS_PER_CORE * cores:
        parser.error(
            f"argument --workers: {workers} processes on a machine of {cores} cores is more than "
            f"{MAX_LOCAL_WORKERS_PER_CORE} per core; use at most {MAX_LOCAL_WORKERS_PER_CORE * cores}, or --ray"
        )


def nonnegative_int(text: str) -> int:
    """An integer >= 0 (a seed, or a count where 0 skips)."""
    return _int_at_least(text, 0)


MAX_SEED = 2**32 - 1  # what a training accepts (SB3 seeds numpy's global generator: 0 .. 2**32 - 1)


def seed_int(text: str) -> int:
    """A training seed: an integer from 0 to ``MAX_SEED``."""
    value = _int_at_least(text, 0)
    if value > MAX_SEED:
        raise argparse.ArgumentTypeError(f"must be at most {MAX_SEED} (SB3 seeds numpy with it), got {value}")
    return value


def positive_float(text: str) -> float:
    """A finite number > 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number > 0, got {text!r}") from None
    if not math.isfinite(value) or value <= 0:
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {value}")
    return value


def _writable_folder(folder: Path, what: Path) -> None:
    """ArgumentTypeError naming ``what`` unless a probe file can be written in ``folder`` or, if
    it does not exist yet, in its nearest existing ancestor (a file in the way, a read-only or
    system path, no permission). Nothing is left behind."""
    probe = folder.absolute()
    while not probe.exists():
        probe = probe.parent
    if not probe.is_dir():
        raise argparse.ArgumentTypeError(f"{what}: {probe} is not a directory")
    try:
        with tempfile.TemporaryFile(dir=probe):
            pass
    except OSError as exc:
        raise argparse.ArgumentTypeError(f"{what}: cannot write there ({exc.strerror or exc})") from None


def output_dir(text: str) -> Path:
    """A folder that is writable, or can be made."""
    if not text.strip():
        raise argparse.ArgumentTypeError("must name a folder, got an empty string")
    path = Path(text)
    if path.exists() and not path.is_dir():
        raise argparse.ArgumentTypeError(f"{path} exists and is not a directory")
    _writable_folder(path, path)
    return path


def input_dir(text: str) -> Path:
    """A folder that exists (to read from)."""
    if not text.strip():
        raise argparse.ArgumentTypeError("must name a folder, got an empty string")
    path = Path(text)
    if not path.is_dir():
        raise argparse.ArgumentTypeError(f"{path} is not a directory" if path.exists() else f"{path} does not exist")
    return path


def input_file(text: str) -> Path:
    """A file that exists (to read from)."""
    if not text.strip():
        raise argparse.ArgumentTypeError("must name a file, got an empty string")
    path = Path(text)
    if not path.is_file():
        raise argparse.ArgumentTypeError(f"{path} is a directory" if path.is_dir() else f"{path} does not exist")
    return path


def output_file(text: str) -> Path:
    """A file path that can be written (a folder is refused)."""
    if not text.strip():
        raise argparse.ArgumentTypeError("must name a file, got an empty string")
    path = Path(text)
    if path.is_dir():
        raise argparse.ArgumentTypeError(f"{path} is a directory")
    _writable_folder(path.absolute().parent, path)
    return path


def figure_file(text: str) -> Path:
    """A figure's file path (``output_file``) whose suffix names a format matplotlib writes
    (``FigureCanvasBase.get_supported_filetypes``: png, pdf, svg, eps, ...), so that a run is not
    lost to a name found bad only at the end."""
    from matplotlib.backend_bases import FigureCanvasBase

    path = output_file(text)
    formats = sorted(FigureCanvasBase.get_supported_filetypes())
    if path.suffix.lower().lstrip(".") not in formats:
        raise argparse.ArgumentTypeError(
            f"{path}: a figure file must end in a format matplotlib writes: {', '.join('.' + f for f in formats)}"
        )
    return path


def add_run_options(parser: argparse.ArgumentParser) -> None:
    """``--workers``, ``--ray``, ``--ray-address`` and ``--no-progress`` (the output directory is
    each command's own; ``scripts.backends.open_backend`` turns the first three into a backend)."""
    parser.add_argument(
        "--workers",
        type=worker_count,
        default=None,
        help=f"tasks at once: worker processes, or Ray CPUs (default: the cores, {default_workers()})",
    )
    add_backend_options(parser)
    parser.add_argument("--no-progress", action="store_true", help="no progress bars, the planners' builds included")


def check_run_options(args: argparse.Namespace) -> None:
    """ValueError for an ``--out`` that became unusable since parsing, before any work."""
    if args.out.exists() and not args.out.is_dir():
        raise ValueError(f"--out {args.out} exists and is not a directory")


INTERRUPTED = 130  # what a shell reports for a command ended by SIGINT (Ctrl-C)
M = TypeVar("M", bound=Callable[..., Any])


def report_interrupt(kept: str) -> int:
    """One line on stderr saying what an interrupted command kept; ``INTERRUPTED``."""
    print(f"\ninterrupted: {kept}", file=sys.stderr)
    return INTERRUPTED


def interruptible(kept: str) -> Callable[[M], M]:
    """A command's ``main`` that ends on Ctrl-C (KeyboardInterrupt) with exit code 130 and one
    line saying what was kept (``kept``), instead of a traceback; quietly on a closed stdout
    pipe (``closed_pipe``); with one line and exit code 1 on a full disk (``no_room``). Every file
    a command writes is whole (``pushenv.io``), so what was kept is what is on disk. Bad input
    (ValueError) is left to the command, which parses its own flags."""

    def wrap(main: M) -> M:
        @functools.wraps(main)
        def wrapped(*args: Any, **kwargs: Any) -> Any:
            return exit_code(lambda: main(*args, **kwargs), kept, bad_input=())

        return wrapped  # type: ignore[return-value]

    return wrap


RESULTS_KEPT = (
    "the files --out's manifest.json lists are whole, its status says interrupted; "
    "the same command again writes the whole set"
)


def run_main(
    parser: argparse.ArgumentParser,
    run: Callable[[argparse.Namespace], Any],
    argv: Sequence[str] | None,
    kept: str = RESULTS_KEPT,
) -> int:
    """Parse ``argv`` and run; bad input (ValueError) is one line on stderr and exit code 2;
    Ctrl-C is one line saying what was ``kept`` and exit code 130; a worker process that died is
    one line and exit code 1; a closed stdout pipe ends the
    command quietly (``closed_pipe``).

    The working folder goes first on ``sys.path``, as ``python -m`` puts it, so that a policy
    given as ``module:attr`` may live there (a console command's own path does not hold it); worker
    processes inherit the path."""
    args = parser.parse_args(argv)
    check_local_workers(parser, args)
    working_folder_first()

    def call() -> int:
        run(args)
        return 0

    return exit_code(call, kept)


def exit_code(call: Callable[[], int], kept: str | None, bad_input: tuple[type[Exception], ...] = (ValueError,)) -> int:
    """``call()``'s exit code, or that of the way it ended early: bad input (``bad_input``) one
    line and 2; Ctrl-C 130 with one line saying what was ``kept`` (None: the command said it
    itself); a worker process that died one line and 1; a closed stdout pipe quietly
    (``closed_pipe``); a full disk or an unwritable stdout one line and 1 (``no_room``)."""
    try:
        code = call()
        sys.stdout.flush()  # here, so that a closed pipe is met below, not at the interpreter's exit
        return code
    except bad_input as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return INTERRUPTED if kept is None else report_interrupt(kept)
    except BrokenPipeError as exc:
        return closed_pipe(exc)
    except WorkerDied as exc:  # a worker process killed (the out-of-memory killer) or exited
        print(f"error: {exc}", file=sys.stderr)
        return 1
    except OSError as exc:
        if exc.errno not in NO_ROOM:
            raise
        return no_room(exc)


NO_ROOM = frozenset({errno.ENOSPC, errno.EDQUOT})  # no space left on the device; the disk quota exceeded


def no_room(exc: OSError) -> int:
    """A write found no room: a full disk, or stdout sent to one (``> /dev/full``). One line, exit
    code 1; a file being written is left as it was (``pushenv.io`` writes a temporary first and
    removes it). What stdout still buffers is written out if it can be (a results file found the
    disk full: the tables printed before are kept), else dropped, so that the interpreter's exit
    raises nothing more."""
    print(f"error: {exc}", file=sys.stderr)
    try:
        sys.stdout.flush()
    except OSError:
        discard_stdout()
    return 1


BROKEN_PIPE = 141  # what a shell reports for a process ended by SIGPIPE (128 + 13)


def stdout_closed() -> bool:
    """Whether stdout is a pipe whose reader has gone (``poll`` reports an error on its end)."""
    try:
        poller = select.poll()
        poller.register(sys.stdout.fileno(), select.POLLERR)
        return bool(poller.poll(0))
    except (OSError, ValueError, AttributeError):  # no file descriptor (a test's capture), no poll
        return False


def closed_pipe(exc: BrokenPipeError) -> int:
    """The reader of stdout went away (``pushenv-compare --list-policies | head``): stop quietly,
    as a command-line tool does, with ``BROKEN_PIPE``; what is still buffered goes to the null
    device (Python's own advice), so that the interpreter's last flush raises nothing. Another
    broken pipe (a policy's own) is an error: one line, exit code 1."""
    if not stdout_closed():
        print(f"error: {exc}", file=sys.stderr)
        return 1
    discard_stdout()
    return BROKEN_PIPE


def discard_stdout() -> None:
    """Point stdout at the null device, so that what it still buffers goes nowhere."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError, AttributeError):  # no file descriptor (a test's capture)
        pass
