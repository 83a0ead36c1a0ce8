"""Run protocols for policies: one code path for every policy, episodes in parallel.

Every policy, planner or SB3 model, is driven the same way: batched
``predict(observation, state, episode_start, deterministic=True)`` on the env's raw
observations, exactly as ``stable_baselines3.common.evaluation.evaluate_policy`` drives it.
Episodes run in lockstep in fixed chunks of ``CHUNK`` (one env per episode, one batched
``predict`` per step for the chunk), so a planner's vectorized ``predict`` is called once per
step for many episodes. Chunks are fixed by episode index and each episode is reset with its
own seed, so results do not depend on the number of workers or on scheduling.

Chunks run in worker processes (``multiprocessing`` with the forkserver context where it
exists, spawn otherwise); each worker builds a policy once from its picklable ``PolicyRequest``
with the caller's builder (``pushenv.evaluation.policies.PolicyBuilder``: the built-in
baselines by default, every name of the project with ``scripts.policies.build_policy``).
"""

from __future__ import annotations

import math
import multiprocessing as mp
import os
import time
import typing
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any, TypeVar

import gymnasium as gym
import numpy as np
from tqdm import tqdm

import pushenv
from pushenv.evaluation.policies import Policy, PolicyBuilder, PolicyRequest, RegistryBuilder
from pushenv.evaluation.protocols import Episode, Protocol
from pushenv.motions import STEP_LENGTH
from pushenv.physics import PhysicsParams
from pushenv.scenarios import NoiseConfig

__all__ = [
    "CHUNK",
    "Backend",
    "EpisodeResult",
    "LocalPool",
    "default_workers",
    "one_thread_per_worker",
    "episode_tasks",
    "evaluate",
    "run_episodes",
    "straight_line_bound",
]

T = TypeVar("T")
R = TypeVar("R")

DEFAULT_BUILDER = RegistryBuilder()  # every id of pushenv.policies
CHUNK = 25  # episodes per task, fixed so that results never depend on the worker count


@dataclass
class EpisodeResult:
    """Outcome of one episode of one policy."""

    policy: str
    index: int  # position in the protocol
    seed: int
    label: str
    success: bool  # info["is_success"] at the end
    failure: bool  # terminated without success (robot or object left the workspace)
    truncated: bool  # hit the step limit
    steps: int
    n_repush: int  # info["n_repush"] at the end: times the robot left push contact
    episode_return: float
    bound: int  # straight-line bound: ceil(object-to-goal-square distance / 10 mm) [steps]
    trajectory: dict[str, list[Any]] | None = field(default=None, repr=False)

    def as_dict(self) -> dict[str, Any]:
        d = {k: getattr(self, k) for k in self.__dataclass_fields__ if k != "trajectory"}
        if self.trajectory is not None:
            d["trajectory"] = self.trajectory
        return d


def straight_line_bound(obj: tuple[float, float], goal: tuple[float, float], params: PhysicsParams) -> int:
    """Fewest steps that could bring the object into the goal square [steps].

    A step moves the robot centre 10 mm and the pushed object at most as far, so the object
    needs at least (its distance to the goal square) / 10 mm steps, rounded up.
    """
    half = 0.5 * params.goal_size
    dx = max(abs(obj[0] - goal[0]) - half, 0.0)
    dy = max(abs(obj[1] - goal[1]) - half, 0.0)
    return math.ceil(math.sqrt(dx * dx + dy * dy) / STEP_LENGTH - 1e-9)


def _plan_modes(policy: Any, state: Any, n: int) -> list[str] | None:
    describe = getattr(policy, "describe_state", None)
    if describe is None or state is None:
        return None
    return [str(m) for m in describe(state)][:n]


def run_episodes(
    policy: Any,
    policy_label: str,
    scenario: str,
    episodes: Sequence[tuple[int, Episode]],
    record: Iterable[int] = (),
    noise: NoiseConfig | None = None,
) -> list[EpisodeResult]:
    """Run ``episodes`` (protocol index, episode) of ``scenario`` in lockstep with one policy.

    ``record``: protocol indices whose trajectories (robot, object, env mode, action and, if the
    policy has ``describe_state(state)``, its own mode per step) are kept. ``noise``: the world's
    noise (None: the scenario's).
    """
    record = set(record)
    n = len(episodes)
    noise_kwargs = {} if noise is None else asdict(noise)  # the env's wheel_slip_std, push_deflection_std
    envs = [gym.make(pushenv.ENV_ID, scenario=scenario, **noise_kwargs) for _ in range(n)]
    params: PhysicsParams = envs[0].unwrapped.params  # type: ignore[attr-defined]
    obs = np.empty((n, pushenv.observation.OBS_SIZE), dtype=np.float64)
    bounds, trajectories = [], []
    for i, (index, episode) in enumerate(episodes):
        o, info = envs[i].reset(seed=episode.seed, options=dict(episode.options) if episode.options else None)
        obs[i] = o
        bounds.append(straight_line_bound(info["object"], info["goal"], params))
        trajectories.append(_new_trajectory(info) if index in record else None)
    done = np.zeros(n, dtype=bool)
    episode_start = np.ones(n, dtype=bool)
    steps = np.zeros(n, dtype=np.int64)
    returns = np.zeros(n)
    final: list[dict[str, Any]] = [{} for _ in range(n)]
    ends = [(False, False) for _ in range(n)]
    state: Any = None
    while not done.all():
        actions, state = policy.predict(obs, state=state, episode_start=episode_start, deterministic=True)
        actions = np.asarray(actions).reshape(-1)
        if actions.shape != (n,):
            raise ValueError(f"policy {policy_label!r} returned {actions.shape} actions for {n} observations")
        modes = _plan_modes(policy, state, n) if record else None
        episode_start[:] = False
        for i in map(int, np.flatnonzero(~done)):
            o, reward, terminated, truncated, info = envs[i].step(int(actions[i]))
            obs[i] = o
            steps[i] += 1
            returns[i] += reward
            traj = trajectories[i]
            if traj is not None:
                _append(traj, info, int(actions[i]), modes[i] if modes else None)
            if terminated or truncated:
                done[i] = True
                final[i] = info
                ends[i] = (bool(terminated), bool(truncated))
    for env in envs:
        env.close()
    results = []
    for i, (index, episode) in enumerate(episodes):
        success = bool(final[i]["is_success"])
        terminated, truncated = ends[i]
        results.append(
            EpisodeResult(
                policy=policy_label,
                index=index,
                seed=episode.seed,
                label=episode.label,
                success=success,
                failure=terminated and not success,
                truncated=truncated and not terminated,
                steps=int(steps[i]),
                n_repush=int(final[i].get("n_repush", 0)),
                episode_return=float(returns[i]),
                bound=bounds[i],
                trajectory=trajectories[i],
            )
        )
    return results


def _new_trajectory(info: dict[str, Any]) -> dict[str, list[Any]]:
    return {
        "robot": [list(info["robot"])],
        "object": [list(info["object"])],
        "goal": list(info["goal"]),
        "mode": [info["mode"]],
        "action": [],
        "plan_mode": [],
    }


def _append(traj: dict[str, list[Any]], info: dict[str, Any], action: int, plan_mode: str | None) -> None:
    traj["robot"].append(list(info["robot"]))
    traj["object"].append(list(info["object"]))
    traj["mode"].append(info["mode"])
    traj["action"].append(action)
    if plan_mode is not None:
        traj["plan_mode"].append(plan_mode)


# -- parallel evaluation ------------------------------------------------------------------------

_POLICIES: dict[tuple[Any, PolicyRequest, str, NoiseConfig | None], Policy] = {}  # per process: built once


def get_policy(
    spec: PolicyRequest, scenario: str, noise: NoiseConfig | None = None, build: PolicyBuilder = DEFAULT_BUILDER
) -> Policy:
    """The policy for (spec, scenario, noise) from ``build``, built on first use in this process."""
    key = (build, spec, scenario, noise)
    if key not in _POLICIES:
        _POLICIES[key] = build(spec, scenario, noise)
    return _POLICIES[key]


Task = tuple[PolicyBuilder, PolicyRequest, str, NoiseConfig | None, tuple[tuple[int, Episode], ...], tuple[int, ...]]


def _execute(task: Task) -> tuple[PolicyRequest, list[EpisodeResult], float]:
    build, spec, scenario, noise, chunk, record = task
    start = time.perf_counter()
    results = run_episodes(get_policy(spec, scenario, noise, build), spec.label, scenario, chunk, record, noise)
    return spec, results, time.perf_counter() - start


def one_thread_per_worker() -> None:
    """One thread per worker for numpy/torch: the workers already fill the cores (any backend's)."""
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:
        pass


def default_workers() -> int:
    """The machine's cores (as many as this process may use)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def _context() -> Any:
    methods = mp.get_all_start_methods()
    return mp.get_context("forkserver" if "forkserver" in methods else "spawn")


class Backend(typing.Protocol):
    """Where tasks run: ``map_unordered(fn, tasks)`` yields ``fn(task)`` for each task, in any order.

    ``fn`` and the tasks pickle; results do not depend on the backend or on its worker count,
    since every task is fixed by its episodes' indices and seeds.
    """

    @property
    def workers(self) -> int:
        """How many tasks run at once."""
        ...

    def map_unordered(self, fn: Callable[[T], R], tasks: Sequence[T]) -> Iterator[R]: ...


@dataclass(frozen=True)
class LocalPool:
    """The default backend: ``workers`` processes of this machine (1: in this process)."""

    workers: int

    def __post_init__(self) -> None:
        if not isinstance(self.workers, int) or self.workers < 1:
            raise ValueError(f"workers must be an integer >= 1, got {self.workers!r}")

    def map_unordered(self, fn: Callable[[T], R], tasks: Sequence[T]) -> Iterator[R]:
        if self.workers == 1 or len(tasks) <= 1:
            yield from map(fn, tasks)
            return
        with _context().Pool(min(self.workers, len(tasks)), initializer=one_thread_per_worker) as pool:
            yield from pool.imap_unordered(fn, tasks)


@dataclass
class PolicyRun:
    """All episodes of one policy on one protocol, in protocol order."""

    spec: PolicyRequest
    results: list[EpisodeResult]
    compute_seconds: float  # summed over the chunks (CPU time spent in workers, roughly)


def evaluate(
    protocol: Protocol,
    specs: Sequence[PolicyRequest],
    workers: int | None = None,
    record: Iterable[int] = (),
    progress: bool = True,
    build: PolicyBuilder = DEFAULT_BUILDER,
    backend: Backend | None = None,
) -> dict[str, PolicyRun]:
    """Run every policy on every episode of ``protocol``; results keyed by policy label.

    ``build(spec, scenario, noise)`` makes each policy (module-level, so that it pickles).
    ``backend`` runs the chunks (default: ``LocalPool(workers)``, ``workers`` defaulting to the
    machine's cores). ``record``: protocol indices whose trajectories are kept. Each policy is
    built once here first, so that bad arguments fail before any episode runs and the planners'
    caches are warm.
    """
    if backend is None:
        backend = LocalPool(default_workers() if workers is None else workers)
    record = tuple(sorted(set(record)))
    if isinstance(build, RegistryBuilder):  # workers get the specs resolved here (run-time registrations too)
        build = build.resolving(specs)
    for spec in specs:
        get_policy(spec, protocol.scenario, protocol.noise, build)
    tasks = episode_tasks(protocol, specs, record, build)
    collected: dict[PolicyRequest, list[EpisodeResult]] = {spec: [] for spec in specs}
    seconds: dict[PolicyRequest, float] = {spec: 0.0 for spec in specs}
    bar = tqdm(
        total=len(protocol.episodes) * len(specs), unit="episode", desc=protocol.name, disable=not progress, leave=False
    )
    try:
        for spec, results, sec in backend.map_unordered(_execute, tasks):
            collected[spec].extend(results)
            seconds[spec] += sec
            bar.update(len(results))
    finally:
        bar.close()
    return {
        spec.label: PolicyRun(spec, sorted(collected[spec], key=lambda r: r.index), seconds[spec]) for spec in specs
    }


def episode_tasks(
    protocol: Protocol, specs: Sequence[PolicyRequest], record: Sequence[int], build: PolicyBuilder
) -> list[Task]:
    """The protocol's work as tasks of ``CHUNK`` episodes per policy, fixed by episode index."""
    indexed = list(enumerate(protocol.episodes))
    tasks: list[Task] = []
    for spec in specs:
        for k in range(0, len(indexed), CHUNK):
            chunk = tuple(indexed[k : k + CHUNK])
            recorded = tuple(i for i in record if k <= i < k + CHUNK)
            tasks.append((build, spec, protocol.scenario, protocol.noise, chunk, recorded))
    return tasks
