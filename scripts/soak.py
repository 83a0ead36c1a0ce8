"""Soak run: many random-motion episodes, every step checked against the env's invariants.

    python -m scripts.soak [--steps 1000000] [--vector-steps 1000000] [--num-envs 64] [--seed 0] [--json PATH]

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
``observation_space``, interpenetration of the bodies, theta outside [-pi, pi), info keys
missing or disagreeing with the observation, contact / push-mode / is_success / termination /
truncation flags inconsistent with the state, reward values other than the documented -1 per step
and -1 - failure_cost on failure, mode flags not one-hot, mode transitions Fig. 5 forbids, and a
re-push count that moves other than by one on leaving push contact. The counts are printed with
the steps/s and the coverage (steps in contact, pushes, successes, ...); the exit status is 1 if
any count is non-zero.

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
from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np
from tqdm import tqdm

import pushenv
from pushenv.io import atomic_write_json
from pushenv.motions import N_MOTIONS, STRAIGHT
from pushenv.observation import APPROACH, MODE_NAMES, PUSH, REPUSH, observation_space

from .cli import nonnegative_int, output_file, positive_int

SCENARIOS = sorted(pushenv.SCENARIOS)
INFO_KEYS = ("robot", "object", "goal", "mode", "contact", "is_success", "n_repush")
STICKY = 0.8  # probability that a sticky episode repeats its previous motion
FORWARD_BIAS = 0.9  # probability that a forward episode drives straight ahead
OPTIONS_FRACTION = 0.2  # single-env episodes started from random valid reset options
PENETRATION_TOLERANCE = 1e-9  # [mm] rounding allowed below the contact distance
EDGE = 1e-9  # [mm] / [1]: rows this close to a flag's threshold are not judged (rounding decides)

# The documented constants the checks hold the env to (docs/model.md, PushEnv docstring).
CONTACT_DISTANCE = 40.0  # robot radius 25 mm + object radius 15 mm
CONTACT_TOLERANCE = 1e-6  # [mm]
PUSH_HALF_ANGLE = math.radians(30.0)
WORKSPACE = 250.0  # [mm]
GOAL_HALF = 10.0  # half the 20 mm goal square [mm]
STEP_LIMIT = pushenv.DEFAULT_MAX_EPISODE_STEPS  # 400: the TimeLimit and the default failure cost
STEP_REWARD = -1.0
FAILURE_REWARD = -1.0 - STEP_LIMIT

VIOLATIONS = (
    "exception",
    "non_finite",
    "outside_observation_space",
    "interpenetration",
    "theta_not_wrapped",
    "info_keys_missing",
    "info_disagrees_with_observation",
    "mode_not_one_hot",
    "contact_inconsistent",
    "push_mode_inconsistent",
    "is_success_inconsistent",
    "termination_inconsistent",
    "truncation_inconsistent",
    "reward_unexpected",
    "mode_transition_forbidden",
    "repush_count_inconsistent",
    "goal_moved",
    "reset_state_inconsistent",
)

# Columns of a transition row (one step of one env), built by ``_row`` / ``_vector_rows``.
_PREV = slice(0, 10)  # observation before the step
_OBS = slice(10, 20)  # observation after the step (or after the reset)
_REWARD, _TERM, _TRUNC, _ELAPSED, _IS_RESET = 20, 21, 22, 23, 24
_INFO_POSE = slice(25, 32)  # info robot (3), object (2), goal (2)
_INFO_MODE, _INFO_CONTACT, _INFO_SUCCESS, _INFO_REPUSH, _PREV_REPUSH, _INFO_OK = 32, 33, 34, 35, 36, 37
N_COLUMNS = 38


@dataclass
class SoakReport:
    """What a soak counted: violations by kind (all must be zero), coverage, speed."""

    label: str
    steps: int = 0
    episodes: int = 0
    seconds: float = 0.0
    violations: Counter[str] = field(default_factory=Counter)
    coverage: Counter[str] = field(default_factory=Counter)
    examples: dict[str, str] = field(default_factory=dict)  # first offending row per kind

    @property
    def total_violations(self) -> int:
        return sum(self.violations.values())

    def count(self, kind: str, n: int, example: str) -> None:
        if n:
            self.violations[kind] += int(n)
            self.examples.setdefault(kind, example)

    def as_dict(self) -> dict[str, Any]:
        """The report as plain JSON-able data (for ``--json``)."""
        return {
            "label": self.label,
            "steps": self.steps,
            "episodes": self.episodes,
            "seconds": round(self.seconds, 3),
            "steps_per_second": round(self.steps / self.seconds) if self.seconds else None,
            "violations": {kind: self.violations[kind] for kind in VIOLATIONS},
            "coverage": dict(sorted(self.coverage.items())),
            "examples": self.examples,
        }

    def summary(self) -> str:
        rate = self.steps / self.seconds if self.seconds else float("nan")
        lines = [
            f"{self.label}: {self.steps} steps, {self.episodes} episodes, {self.seconds:.1f} s, {rate:,.0f} steps/s"
        ]
        lines += [f"  {kind:34s} {self.violations[kind]}" for kind in VIOLATIONS]
        lines.append("  coverage: " + ", ".join(f"{k} {v}" for k, v in sorted(self.coverage.items())))
        for kind, example in self.examples.items():
            lines.append(f"  first {kind}: {example}")
        return "\n".join(lines)


# -- the invariants, checked on blocks of transition rows -------------------------------------


def check_rows(rows: np.ndarray, report: SoakReport) -> None:
    """Count every invariant violation in ``rows`` (shape (K, N_COLUMNS)) into ``report``."""
    if rows.size == 0:
        return
    space = observation_space(WORKSPACE)
    prev, obs = rows[:, _PREV], rows[:, _OBS]
    reward, term, trunc = rows[:, _REWARD], rows[:, _TERM] > 0, rows[:, _TRUNC] > 0
    is_reset, stepped = rows[:, _IS_RESET] > 0, rows[:, _IS_RESET] == 0
    rx, ry, th, ox, oy, gx, gy = (obs[:, i] for i in range(7))
    flags = obs[:, 7:10]
    dist = np.sqrt((ox - rx) ** 2 + (oy - ry) ** 2)

    def count(kind: str, bad: Any) -> None:
        bad = np.asarray(bad, dtype=bool)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            report.count(kind, int(bad.sum()), f"row {np.array2string(rows[i], precision=17, max_line_width=10**6)}")

    finite = np.isfinite(obs).all(axis=1) & np.isfinite(reward)
    count("non_finite", ~finite)
    with np.errstate(invalid="ignore"):
        count("outside_observation_space", ~((obs >= space.low) & (obs <= space.high)).all(axis=1))
        count("interpenetration", dist < CONTACT_DISTANCE - PENETRATION_TOLERANCE)
        count("theta_not_wrapped", ~((th >= -math.pi) & (th < math.pi)))
    one_hot = np.isin(flags, (0.0, 1.0)).all(axis=1) & (flags.sum(axis=1) == 1.0)
    count("mode_not_one_hot", ~one_hot)
    mode = np.where(one_hot, np.argmax(flags, axis=1), -1)
    info_ok = rows[:, _INFO_OK] > 0
    count("info_keys_missing", ~info_ok)
    agrees = (rows[:, _INFO_POSE] == obs[:, :7]).all(axis=1) & (rows[:, _INFO_MODE] == mode)
    count("info_disagrees_with_observation", info_ok & ~agrees)

    contact_limit = CONTACT_DISTANCE + CONTACT_TOLERANCE
    clear = np.abs(dist - contact_limit) > EDGE
    contact = dist <= contact_limit
    count("contact_inconsistent", info_ok & clear & ((rows[:, _INFO_CONTACT] > 0) != contact))
    phi = np.arctan2(oy - ry, ox - rx) - th
    phi = np.abs((phi + math.pi) % (2 * math.pi) - math.pi)
    clear_phi = clear & (np.abs(phi - PUSH_HALF_ANGLE) > EDGE)
    pushing = contact & (phi <= PUSH_HALF_ANGLE)
    count("push_mode_inconsistent", one_hot & clear_phi & ((mode == PUSH) != pushing))
    in_goal = (np.abs(ox - gx) <= GOAL_HALF) & (np.abs(oy - gy) <= GOAL_HALF)
    count("is_success_inconsistent", info_ok & ((rows[:, _INFO_SUCCESS] > 0) != in_goal))

    outside = ((np.stack((rx, ry, ox, oy)) < 0.0) | (np.stack((rx, ry, ox, oy)) > WORKSPACE)).any(axis=0)
    count("termination_inconsistent", stepped & (term != (in_goal | outside)))
    count("truncation_inconsistent", stepped & (trunc != (rows[:, _ELAPSED] >= STEP_LIMIT)))
    expected_reward = np.where(outside & ~in_goal, FAILURE_REWARD, STEP_REWARD)
    count("reward_unexpected", stepped & (reward != expected_reward))
    prev_mode = np.argmax(prev[:, 7:10], axis=1)
    forbidden = (mode == APPROACH) & (prev_mode != APPROACH)
    count("mode_transition_forbidden", stepped & one_hot & forbidden)
    repushes = rows[:, _INFO_REPUSH] - rows[:, _PREV_REPUSH]
    entered = (prev_mode == PUSH) & (mode == REPUSH)
    count("repush_count_inconsistent", stepped & info_ok & (repushes != entered))
    count("goal_moved", stepped & (obs[:, 5:7] != prev[:, 5:7]).any(axis=1))
    bad_reset = (mode == REPUSH) | (rows[:, _INFO_REPUSH] != 0) | (rows[:, _INFO_SUCCESS] > 0) | in_goal
    bad_reset |= (reward != 0.0) | term | trunc | (rows[:, _ELAPSED] != 0)
    count("reset_state_inconsistent", is_reset & bad_reset)

    report.coverage["contact_steps"] += int((stepped & contact).sum())
    report.coverage["push_steps"] += int((stepped & (mode == PUSH)).sum())
    report.coverage["repush_steps"] += int((stepped & (mode == REPUSH)).sum())
    report.coverage["repush_entries"] += int((stepped & entered).sum())
    report.coverage["successes"] += int((stepped & term & in_goal).sum())
    report.coverage["failures"] += int((stepped & term & ~in_goal).sum())
    report.coverage["truncations"] += int((stepped & trunc & ~term).sum())


def _info_fields(info: dict[str, Any]) -> tuple[list[float], int, float, float, float, float]:
    """(pose list, mode index, contact, is_success, n_repush, keys ok) of one single-env info."""
    try:
        pose = [*info["robot"], *info["object"], *info["goal"]]
        ok = len(pose) == 7 and isinstance(info["contact"], bool) and isinstance(info["is_success"], bool)
        mode = MODE_NAMES.index(info["mode"]) if info["mode"] in MODE_NAMES else -2
        ok = ok and isinstance(info["n_repush"], int) and mode >= 0
        return pose, mode, float(info["contact"]), float(info["is_success"]), float(info["n_repush"]), float(ok)
    except (KeyError, TypeError, ValueError):
        return [math.nan] * 7, -2, math.nan, math.nan, math.nan, 0.0


def _row(
    prev: np.ndarray,
    obs: Any,
    reward: float,
    term: bool,
    trunc: bool,
    elapsed: int,
    is_reset: bool,
    info: dict[str, Any],
    prev_repush: float,
) -> np.ndarray:
    pose, mode, contact, success, repush, ok = _info_fields(info)
    obs_arr = np.asarray(obs)
    shape_ok = obs_arr.shape == (10,) and obs_arr.dtype == np.float64
    if not shape_ok:
        obs_arr = np.full(10, np.inf)  # counted as outside the observation space (and non-finite)
    head = (reward, float(term), float(trunc), float(elapsed), float(is_reset))
    tail = (mode, contact, success, repush, prev_repush, ok)
    return np.concatenate((prev, obs_arr, head, pose, tail))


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
    first = _row(np.asarray(obs, dtype=np.float64), obs, 0.0, False, False, 0, True, info, 0.0)
    rows = [first]
    prev, prev_repush = first[_OBS], first[_INFO_REPUSH]
    step = env.step
    for k, action in enumerate(actions, start=1):
        try:
            obs, reward, term, trunc, info = step(action)
        except Exception as exc:  # noqa: BLE001
            report.count("exception", 1, f"seed {seed} step {k} action {action}: {type(exc).__name__}: {exc}")
            return np.array(rows), k, True
        row = _row(prev, obs, float(reward), bool(term), bool(trunc), k, False, info, prev_repush)
        rows.append(row)
        prev, prev_repush = row[_OBS], row[_INFO_REPUSH]
        if term or trunc:
            return np.array(rows), k, True
    return np.array(rows), len(actions), False


# -- vector env -------------------------------------------------------------------------------


def vector_env_class() -> type | None:
    """``pushenv.vector.PushVectorEnv`` if that module exists, else None."""
    try:
        from pushenv.vector import PushVectorEnv
    except ImportError:
        return None
    return PushVectorEnv


AUTORESET_MODES = ("NextStep", "SameStep")  # Gymnasium's AutoresetMode values the vector env supports


def make_vector_env(num_envs: int, scenario: str, autoreset_mode: str = "NextStep") -> Any:
    """``gym.make_vec`` of the registered id: the native ``PushVectorEnv`` (checked)."""
    cls = vector_env_class()
    env = gym.make_vec(pushenv.ENV_ID, num_envs=num_envs, scenario=scenario, autoreset_mode=autoreset_mode)
    if cls is None or not isinstance(env, cls):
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
    rows[:, _PREV] = prev
    obs = np.asarray(obs)
    rows[:, _OBS] = obs if obs.shape == (n, 10) and obs.dtype == np.float64 else np.inf
    rows[:, 25:36], rows[:, _INFO_OK] = fields[:, :11], fields[:, 11]
    rows[:, _PREV_REPUSH] = prev_repush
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
    rows[:, _IS_RESET] = 1.0
    check_rows(rows, report)
    report.episodes += n
    prev, prev_repush = rows[:, _OBS].copy(), rows[:, _INFO_REPUSH].copy()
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
        rows[:, _REWARD], rows[:, _TERM], rows[:, _TRUNC] = reward, term, trunc
        rows[:, _ELAPSED], rows[:, _IS_RESET] = elapsed, is_reset
        block.append(rows)
        report.episodes += int(is_reset.sum())
        prev, prev_repush = rows[:, _OBS].copy(), rows[:, _INFO_REPUSH].copy()
        if same_step and ended.any():
            resets = _vector_rows(rows[:, _OBS], obs, _vector_infos(info, n), np.zeros(n), n)[ended]
            resets[:, _IS_RESET] = 1.0
            block.append(resets)
            report.episodes += int(ended.sum())
            prev[ended], prev_repush[ended] = resets[:, _OBS], resets[:, _INFO_REPUSH]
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


def main(argv: Iterable[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=positive_int, default=1_000_000, help="single-env steps (at least)")
    parser.add_argument(
        "--vector-steps", type=nonnegative_int, default=1_000_000, help="vector sub-env steps (0: skip)"
    )
    parser.add_argument("--num-envs", type=positive_int, default=64, help="sub-envs of the vector env")
    parser.add_argument("--seed", type=nonnegative_int, default=0, help="master seed of episodes and motions")
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")
    parser.add_argument("--json", type=output_file, default=None, metavar="PATH", help="also write the counts as JSON")
    args = parser.parse_args(None if argv is None else list(argv))
    if args.steps < 0 or args.vector_steps < 0 or args.num_envs < 1:
        parser.error("--steps and --vector-steps must be >= 0 and --num-envs >= 1")
    reports = []
    if args.steps:
        reports.append(soak_single(args.steps, args.seed, progress=not args.no_progress))
    if args.vector_steps:
        if vector_env_class() is None:
            print("vector env: pushenv.vector does not exist; skipped", file=sys.stderr)
        else:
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
