"""Where the long jobs run: this machine's process pool (default) or Ray.

Every command that runs many tasks (``scripts.compare``, ``scripts.threshold_sweep``,
``scripts.sweep``) takes ``--workers N``, ``--ray`` and ``--ray-address ADDRESS`` and opens its
backend with ``open_backend(args)``:

- default: ``LocalPool(N)``, ``N`` processes of this machine (the cores if not given);
- ``--ray``: a local Ray instance with ``N`` CPUs (the cores if not given), or the cluster at
  ``RAY_ADDRESS`` if that is set;
- ``--ray-address host:port`` (implies ``--ray``): an existing cluster; at most ``N`` tasks run
  at once if ``--workers`` is given, else one per CPU of the cluster.

Both backends run the same picklable tasks with the same seeds, so the numbers are the same
bit for bit. Ray is optional (``pip install "pushenv[ray]"``); ``--ray`` without it, or an
address that does not answer, is an argparse error before any work.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import socket
from collections.abc import Callable, Iterator, Sequence
from typing import Any, TypeVar

from pushenv.evaluation.runner import Backend, LocalPool, default_workers, one_thread_per_worker, worker_died

__all__ = [
    "RAY_EXTRA",
    "RayBackend",
    "add_backend_options",
    "check_ray_address",
    "open_backend",
    "ray_installed",
]

T = TypeVar("T")
R = TypeVar("R")

RAY_EXTRA = 'pip install "pushenv[ray]"'  # what brings Ray (ray[tune])
CONNECT_TIMEOUT = 3.0  # [s] to reach a cluster's address before giving up


def ray_installed() -> bool:
    """Whether ``import ray`` works (False also when blocked by ``sys.modules['ray'] = None``)."""
    try:
        import ray  # noqa: F401
    except ImportError:
        return False
    return True


def _require_ray() -> None:
    if not ray_installed():
        raise argparse.ArgumentTypeError(f"Ray is not installed; install it with {RAY_EXTRA}")


def check_ray_address(text: str) -> str:
    """A cluster address (``host:port``, ``ray://host:port`` or ``auto``) that answers within
    ``CONNECT_TIMEOUT`` s; ArgumentTypeError otherwise (or if Ray is not installed)."""
    _require_ray()
    address = text.strip()
    if not address:
        raise argparse.ArgumentTypeError("must name a Ray cluster (host:port), got an empty string")
    if address == "auto":  # ray.init finds the running local cluster, or fails before any work
        return address
    host, sep, port = address.removeprefix("ray://").rpartition(":")
    if not sep or not host or not (port.isascii() and port.isdigit()) or not 1 <= int(port) <= 65535:
        raise argparse.ArgumentTypeError(
            f"expected host:port with a port 1..65535 (e.g. 10.0.0.1:6379) or auto, got {text[:80]!r}"
        )
    try:
        with socket.create_connection((host, int(port)), timeout=CONNECT_TIMEOUT):
            pass
    except (OSError, ValueError, UnicodeError) as exc:  # unreachable, or a host name no resolver takes
        raise argparse.ArgumentTypeError(
            f"no Ray cluster answers at {address[:80]} within {CONNECT_TIMEOUT:g} s "
            f"({getattr(exc, 'strerror', None) or exc}); "
            "start one with `ray start --head` or check the address"
        ) from None
    return address


class _RayFlag(argparse.Action):
    """``--ray``: checks at parse time that Ray is installed and that ``RAY_ADDRESS``, if set, answers."""

    def __init__(self, option_strings: Sequence[str], dest: str, **kwargs: Any) -> None:
        super().__init__(option_strings, dest, nargs=0, **kwargs)

    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace, values: Any, option: Any = None):
        try:
            _require_ray()
        except argparse.ArgumentTypeError as exc:
            raise argparse.ArgumentError(self, str(exc)) from None
        address = os.environ.get("RAY_ADDRESS")
        if address and getattr(namespace, "ray_address", None) is None:
            try:
                namespace.ray_address = check_ray_address(address)
            except argparse.ArgumentTypeError as exc:
                raise argparse.ArgumentError(self, f"RAY_ADDRESS={address!r}: {exc}") from None
        setattr(namespace, self.dest, True)


def add_backend_options(parser: argparse.ArgumentParser) -> None:
    """``--ray`` and ``--ray-address`` (``--workers`` is ``scripts.cli.add_run_options``')."""
    parser.add_argument(
        "--ray",
        action=_RayFlag,
        default=False,
        help=f"run the tasks on Ray: a local instance, or RAY_ADDRESS ({RAY_EXTRA})",
    )
    parser.add_argument(
        "--ray-address",
        type=check_ray_address,
        default=None,
        metavar="HOST:PORT",
        help="run on the existing Ray cluster at this address (implies --ray)",
    )


def _call(fn: Callable[[T], R], task: T) -> R:
    one_thread_per_worker()
    return fn(task)


class RayBackend:
    """The ``Backend`` of Ray tasks: one CPU per task, at most ``workers`` in flight.

    ``address`` None starts a local instance of ``num_cpus`` CPUs (the cores if None); a running
    Ray (``ray.is_initialized()``, e.g. a test's) is used as it is. ``close()`` shuts down only
    an instance this object started. ValueError if the cluster cannot be reached.
    """

    def __init__(self, address: str | None = None, num_cpus: int | None = None, workers: int | None = None) -> None:
        import ray

        self._started = False
        if not ray.is_initialized():
            kwargs: dict[str, Any] = {"include_dashboard": False, "log_to_driver": True}
            if address is None:
                kwargs["num_cpus"] = num_cpus or default_workers()
            try:
                ray.init(address=address, **kwargs)
            except (ConnectionError, RuntimeError) as exc:
                raise ValueError(f"cannot connect to the Ray cluster at {address!r}: {exc}") from exc
            self._started = True
        cpus = int(ray.cluster_resources().get("CPU", 1))
        self._workers = max(1, min(cpus, workers) if workers else cpus)

    @property
    def workers(self) -> int:
        """How many tasks run at once."""
        return self._workers

    def map_unordered(self, fn: Callable[[T], R], tasks: Sequence[T]) -> Iterator[R]:
        """``fn(task)`` for each task as a Ray task of one CPU, yielded as they finish."""
        import ray

        remote: Any = ray.remote(_call).options(num_cpus=1)
        fn_ref = ray.put(fn)
        queue = list(tasks)[::-1]
        pending: list[Any] = []
        finished = 0
        try:
            while queue or pending:
                while queue and len(pending) < self._workers:
                    pending.append(remote.remote(fn_ref, queue.pop()))
                done, pending = ray.wait(pending, num_returns=1)
                try:
                    result = ray.get(done[0])
                except (ray.exceptions.WorkerCrashedError, ray.exceptions.OutOfMemoryError) as exc:
                    # Ray has retried the task (3 times by default): as the local pool's, one line
                    what = getattr(fn, "__qualname__", repr(fn))
                    raise worker_died(f"on Ray: {type(exc).__name__}", what, finished, len(tasks)) from None
                finished += 1
                yield result
        finally:
            for ref in pending:  # an error or a closed generator: nothing keeps running for us
                ray.cancel(ref, force=True)

    def close(self) -> None:
        """Shut down the Ray instance if this backend started it."""
        if self._started:
            import ray

            ray.shutdown()
            self._started = False


@contextlib.contextmanager
def open_backend(args: argparse.Namespace) -> Iterator[Backend]:
    """The backend the flags ask for (see the module docstring), closed at the end."""
    if not (args.ray or args.ray_address):
        with LocalPool(args.workers or default_workers()) as pool:
            yield pool
        return
    backend = RayBackend(args.ray_address, num_cpus=args.workers, workers=args.workers)
    try:
        yield backend
    finally:
        backend.close()
