"""Run protocols for policies: one code path for every policy, the episodes of a chunk in lockstep.

Every policy, planner or SB3 model, is driven the same way: ``predict(observation, state,
episode_start, deterministic=True)`` on the env's raw observations, as
``stable_baselines3.common.evaluation.evaluate_policy`` drives it. The episodes of a chunk run
in lockstep on one native vector env (``pushenv.vector.PushVectorEnv``, one world per episode,
each reset with its own seed and options): each step calls a batched policy (``is_batched``)
once on the observations of the episodes still running, with the rows of its ``state`` that
belong to them; any other policy once per running episode, on its (10,) observation. An episode
that ends stops; its world idles until the chunk is done. Each episode's outcome is what the
same episode gives alone on ``gym.make``'s env (``run_episodes(..., lockstep=False)``), so results
depend neither on the chunks nor on the number of workers or on scheduling.

Chunks (``chunk_size`` consecutive episodes of one policy) run in worker processes
(``LocalPool``: a ``concurrent.futures.ProcessPoolExecutor`` with multiprocessing's forkserver
context where it exists, spawn otherwise, kept for the backend's life; a worker that dies stops
the call with ``WorkerDied``) or on any ``Backend``; each worker builds a policy once
from its picklable ``PolicyRequest`` with the caller's builder
(``pushenv.evaluation.policies.PolicyBuilder``: the built-in baselines by default, every name of
the project with ``scripts.policies.build_policy``).
"""

from __future__ import annotations

import math
import multiprocessing as mp
import os
import pickle
import signal
import sys
import threading
import time
import typing
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import asdict, dataclass, field, replace
from typing import Any, TypeVar

import gymnasium as gym
import numpy as np
from tqdm import tqdm

import pushenv
from pushenv.evaluation.policies import Policy, PolicyBuilder, PolicyRequest, RegistryBuilder
from pushenv.evaluation.protocols import Episode, Protocol
from pushenv.motions import STEP_LENGTH, TURN_LEFT
from pushenv.observation import OBS_SIZE
from pushenv.physics import PhysicsParams
from pushenv.scenarios import NoiseConfig, validate_options
from pushenv.vector import PushVectorEnv

__all__ = [
    "CHUNK",
    "Backend",
    "chunk_size",
    "is_batched",
    "EpisodeResult",
    "LocalPool",
    "WorkerDied",
    "worker_died",
    "default_workers",
    "one_thread_per_worker",
    "episode_tasks",
    "evaluate",
    "grouped_bundles",
    "run_episodes",
    "straight_line_bound",
]

T = TypeVar("T")
R = TypeVar("R")

DEFAULT_BUILDER = RegistryBuilder()  # every id of pushenv.policies
CHUNK = 1000  # at most this many episodes per task: one lockstep batch. Each batch ends with its longest
# episodes at a batch of a few, where a step costs a call's overhead: the fewer batches, the fewer such tails
# (the step log of 1000 episodes of 400 steps, for the figure's episode: about 22 MB)
MIN_CHUNK = 25  # fewer only for a smaller protocol
TASKS_PER_WORKER = 4  # chunks are made smaller until each worker has this many tasks (load balance)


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
    n_repush: int  # info["n_repush"] at the end: times the robot left push contact and the episode went on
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


def is_batched(policy: Any) -> bool:
    """Whether the evaluator calls ``policy`` once per step on the whole batch of observations.

    A policy is batched if its class says so (``batched = True``, as ``pushenv.policies.BasePolicy``
    does) or if it is a stable-baselines3 model or policy (``BaseAlgorithm``, ``BasePolicy``:
    SB3's ``predict`` takes a batch), checked only when SB3 is already imported, so that the
    evaluator never imports it. Any other object is called once per episode and step with that
    episode's single (10,) observation, ``episode_start`` of shape (1,) and its own ``state``.
    """
    if getattr(policy, "batched", False) is True:
        return True
    classes = tuple(
        getattr(sys.modules[module], name)
        for module, name in _SB3_BATCHED
        if module in sys.modules and hasattr(sys.modules[module], name)
    )
    return bool(classes) and isinstance(policy, classes)


_SB3_BATCHED = (
    ("stable_baselines3.common.base_class", "BaseAlgorithm"),
    ("stable_baselines3.common.policies", "BasePolicy"),
)


def _has_rows(state: Any, n: int) -> bool:
    """Whether ``state`` is None, an array with ``n`` rows, or a tuple or list of such."""
    if state is None:
        return True
    if isinstance(state, np.ndarray):
        return state.ndim >= 1 and state.shape[0] == n
    return isinstance(state, (tuple, list)) and all(_has_rows(s, n) for s in state)


def _check_state(state: Any, n: int, label: str) -> None:
    if not _has_rows(state, n):
        shape = getattr(state, "shape", None)
        raise ValueError(
            f"policy {label!r} returned a state of type {type(state).__name__} (shape {shape}) for {n} "
            "observations; the lockstep evaluator needs None, an array with one row per observation, "
            "or a tuple of such arrays"
        )


def _take_rows(state: Any, keep: np.ndarray) -> Any:
    """The rows ``keep`` of a batched policy's state (checked by ``_check_state``)."""
    if state is None:
        return None
    if isinstance(state, np.ndarray):
        return state[keep]
    return type(state)(_take_rows(s, keep) for s in state)


def _plan_modes(policy: Any, state: Any, n: int) -> list[str] | None:
    describe = getattr(policy, "describe_state", None)
    if describe is None or state is None:
        return None
    return [str(m) for m in describe(state)][:n]


def one_action(action: Any, label: str) -> int:
    """The one integer action a policy returned for one observation, of shape () or (1,) as
    ``PushEnv.step`` takes it; ValueError naming ``label`` for anything else (a float, a batch, a
    batch of a batch): every loop of the project reads actions through it."""
    a = np.asarray(action)
    if a.shape not in ((), (1,)) or a.dtype.kind not in "iu":
        raise ValueError(f"policy {label!r} returned {a!r} for one observation; expected one integer action")
    return int(a.reshape(()))


class _Driver:
    """Calls a policy on the running episodes of a batch and keeps each episode's ``state``.

    Batched: one ``predict`` on the observations of the running episodes, with the rows of the
    state that belong to them. Per row: one ``predict`` per running episode with its (10,)
    observation and its own state.
    """

    def __init__(self, policy: Any, label: str, n: int) -> None:
        self.policy, self.label = policy, label
        self.batched = is_batched(policy)
        self.rows = np.arange(n)  # the episodes the batched state's rows belong to
        self.state: Any = None
        self.states: list[Any] = [None] * n  # per row: each episode's own state
        self.describes = getattr(policy, "describe_state", None) is not None  # its own plan modes

    def act(self, obs: np.ndarray, rows: np.ndarray, episode_start: np.ndarray) -> np.ndarray:
        """Actions (len(rows),) for the episodes ``rows`` (ascending)."""
        if not self.batched:
            actions = np.empty(len(rows), dtype=np.int64)
            for k, i in enumerate(rows.tolist()):
                a, self.states[i] = self.policy.predict(
                    obs[i], state=self.states[i], episode_start=episode_start[i : i + 1], deterministic=True
                )
                actions[k] = one_action(a, self.label)
            return actions
        if len(rows) != len(self.rows):  # some episodes ended: their rows leave the state
            self.state = _take_rows(self.state, np.isin(self.rows, rows))
            self.rows = rows
        actions, self.state = self.policy.predict(
            obs[rows], state=self.state, episode_start=episode_start[rows], deterministic=True
        )
        _check_state(self.state, len(rows), self.label)
        actions = np.asarray(actions).reshape(-1)
        if actions.shape != rows.shape:
            raise ValueError(f"policy {self.label!r} returned {actions.shape} actions for {len(rows)} observations")
        if actions.dtype.kind not in "iu":
            raise ValueError(f"policy {self.label!r} returned actions of dtype {actions.dtype}; expected integers")
        return actions

    def modes(self, rows: np.ndarray) -> list[str | None]:
        """The plan mode of each episode of ``rows`` (``describe_state``), None where not described."""
        if self.batched:
            modes = _plan_modes(self.policy, self.state, len(rows))
            return list(modes) if modes is not None else [None] * len(rows)
        out: list[str | None] = []
        for i in rows.tolist():
            one = _plan_modes(self.policy, self.states[i], 1)
            out.append(one[0] if one else None)
        return out


def run_episodes(
    policy: Any,
    policy_label: str,
    scenario: str,
    episodes: Sequence[tuple[int, Episode]],
    record: Iterable[int] = (),
    noise: NoiseConfig | None = None,
    lockstep: bool = True,
    record_best: Callable[[EpisodeResult], Any] | None = None,
) -> list[EpisodeResult]:
    """Run ``episodes`` (protocol index, episode) of ``scenario`` with one policy.

    ``lockstep`` (default): all episodes at once on one ``PushVectorEnv``, each reset with its
    own seed and options; each step calls the policy once on the running episodes (``is_batched``;
    else once per running episode); an episode that ends stops (its world idles until the
    batch is done). False: one episode after another, each alone on ``gym.make``'s env, the
    policy called on its one observation per step (as a batch of one if batched): the plain loop
    the lockstep one must equal, episode for episode.

    ``record``: protocol indices whose trajectories (robot, object, env mode, action and, if the
    policy has ``describe_state(state)``, its own mode per step) are kept. ``record_best``: a sort
    key on results; the episode with the largest key (the first of equals) also keeps its
    trajectory, chosen once the batch has run. The lockstep batch logs every step as the env's
    arrays for it (a few MB for 250 episodes of 400 steps, no per-episode Python), so the chosen
    episode need not be run again. ``noise``: the world's noise (None: the scenario's).
    """
    if not lockstep:
        alone = [
            _run_alone(
                policy, policy_label, scenario, index, episode, record_best is not None or index in set(record), noise
            )
            for index, episode in episodes
        ]
        if record_best is not None and alone:
            keep = set(record) | {max(alone, key=record_best).index}
            alone = [r if r.index in keep else replace(r, trajectory=None) for r in alone]
        return alone
    record = set(record)
    n = len(episodes)
    if n == 0:
        return []
    noise_kwargs = {} if noise is None else asdict(noise)  # the env's wheel_slip_std, push_deflection_std
    env = PushVectorEnv(num_envs=n, scenario=scenario, **noise_kwargs)
    obs, starts = _reset_each(env, [episode for _, episode in episodes])
    bounds = [straight_line_bound(tuple(o), tuple(g), env.params) for o, g in zip(starts["object"], starts["goal"])]
    trajectories = [
        _new_trajectory({k: starts[k][i] for k in starts}) if index in record else None
        for i, (index, _) in enumerate(episodes)
    ]
    recorded = np.array([t is not None for t in trajectories])
    log = _StepLog(starts) if record_best is not None else None
    driver = _Driver(policy, policy_label, n)
    episode_start = np.ones(n, dtype=bool)
    steps = np.zeros(n, dtype=np.int64)
    returns = np.zeros(n)
    success = np.zeros(n, dtype=bool)
    n_repush = np.zeros(n, dtype=np.int64)
    ends = np.zeros((n, 2), dtype=bool)  # terminated, truncated
    actions = np.full(n, IDLE, dtype=np.int64)
    rows = np.arange(n)
    while rows.size:
        acts = driver.act(obs, rows, episode_start)
        modes = driver.modes(rows) if (log is not None and driver.describes) or recorded[rows].any() else None
        actions[:] = IDLE
        actions[rows] = acts
        episode_start[rows] = False
        try:
            obs, reward, terminated, truncated, info = env.step(actions)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"policy {policy_label!r}: {exc}") from exc
        steps[rows] += 1
        returns[rows] += reward[rows]
        if log is not None:
            log.add(info, rows, acts, modes)
        if modes is not None and recorded[rows].any():
            for k, i in enumerate(rows.tolist()):
                traj = trajectories[i]
                if traj is not None:
                    _append(traj, _row(info, i), int(acts[k]), modes[k])
        done = (terminated | truncated)[rows]
        if done.any():
            ended = rows[done]
            success[ended] = info["is_success"][ended]
            n_repush[ended] = info["n_repush"][ended]
            ends[ended, 0], ends[ended, 1] = terminated[ended], truncated[ended]
            rows = rows[~done]
    env.close()
    results = [
        EpisodeResult(
            policy=policy_label,
            index=index,
            seed=episode.seed,
            label=episode.label,
            success=bool(success[i]),
            failure=bool(ends[i, 0] and not success[i]),
            truncated=bool(ends[i, 1] and not ends[i, 0]),
            steps=int(steps[i]),
            n_repush=int(n_repush[i]),
            episode_return=float(returns[i]),
            bound=bounds[i],
            trajectory=trajectories[i],
        )
        for i, (index, episode) in enumerate(episodes)
    ]
    if log is not None:
        assert record_best is not None
        i = max(range(n), key=lambda j: record_best(results[j]))  # the first of equals
        if results[i].trajectory is None:
            results[i].trajectory = log.trajectory(i, results[i].steps)
    return results


class _StepLog:
    """Every step of a lockstep batch as the env's own arrays (``info``'s robot, object and mode
    of every world, fresh each step), the running rows, their actions and plan modes: any one
    episode's trajectory, rebuilt afterwards, is the one ``record`` keeps while it runs."""

    def __init__(self, starts: dict[str, list[Any]]) -> None:
        self.starts = starts
        self.steps: list[tuple[Any, Any, Any, np.ndarray, np.ndarray, list[str | None] | None]] = []

    def add(self, info: dict[str, Any], rows: np.ndarray, acts: np.ndarray, modes: list[str | None] | None) -> None:
        self.steps.append((info["robot"], info["object"], info["mode"], rows, acts.copy(), modes))

    def trajectory(self, i: int, steps: int) -> dict[str, list[Any]]:
        """The trajectory of the batch's episode ``i`` (its first ``steps`` steps)."""
        traj = _new_trajectory({key: values[i] for key, values in self.starts.items()})
        for robot, obj, mode, rows, acts, modes in self.steps[:steps]:
            k = int(np.searchsorted(rows, i))
            row = {"robot": robot[i], "object": obj[i], "mode": mode[i]}
            _append(traj, row, int(acts[k]), modes[k] if modes else None)
        return traj


IDLE = TURN_LEFT  # the action of a world whose episode has ended: turning in place ends nothing


def _reset_each(env: PushVectorEnv, episodes: Sequence[Episode]) -> tuple[np.ndarray, dict[str, list[Any]]]:
    """Reset sub-env i with episode i's seed and options (one reset for each distinct options);
    the observations and each episode's start (robot, object, goal, mode) from the reset infos."""
    n = len(episodes)
    seeds = [e.seed for e in episodes]
    groups: list[tuple[dict[str, Any] | None, list[int]]] = []
    for i, episode in enumerate(episodes):
        # compared as validate_options' float tuples: options may hold numpy arrays, which == cannot compare
        options = validate_options(episode.options, env.params) or None
        for opts, members in groups:
            if opts == options:
                members.append(i)
                break
        else:
            groups.append((options, [i]))
    obs = np.empty((n, OBS_SIZE), dtype=env.single_observation_space.dtype)  # the env's float32, as every later step
    starts: dict[str, list[Any]] = {key: [None] * n for key in ("robot", "object", "goal", "mode")}
    for options, members in groups:
        mask = np.zeros(n, dtype=bool)
        mask[members] = True
        o, info = env.reset(seed=seeds, options={**(options or {}), "reset_mask": mask})
        obs[mask] = o[mask]
        for key, values in starts.items():
            for i in members:
                values[i] = info[key][i]
    return obs, starts


def _row(info: dict[str, Any], i: int) -> dict[str, Any]:
    return {key: info[key][i] for key in ("robot", "object", "mode")}


def _run_alone(
    policy: Any,
    label: str,
    scenario: str,
    index: int,
    episode: Episode,
    record: bool,
    noise: NoiseConfig | None,
) -> EpisodeResult:
    """One episode alone on ``gym.make``'s env, the policy called on its one observation per step."""
    noise_kwargs = {} if noise is None else asdict(noise)
    env = gym.make(pushenv.ENV_ID, scenario=scenario, **noise_kwargs)
    o, info = env.reset(seed=episode.seed, options=dict(episode.options) if episode.options else None)
    params: PhysicsParams = env.unwrapped.params  # type: ignore[attr-defined]
    bound = straight_line_bound(info["object"], info["goal"], params)
    trajectory = _new_trajectory(info) if record else None
    batched = is_batched(policy)
    state: Any = None
    start = np.ones(1, dtype=bool)
    steps, total, terminated, truncated = 0, 0.0, False, False
    while not (terminated or truncated):
        a, state = policy.predict(o[None] if batched else o, state=state, episode_start=start, deterministic=True)
        action = one_action(a, label)
        mode = _plan_modes(policy, state, 1) if record else None
        start = np.zeros(1, dtype=bool)
        o, reward, terminated, truncated, info = env.step(action)
        steps += 1
        total += float(reward)
        if trajectory is not None:
            _append(trajectory, info, action, mode[0] if mode else None)
    env.close()
    success = bool(info["is_success"])
    return EpisodeResult(
        policy=label,
        index=index,
        seed=episode.seed,
        label=episode.label,
        success=success,
        failure=bool(terminated) and not success,
        truncated=bool(truncated) and not terminated,
        steps=steps,
        n_repush=int(info.get("n_repush", 0)),
        episode_return=total,
        bound=bound,
        trajectory=trajectory,
    )


def _new_trajectory(info: dict[str, Any]) -> dict[str, list[Any]]:
    return {
        "robot": [_floats(info["robot"])],
        "object": [_floats(info["object"])],
        "goal": _floats(info["goal"]),
        "mode": [str(info["mode"])],
        "action": [],
        "plan_mode": [],
    }


def _floats(values: Any) -> list[float]:
    return [float(v) for v in values]


def _append(traj: dict[str, list[Any]], info: dict[str, Any], action: int, plan_mode: str | None) -> None:
    traj["robot"].append(_floats(info["robot"]))
    traj["object"].append(_floats(info["object"]))
    traj["mode"].append(str(info["mode"]))
    traj["action"].append(action)
    if plan_mode is not None:
        traj["plan_mode"].append(plan_mode)


# -- parallel evaluation ------------------------------------------------------------------------

_POLICIES: dict[tuple[Any, PolicyRequest, str, NoiseConfig | None], Policy] = {}  # per process: built once
_BUILDING = threading.RLock()  # one thread builds at a time, so that a policy is built once per process


def get_policy(
    spec: PolicyRequest, scenario: str, noise: NoiseConfig | None = None, build: PolicyBuilder = DEFAULT_BUILDER
) -> Policy:
    """The policy for (spec, scenario, noise) from ``build``, built on first use in this process
    (by any of its threads)."""
    key = (build, spec, scenario, noise)
    with _BUILDING:
        if key not in _POLICIES:
            _POLICIES[key] = build(spec, scenario, noise)
        return _POLICIES[key]


Chunk = tuple[PolicyRequest, tuple[tuple[int, Episode], ...], tuple[int, ...]]  # (spec, its episodes, recorded)
Task = tuple[PolicyBuilder, str, NoiseConfig | None, Callable[[EpisodeResult], Any] | None, tuple[Chunk, ...]]


def _execute(task: Task) -> list[tuple[PolicyRequest, list[EpisodeResult], float]]:
    """Run a task's chunks one after the other in this process: (spec, results, seconds) each."""
    build, scenario, noise, record_best, chunks = task
    done = []
    for spec, episodes, record in chunks:
        start = time.perf_counter()
        policy = get_policy(spec, scenario, noise, build)
        results = run_episodes(policy, spec.label, scenario, episodes, record, noise, record_best=record_best)
        done.append((spec, results, time.perf_counter() - start))
    return done


def one_thread_per_worker() -> None:
    """One thread per worker for numpy/torch: the workers already fill the cores (any backend's).

    ``OMP_NUM_THREADS`` (unless set) limits torch when it is imported later; torch already
    imported is limited at once. Torch is not imported here: a worker that runs planners only
    never loads it."""
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    torch = sys.modules.get("torch")
    if torch is not None:
        torch.set_num_threads(1)


def _pool_worker() -> None:
    """A local worker process: one thread, and Ctrl-C left to the parent (which stops the pool and
    reports once) instead of a traceback per worker."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    one_thread_per_worker()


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


def _start_worker(*warm: Any) -> None:
    """A local worker's initializer (``warm``'s modules are imported by now): ``_pool_worker``'s
    one thread and Ctrl-C left to the parent."""
    _pool_worker()


def _portable(fn: Callable[[T], R], task: T) -> R:
    """``fn(task)`` in a worker process; an exception that would not survive the pickling back to
    the caller (one whose ``__init__`` takes other arguments than its ``args``) is raised as a
    ``RuntimeError`` of its type and text instead, which would otherwise break the pool and read
    as a dead worker."""
    try:
        return fn(task)
    except Exception as exc:
        try:
            pickle.loads(pickle.dumps(exc))
        except Exception:
            raise RuntimeError(f"{type(exc).__name__}: {exc}") from None
        raise


def _ready() -> None:
    """A task that does nothing: submitted once per worker by ``LocalPool.start`` so that they all start."""


class WorkerDied(BrokenProcessPool):
    """A worker process of a ``LocalPool`` ended while its tasks ran (killed, e.g. by the
    out-of-memory killer, or exited): the result of the task it ran is lost, so the call stops.

    The commands report it as one line and exit code 1 (not bad input: that is 2). ``how`` says
    how the worker ended, ``done`` and ``total`` count the call's tasks."""

    how: str = "it ended"
    done: int = 0
    total: int = 0


def worker_died(how: str, what: str, done: int, total: int) -> WorkerDied:
    """The ``WorkerDied`` of a call of ``total`` tasks that ran ``what``, ``done`` of them finished,
    when a worker ended ``how`` ("killed by signal 9, SIGKILL"); every backend raises it so."""
    error = WorkerDied(
        f"a worker process died ({how}) while running {what} ({done} of {total} tasks done); "
        "the results written so far are whole"
    )
    error.how, error.done, error.total = how, done, total
    return error


def _how_it_ended(pool: ProcessPoolExecutor) -> str:
    """How the worker that broke ``pool`` ended, from its processes' exit codes: the executor
    stops the others with SIGTERM once one has died, so a SIGTERM counts only if all ended so."""
    processes = (getattr(pool, "_processes", None) or {}).values()
    codes = [p.exitcode for p in list(processes) if p.exitcode is not None]
    code = next((c for c in codes if c != -signal.SIGTERM), codes[0] if codes else None)
    if code is None:
        return "it ended"
    if code >= 0:
        return f"exit code {code}"
    try:
        name = signal.Signals(-code).name
    except ValueError:
        name = "an unknown signal"
    return f"killed by signal {-code}, {name}" + ("; out of memory?" if code == -signal.SIGKILL else "")


class LocalPool:
    """The default backend: ``workers`` processes of this machine (1: in this process).

    The processes start at the first ``map_unordered`` with more than one task and stay until
    ``close()`` (or the end of a ``with`` block), so that a command that evaluates several
    protocols starts its workers, and builds its policies in them, once. They are a
    ``concurrent.futures.ProcessPoolExecutor``: a worker that dies (SIGKILL, the out-of-memory
    killer, ``os._exit``) fails every call running or waiting with ``WorkerDied``, and so does any
    later call until ``close()``; an error raised by a task is raised by the call as it is.
    """

    def __init__(self, workers: int) -> None:
        if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
            raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
        self._workers = workers
        self._pool: ProcessPoolExecutor | None = None
        self._starting = threading.Lock()
        self._unfinished: set[Future[Any]] = set()  # the tasks submitted and not done

    def __repr__(self) -> str:
        return f"LocalPool(workers={self._workers})"

    @property
    def workers(self) -> int:
        """How many tasks run at once."""
        return self._workers

    def start(self, *warm: Any) -> None:
        """Start the worker processes now (if there are several and none yet); each receives the
        picklable objects ``warm`` (e.g. the policy builder), whose unpickling imports their
        modules, so that the workers load their code while this process goes on."""
        with self._starting:
            if self._workers > 1 and self._pool is None:
                ctx = _context()
                pool = ProcessPoolExecutor(self._workers, mp_context=ctx, initializer=_start_worker, initargs=warm)
                for _ in range(self._workers):  # the executor starts a process for each task that finds none idle
                    self._submit(pool, _ready)
                self._pool = pool

    def _submit(self, pool: ProcessPoolExecutor, fn: Callable[..., R], *args: Any) -> Future[R]:
        future = pool.submit(fn, *args)
        self._unfinished.add(future)
        future.add_done_callback(self._unfinished.discard)
        return future

    def map_unordered(self, fn: Callable[[T], R], tasks: Sequence[T]) -> Iterator[R]:
        """``fn(task)`` for each task, yielded as they finish. A caller that stops early (an error,
        a closed generator) leaves the other tasks to the workers, their results dropped, until
        ``close()`` stops them: no future is cancelled, since Python 3.11's executor, stopping its
        workers, sets an error on every pending future and fails on a cancelled one."""
        if self._workers == 1 or (len(tasks) <= 1 and self._pool is None):
            yield from map(fn, tasks)
            return
        self.start()
        pool = self._pool
        assert pool is not None
        done = 0
        try:
            for future in as_completed([self._submit(pool, _portable, fn, task) for task in tasks]):
                result = future.result()
                done += 1
                yield result
        except BrokenProcessPool:
            raise worker_died(_how_it_ended(pool), getattr(fn, "__qualname__", repr(fn)), done, len(tasks)) from None

    def close(self) -> None:
        """Stop the worker processes, their running tasks too (a later ``map_unordered`` starts new ones)."""
        pool, self._pool = self._pool, None
        if pool is None:
            return
        # tasks still running (an error or Ctrl-C while they run): the executor would wait for them, stopped here
        if any(not future.done() for future in list(self._unfinished)):
            processes = list((getattr(pool, "_processes", None) or {}).values())
            pool.shutdown(wait=False)
            for process in processes:
                if process.is_alive():
                    process.terminate()
        pool.shutdown(wait=True)  # idle workers leave by themselves, their exit handlers run

    def __enter__(self) -> LocalPool:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


@dataclass
class PolicyRun:
    """All episodes of one policy on one protocol, in protocol order."""

    spec: PolicyRequest
    results: list[EpisodeResult]
    compute_seconds: float  # summed over the chunks (CPU time spent in workers, roughly)
    best: EpisodeResult | None = None  # with ``evaluate(record_best=key)``: the largest key's, with its trajectory


def evaluate(
    protocol: Protocol,
    specs: Sequence[PolicyRequest],
    workers: int | None = None,
    record: Iterable[int] = (),
    progress: bool = True,
    build: PolicyBuilder = DEFAULT_BUILDER,
    backend: Backend | None = None,
    prebuild: Callable[[PolicyRequest], bool] | None = None,
    record_best: Callable[[EpisodeResult], Any] | None = None,
) -> dict[str, PolicyRun]:
    """Run every policy on every episode of ``protocol``; results keyed by policy label.

    ``build(spec, scenario, noise)`` makes each policy (module-level, so that it pickles).
    ``backend`` runs the chunks (default: ``LocalPool(workers)``, ``workers`` defaulting to the
    machine's cores, closed at the end). ``record``: protocol indices whose trajectories are
    kept. ``record_best``: a sort key (module-level, so that it pickles); each policy's episode with
    the largest key (the first of equals) is its run's ``best``, with its trajectory, recorded
    while the chunks run (``run_episodes``). Each policy for which ``prebuild(spec)`` holds
    (default: every one) is built once here first, so that bad arguments fail before any episode
    runs and the planners' caches are warm; the others are built only in the processes that run
    their chunks (an agent's model and torch are then never loaded here), and their chunks go to
    as few workers as keep the load even (``episode_tasks``'s ``grouped``). ``progress``: one bar
    for the protocol, counting episodes (the policies' building first, then every chunk as it ends).
    """
    labels = [spec.label for spec in specs]
    repeated = sorted({label for label in labels if labels.count(label) > 1})
    if repeated:  # the results are keyed by label: a repeat would run its episodes twice into one run
        raise ValueError(f"evaluate: policies requested more than once: {repeated}")
    own = backend is None
    pool = LocalPool(default_workers() if workers is None else workers) if backend is None else backend
    record = tuple(sorted(set(record)))
    if isinstance(build, RegistryBuilder):  # workers get the specs resolved here (run-time registrations too)
        build = build.resolving(specs)
    bar = tqdm(
        total=len(protocol.episodes) * len(specs),
        unit="episode",
        desc=f"{protocol.name}: {len(protocol.episodes)} episodes x {len(specs)} policies",
        disable=not progress,
        leave=False,
    )
    try:
        here = [spec for spec in specs if prebuild is None or prebuild(spec)]
        for k, spec in enumerate(here):
            bar.set_postfix_str(f"building {spec.label} ({k + 1}/{len(here)})", refresh=True)
            get_policy(spec, protocol.scenario, protocol.noise, build)
        bar.set_postfix_str("")
        grouped = [spec for spec in specs if spec not in here]
        tasks = episode_tasks(protocol, specs, record, build, pool.workers, record_best, grouped)
        collected: dict[PolicyRequest, list[EpisodeResult]] = {spec: [] for spec in specs}
        seconds: dict[PolicyRequest, float] = {spec: 0.0 for spec in specs}
        try:
            for done in pool.map_unordered(_execute, tasks):
                for spec, results, sec in done:
                    collected[spec].extend(results)
                    seconds[spec] += sec
                    bar.update(len(results))
        except WorkerDied as exc:
            raise worker_died(exc.how, f"the episodes of {protocol.name}", exc.done, exc.total) from None
    finally:
        bar.close()
        if own:
            typing.cast(LocalPool, pool).close()
    return {spec.label: _policy_run(spec, collected[spec], seconds[spec], record, record_best) for spec in specs}


def _policy_run(
    spec: PolicyRequest,
    results: list[EpisodeResult],
    seconds: float,
    record: Sequence[int],
    record_best: Callable[[EpisodeResult], Any] | None,
) -> PolicyRun:
    """The results in protocol order; with ``record_best``, the best of the chunks' best episodes
    (each chunk's has the largest key of its chunk, so theirs is the protocol's), and no trajectory
    left on the other results than ``record``'s."""
    results = sorted(results, key=lambda r: r.index)
    if record_best is None:
        return PolicyRun(spec, results, seconds)
    best = max((r for r in results if r.trajectory is not None), key=record_best)
    kept = [r if r.index in record or r.trajectory is None else replace(r, trajectory=None) for r in results]
    return PolicyRun(spec, kept, seconds, best)


def chunk_size(episodes: int, policies: int, workers: int) -> int:
    """Episodes per task (one lockstep batch): ``CHUNK`` at most, fewer when a protocol's work
    would otherwise make fewer than ``TASKS_PER_WORKER`` tasks per worker, never below
    ``MIN_CHUNK`` (or the protocol's size). Results do not depend on it: every episode is reset
    with its own seed and runs in its own world."""
    per_policy = -(-TASKS_PER_WORKER * workers // max(policies, 1))  # chunks each policy should make
    size = -(-episodes // per_policy)
    return max(1, min(CHUNK, max(size, min(MIN_CHUNK, episodes))))


def episode_tasks(
    protocol: Protocol,
    specs: Sequence[PolicyRequest],
    record: Sequence[int],
    build: PolicyBuilder,
    workers: int = 1,
    record_best: Callable[[EpisodeResult], Any] | None = None,
    grouped: Sequence[PolicyRequest] = (),
) -> list[Task]:
    """The protocol's work as tasks: chunks of ``chunk_size`` consecutive episodes per policy,
    one chunk a task, except ``grouped``'s.

    ``grouped``: policies whose build is dear in every new process (an agent: each worker that
    runs one imports torch and SB3, about 2.5 s here). Their chunks are bundled into the fewest
    tasks that keep the load even, counting episodes (``grouped_bundles``), placed first: with
    two workers and as many planners' episodes as agents', one worker runs every agent and loads
    torch while the other runs planners. Which process runs an episode changes nothing in it."""
    indexed = list(enumerate(protocol.episodes))
    size = chunk_size(len(indexed), len(specs), workers)

    def chunks_of(spec: PolicyRequest) -> list[Chunk]:
        return [
            (spec, tuple(indexed[k : k + size]), tuple(i for i in record if k <= i < k + size))
            for k in range(0, len(indexed), size)
        ]

    def task(chunks: Sequence[Chunk]) -> Task:
        return (build, protocol.scenario, protocol.noise, record_best, tuple(chunks))

    wanted = set(grouped)
    bundles = grouped_bundles(sum(spec in wanted for spec in specs), len(specs), workers)
    if bundles >= workers:  # every worker would load them anyway: one chunk a task
        wanted, bundles = set(), 0
    shares: list[list[Chunk]] = [[] for _ in range(bundles)]
    for k, spec in enumerate(s for s in specs if s in wanted):  # whole policies, in turn: a worker
        shares[k % bundles].extend(chunks_of(spec))  # loads each of its models once
    rest = [task([chunk]) for spec in specs if spec not in wanted for chunk in chunks_of(spec)]
    return [task(share) for share in shares] + rest


def grouped_bundles(grouped: int, policies: int, workers: int) -> int:
    """How many tasks ``grouped`` of ``policies`` policies (on the same episodes) are bundled into
    on ``workers`` workers: their share of the work times the workers, rounded up (at least one
    if any): 15 agents beside 16 planners on 2 workers make 1 bundle, agents alone ``workers``."""
    if grouped <= 0:
        return 0
    return min(workers, math.ceil(workers * grouped / policies))
