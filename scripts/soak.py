"""Soak run: many random-motion episodes, every step checked against the env's invariants.

    python -m scripts.soak [--steps 1000000] [--vector-steps 1000000] [--num-envs 64] [--seed 0] [--json PATH]

``--steps`` is at least 1 (the single env is always soaked); ``--vector-steps 0`` skips the vector
env; ``--num-envs`` is at most ``MAX_NUM_ENVS``.

Episodes cycle through every scenario (``paper``, ``random``, ``noisy``); actions are random
motions of one of three kinds per episode: uniform; "sticky" (the previous motion repeated with
probability 0.8, so that the robot travels far enough to push, lose contact and push again); or
"forward" (straight ahead with probability 0.9, else uniform, so that paper-scenario pushes reach
the goal and the success path is exercised too). A fifth of the single-env episodes start from
random valid reset options anywhere in the workspace (against the walls, touching at any bearing).
The single env is built with ``gym.make`` (its wrappers included); the vector env with
``gym.make_vec`` (the native ``pushenv.vector.PushVectorEnv``), in both of its autoreset modes:
NEXT_STEP (Gymnasium's default) and SAME_STEP (the SB3 adapter's, with ``final_obs``/``final_info``).

Every step (and every reset) is checked for: exceptions, NaN/inf, observations outside
``observation_space``, interpenetration of the bodies, theta outside [-pi, pi), info keys missing
or disagreeing with the observation (which must be the info's exact float64 state rounded to
float32, its positions clipped to the space at an episode's end), contact / push-mode / is_success
/ termination / truncation flags inconsistent with the state, reward values other than the
documented -1 per step and -1 - failure_cost on failure, mode flags not one-hot, mode transitions
Fig. 5 forbids, and a re-push count that moves other than by one on leaving push contact on a step
that does not end the episode. The
counts are printed with the steps/s and the coverage (steps in contact, pushes, successes, ...);
the exit status is 1 if any count is non-zero.

Importable: ``soak_single`` and ``soak_vector`` return a ``SoakReport`` (used by
``tests/test_soak.py``); ``episode_digest`` fingerprints a seeded episode (used by
``tests/test_determinism.py`` in fresh and spawned processes).
"""

from __future__ import annotations

import argparse
import hashlib
import math
import sys
import time
from collections.abc import Iterable
from typing import Any

import gymnasium as gym
import numpy as np
from tqdm import tqdm

import pushenv
from pushenv.io import atomic_write_json
from pushenv.motions import N_MOTIONS, STRAIGHT
from pushenv.observation import MODE_NAMES
from pushenv.vector import PushVectorEnv

from .cli import interruptible, nonnegative_int, output_file, positive_int
from .soak_checks import (
    CONTACT_DISTANCE,
    ELAPSED,
    GOAL_HALF,
    INFO_OK,
    INFO_REPUSH,
    IS_RESET,
    N_COLUMNS,
    OBS,
    OBSERVATION_DTYPE,
    PREV_OBS,
    PREV_REPUSH,
    REWARD,
    STEP_LIMIT,
    TERM,
    TRUNC,
    WORKSPACE,
    SoakReport,
    check_rows,
    transition_row,
)

SCENARIOS = sorted(pushenv.SCENARIOS)
INFO_KEYS = ("robot", "object", "goal", "mode", "contact", "is_success", "n_repush")
STICKY = 0.8  # probability that a sticky episode repeats its previous motion
FORWARD_BIAS = 0.9  # probability that a forward episode drives straight ahead
OPTIONS_FRACTION = 0.2  # single-env episodes started from random valid reset options
# Sub-envs of the vector soak, at most: about 6 kB each at the peak (the six vector envs, one per
# scenario and autoreset mode, and each step's checked rows), so 2**16 take about 0.6 GB, and even
# the shortest vector soak (one chunk of 50 vector steps) is then 3.3 M sub-env steps, ~5 s.
MAX_NUM_ENVS = 2**16
# -- random motions -----------------------------------------------------------------------------


POLICIES = ("uniform", "sticky", "forward")


def _actions(rng: np.random.Generator, n: int, kind: str) -> list[int]:
    """n random motions of one of the ``POLICIES`` kinds (see the module docstring)."""
    fresh = rng.integers(0, N_MOTIONS, n)
    if kind == "uniform":
        return [int(a) for a in fresh]
    if kind == "forward":
        return [STRAIGHT if u < FORWARD_BIAS else int(a) for a, u in zip(fresh, rng.random(n))]
    keep = rng.random(n) < STICKY
    out, current = [], int(fresh[0])
    for a, k in zip(fresh, keep):
        current = current if k else int(a)
        out.append(current)
    return out


# -- single env -------------------------------------------------------------------------------


def soak_single(steps: int, seed: int = 0, progress: bool = True) -> SoakReport:
    """At least ``steps`` random-motion steps of ``gym.make`` envs over every scenario."""
    report = SoakReport("single env (gym.make)")
    rng = np.random.default_rng(seed)
    envs = {name: gym.make(pushenv.ENV_ID, scenario=name) for name in SCENARIOS}
    bar = tqdm(total=steps, desc="single env", unit="step", disable=not progress, mininterval=1.0)
    start = time.perf_counter()
    while report.steps < steps:
        name = SCENARIOS[report.episodes % len(SCENARIOS)]
        env = envs[name]
        episode_seed = int(rng.integers(2**31))
        actions = _actions(rng, STEP_LIMIT, POLICIES[int(rng.integers(len(POLICIES)))])
        options = random_start_options(rng) if rng.random() < OPTIONS_FRACTION else None
        rows, n, ended = _single_episode(env, episode_seed, actions, report, options)
        if not ended:  # the TimeLimit must truncate at STEP_LIMIT = len(actions)
            report.count("truncation_inconsistent", 1, f"seed {episode_seed}: no end after {n} steps")
        check_rows(rows, report)
        report.episodes += 1
        report.steps += n
        bar.update(n)
    report.seconds = time.perf_counter() - start
    bar.close()
    for env in envs.values():
        env.close()
    return report


def random_start_options(rng: np.random.Generator) -> dict[str, tuple[float, ...]]:
    """Valid reset options anywhere: centres uniform in the whole workspace (walls included in
    reach), any heading, the bodies not overlapping (touching allowed), the object not in the goal."""
    size = WORKSPACE
    while True:
        robot = (float(rng.uniform(0, size)), float(rng.uniform(0, size)), float(rng.uniform(-math.pi, math.pi)))
        if rng.random() < 0.3:  # touching, at a random bearing
            bearing = float(rng.uniform(-math.pi, math.pi))
            obj = (robot[0] + CONTACT_DISTANCE * math.cos(bearing), robot[1] + CONTACT_DISTANCE * math.sin(bearing))
        else:
            obj = (float(rng.uniform(0, size)), float(rng.uniform(0, size)))
        goal = (float(rng.uniform(0, size)), float(rng.uniform(0, size)))
        inside = 0 <= obj[0] <= size and 0 <= obj[1] <= size
        apart = math.dist(robot[:2], obj) >= CONTACT_DISTANCE
        in_goal = abs(obj[0] - goal[0]) <= GOAL_HALF and abs(obj[1] - goal[1]) <= GOAL_HALF
        if inside and apart and not in_goal:
            return {"robot": robot, "object": obj, "goal": goal}


def _single_episode(
    env: gym.Env, seed: int, actions: list[int], report: SoakReport, options: dict[str, Any] | None = None
) -> tuple[np.ndarray, int, bool]:
    """Run one episode of at most ``len(actions)`` steps (from ``options`` if given).

    Returns its transition rows (reset row first), its step count, and whether it ended
    (terminated, truncated or raised).
    """
    try:
        obs, info = env.reset(seed=seed, options=options)
    except Exception as exc:  # noqa: BLE001 - a soak counts every exception
        report.count("exception", 1, f"reset(seed={seed}, options={options}): {type(exc).__name__}: {exc}")
        return np.empty((0, N_COLUMNS)), 0, True
    first = transition_row(np.asarray(obs, dtype=np.float64), obs, 0.0, False, False, 0, True, info, 0.0)
    rows = [first]
    prev, prev_repush = first[OBS], first[INFO_REPUSH]
    step = env.step
    for k, action in enumerate(actions, start=1):
        try:
            obs, reward, term, trunc, info = step(action)
        except Exception as exc:  # noqa: BLE001
            report.count("exception", 1, f"seed {seed} step {k} action {action}: {type(exc).__name__}: {exc}")
            return np.array(rows), k, True
        row = transition_row(prev, obs, float(reward), bool(term), bool(trunc), k, False, info, prev_repush)
        rows.append(row)
        prev, prev_repush = row[OBS], row[INFO_REPUSH]
        if term or trunc:
            return np.array(rows), k, True
    return np.array(rows), len(actions), False


# -- vector env -------------------------------------------------------------------------------


AUTORESET_MODES = ("NextStep", "SameStep")  # Gymnasium's AutoresetMode values the vector env supports


def make_vector_env(num_envs: int, scenario: str, autoreset_mode: str = "NextStep") -> Any:
    """``gym.make_vec`` of the registered id: the native ``PushVectorEnv`` (checked)."""
    env = gym.make_vec(pushenv.ENV_ID, num_envs=num_envs, scenario=scenario, autoreset_mode=autoreset_mode)
    if not isinstance(env, PushVectorEnv):
        raise RuntimeError(f"gym.make_vec({pushenv.ENV_ID!r}) built {type(env).__name__}, not PushVectorEnv")
    return env


def soak_vector(steps: int, num_envs: int = 64, seed: int = 0, progress: bool = True) -> SoakReport:
    """At least ``steps`` sub-env steps of ``PushVectorEnv``, every scenario, both autoreset modes.

    NEXT_STEP (Gymnasium's default): a sub-env that ended is reset by the next step, whose row is
    checked as a reset. SAME_STEP (what the SB3 adapter uses): the step that ends an episode is
    checked on ``info["final_obs"]`` / ``info["final_info"]``, and the reset it did on ``obs``.
    """
    report = SoakReport(f"vector env (gym.make_vec -> PushVectorEnv, {num_envs} sub-envs, both autoreset modes)")
    rng = np.random.default_rng(seed)
    combos = [(name, mode) for mode in AUTORESET_MODES for name in SCENARIOS]
    envs = {combo: make_vector_env(num_envs, *combo) for combo in combos}
    # Vector steps per (scenario, mode) before switching: several whole episodes on a long soak,
    # and every combination visited at least once on a short one.
    chunk = max(50, min(2 * STEP_LIMIT, steps // (len(combos) * num_envs)))
    kinds = rng.integers(len(POLICIES), size=num_envs)  # each sub-env keeps one kind of motions
    bar = tqdm(total=steps, desc="vector env", unit="step", disable=not progress, mininterval=1.0)
    start = time.perf_counter()
    block = 0
    while report.steps < steps:
        env = envs[combos[block % len(combos)]]
        block += 1
        n = _vector_chunk(env, int(rng.integers(2**31)), chunk, rng, kinds, report)
        report.steps += n
        bar.update(n)
    report.seconds = time.perf_counter() - start
    bar.close()
    for env in envs.values():
        env.close()
    return report


def _vector_infos(info: dict[str, Any], n: int, rows: np.ndarray | None = None) -> np.ndarray:
    """Columns pose (7), mode, contact, is_success, n_repush, keys ok of a batched info: (n, 12).

    ``rows`` (bool (n,)): the sub-envs the info must cover (its ``"_key"`` masks); default all.
    """
    rows = np.ones(n, dtype=bool) if rows is None else rows
    out = np.full((n, 12), np.nan)
    try:
        if not all(k in info and np.asarray(info.get("_" + k, rows))[rows].all() for k in INFO_KEYS):
            raise KeyError("info keys")
        out[:, 0:3] = np.asarray(info["robot"], dtype=np.float64).reshape(n, 3)
        out[:, 3:5] = np.asarray(info["object"], dtype=np.float64).reshape(n, 2)
        out[:, 5:7] = np.asarray(info["goal"], dtype=np.float64).reshape(n, 2)
        out[:, 7] = [MODE_NAMES.index(m) if m in MODE_NAMES else -2 for m in info["mode"]]
        out[:, 8] = np.asarray(info["contact"], dtype=bool)
        out[:, 9] = np.asarray(info["is_success"], dtype=bool)
        out[:, 10] = np.asarray(info["n_repush"], dtype=np.int64)
        out[:, 11] = out[:, 7] >= 0
    except (KeyError, TypeError, ValueError):
        out[:, 11] = 0.0
    return out


def _vector_rows(prev: np.ndarray, obs: Any, fields: np.ndarray, prev_repush: np.ndarray, n: int) -> np.ndarray:
    """Transition rows (n, N_COLUMNS) with observations and info columns filled, the rest zero."""
    rows = np.zeros((n, N_COLUMNS))
    rows[:, PREV_OBS] = prev
    obs = np.asarray(obs)
    rows[:, OBS] = obs if obs.shape == (n, 10) and obs.dtype == OBSERVATION_DTYPE else np.inf
    rows[:, 25:36], rows[:, INFO_OK] = fields[:, :11], fields[:, 11]
    rows[:, PREV_REPUSH] = prev_repush
    return rows


def _vector_chunk(
    env: Any, seed: int, n_steps: int, rng: np.random.Generator, kinds: np.ndarray, report: SoakReport
) -> int:
    """Reset ``env`` with ``seed`` and run ``n_steps`` vector steps, checking every sub-env row."""
    n = env.num_envs
    same_step = getattr(env.autoreset_mode, "value", env.autoreset_mode) == "SameStep"
    try:
        obs, info = env.reset(seed=seed)
    except Exception as exc:  # noqa: BLE001
        report.count("exception", 1, f"vector reset(seed={seed}): {type(exc).__name__}: {exc}")
        return 0
    rows = _vector_rows(obs, obs, _vector_infos(info, n), np.zeros(n), n)
    rows[:, IS_RESET] = 1.0
    check_rows(rows, report)
    report.episodes += n
    prev, prev_repush = rows[:, OBS].copy(), rows[:, INFO_REPUSH].copy()
    elapsed = np.zeros(n, dtype=np.int64)
    done = np.zeros(n, dtype=bool)
    actions = rng.integers(0, N_MOTIONS, n)
    block: list[np.ndarray] = []
    for k in range(n_steps):
        fresh = rng.integers(0, N_MOTIONS, n)
        u = rng.random(n)
        keep = (kinds == POLICIES.index("sticky")) & (u < STICKY)
        straight = (kinds == POLICIES.index("forward")) & (u < FORWARD_BIAS)
        actions = np.where(keep, actions, np.where(straight, STRAIGHT, fresh)).astype(np.int64)
        try:
            obs, reward, term, trunc, info = env.step(actions)
        except Exception as exc:  # noqa: BLE001
            report.count("exception", 1, f"vector seed {seed} step {k}: {type(exc).__name__}: {exc}")
            return k * n
        term, trunc = np.asarray(term, dtype=bool), np.asarray(trunc, dtype=bool)
        ended = term | trunc
        is_reset = np.zeros(n, dtype=bool) if same_step else done  # NEXT_STEP: ended last step, reset now
        elapsed = np.where(is_reset, 0, elapsed + 1)
        if same_step and ended.any():
            # The transition's result is the final observation/info; obs and info hold the reset.
            final = info.get("final_obs")
            if final is None or not np.array_equal(np.asarray(info.get("_final_obs")), ended):
                report.count("info_keys_missing", int(ended.sum()), f"vector step {k}: final_obs missing or mis-masked")
                result_obs = np.asarray(obs, dtype=np.float64).copy()
            else:
                result_obs = np.stack([np.asarray(final[i]) if ended[i] else obs[i] for i in range(n)])
            fields = _vector_infos(info, n)
            final_fields = _vector_infos(info.get("final_info", {}), n, ended)
            fields[ended] = final_fields[ended]
            rows = _vector_rows(prev, result_obs, fields, prev_repush, n)
        else:
            rows = _vector_rows(prev, obs, _vector_infos(info, n), prev_repush, n)
        rows[:, REWARD], rows[:, TERM], rows[:, TRUNC] = reward, term, trunc
        rows[:, ELAPSED], rows[:, IS_RESET] = elapsed, is_reset
        block.append(rows)
        report.episodes += int(is_reset.sum())
        prev, prev_repush = rows[:, OBS].copy(), rows[:, INFO_REPUSH].copy()
        if same_step and ended.any():
            resets = _vector_rows(rows[:, OBS], obs, _vector_infos(info, n), np.zeros(n), n)[ended]
            resets[:, IS_RESET] = 1.0
            block.append(resets)
            report.episodes += int(ended.sum())
            prev[ended], prev_repush[ended] = resets[:, OBS], resets[:, INFO_REPUSH]
            elapsed[ended] = 0
        done = ended
        if sum(len(b) for b in block) >= 8192:
            check_rows(np.concatenate(block), report)
            block = []
    check_rows(np.concatenate(block) if block else np.empty((0, N_COLUMNS)), report)
    return n_steps * n


# -- determinism fingerprint ----------------------------------------------------------------------


def episode_digest(scenario: str, seed: int, n_steps: int = 300, vector_envs: int = 0) -> str:
    """SHA-256 of a seeded random-motion episode: observations, rewards, flags and infos.

    The motions come from ``seed`` too, so the digest depends on nothing but the arguments.
    ``vector_envs`` > 0 runs ``gym.make_vec(..., num_envs=vector_envs)`` with ``reset(seed=seed)``
    instead and digests every sub-env's trajectory.
    """
    h = hashlib.sha256()
    actions = np.random.default_rng(seed + 10_000).integers(0, N_MOTIONS, (n_steps, max(vector_envs, 1)))

    def feed(obs: Any, info: dict[str, Any], *extra: Any) -> None:
        h.update(np.ascontiguousarray(obs, dtype=np.float64).tobytes())
        for value in extra:
            h.update(np.ascontiguousarray(value, dtype=np.float64).tobytes())
        for key in INFO_KEYS:
            h.update(repr(_plain(info[key])).encode())

    if vector_envs:
        venv = make_vector_env(vector_envs, scenario)
        obs, info = venv.reset(seed=seed)
        feed(obs, info)
        for a in actions:
            obs, reward, term, trunc, info = venv.step(a)
            feed(obs, info, reward, term, trunc)
        venv.close()
        return h.hexdigest()
    env = gym.make(pushenv.ENV_ID, scenario=scenario)
    obs, info = env.reset(seed=seed)
    feed(obs, info)
    for a in actions[:, 0]:
        obs, reward, term, trunc, info = env.step(int(a))
        feed(obs, info, reward, term, trunc)
        if term or trunc:
            obs, info = env.reset()  # the continuation of the env's own generator
            feed(obs, info)
    env.close()
    return h.hexdigest()


def _plain(value: Any) -> Any:
    """Info values as plain Python (tuples of floats, lists for arrays) for a stable repr."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, tuple):
        return tuple(float(v) for v in value)
    return value


# -- CLI --------------------------------------------------------------------------------------


def num_envs_count(text: str) -> int:
    """A number of vector sub-envs: an integer from 1 to ``MAX_NUM_ENVS``."""
    value = positive_int(text)
    if value > MAX_NUM_ENVS:
        raise argparse.ArgumentTypeError(f"must be at most {MAX_NUM_ENVS} (memory: about 6 kB a sub-env), got {value}")
    return value


@interruptible("no counts kept (--json is written whole at the end); the same command again reruns it")
def main(argv: Iterable[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=positive_int, default=1_000_000, help="single-env steps (at least; >= 1)")
    parser.add_argument(
        "--vector-steps", type=nonnegative_int, default=1_000_000, help="vector sub-env steps (0: skip)"
    )
    parser.add_argument(
        "--num-envs", type=num_envs_count, default=64, help=f"sub-envs of the vector env (1..{MAX_NUM_ENVS})"
    )
    parser.add_argument("--seed", type=nonnegative_int, default=0, help="master seed of episodes and motions")
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")
    parser.add_argument("--json", type=output_file, default=None, metavar="PATH", help="also write the counts as JSON")
    args = parser.parse_args(None if argv is None else list(argv))  # every bound checked by the flags' types
    reports = [soak_single(args.steps, args.seed, progress=not args.no_progress)]
    if args.vector_steps:
        reports.append(soak_vector(args.vector_steps, args.num_envs, args.seed, progress=not args.no_progress))
    for report in reports:
        print(report.summary())
    total = sum(r.total_violations for r in reports)
    print(f"total violations: {total}")
    if args.json is not None:
        command = " ".join(["python -m scripts.soak", *(argv if argv is not None else sys.argv[1:])])
        atomic_write_json(
            args.json,
            {"command": command, "seed": args.seed, "reports": [r.as_dict() for r in reports], "total": total},
        )
    return 1 if total else 0


if __name__ == "__main__":
    sys.exit(main())
