"""The re-push planner of the paper's §4.2 (eq. 9), its fixed-threshold baselines, as policies.

While pushing, the object's deviation psi (``planners.particles.deviation``: its bearing from
the robot relative to the goal's) tends to grow. Past a threshold phi_a it pays to stop, back
off and re-approach (Fig. 5, Fig. 7). The paper chooses phi_a by value iteration over states
(r_i, phi_j): distance to the goal r and *spread* phi of the object's deviation, the particles
of that state being spread uniformly over [-phi_j, phi_j] (Fig. 6)::

    V(r_i, phi_j) = min_{phi_a} 1/N [ N1 (dt + V(r_i', phi_j'))
                                      + N2 ( 1/N2 sum_k d(phi_k) + V(r_i, phi_0) ) ]      (eq. 9)

N1 particles within the threshold continue one push step (cost dt = 1 step) and land at the
spread phi_j' and distance r_i' (one step closer: the paper's r_{i-1}); the N2 outside it are
re-approached at cost d(phi_k) and start again at the spread phi_0 that an approach leaves.
``solve_eq9`` is that equation on arrays (hand-checked in ``tests/test_repush.py``); beyond the
paper it lets continuing particles end the episode (success) or lose the push (the object out of
reach, ``planners.particles.in_push_reach``; then they pay a
re-approach from where they are). ``build_tables`` fills its arrays by pushing particles with the
push planner on the env's physics (``planners.particles``); d(psi) is the approach planner's own
value after backing off (as the paper's "based on the value"), or, with
``RepushConfig(reapproach="simulated")``, the steps the approach planner really takes.

``RepushPolicy`` is the mode machine of Fig. 5 with SB3's ``predict``: approach (approach
planner) until push contact, push (push planner) while |psi| <= phi_a, else back off one step
straight back and approach again. The threshold rule is eq. 9's ("repush"), fixed 10 or 20 deg
("fixed-10", "fixed-20"; any ``fixed-<deg>``), or never ("push-only": re-approaches only when
the push itself lost contact). Its memory per environment lives in ``state`` (an (N, 6) array, see ``RepushPolicy``),
reset where ``episode_start``.

Units: mm, rad; costs in steps.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import re
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from planners.cache import CODE_VERSION as PLANNERS_CODE_VERSION
from planners.particles import (
    ApproachError,
    deviation,
    in_push_reach,
    particles_after_approach,
    particles_at_deviation,
    push_particles,
)
from pushenv.io import CorruptFileError, load_arrays, save_arrays
from pushenv.motions import STEP_LENGTH, STRAIGHT, make_motions
from pushenv.observation import PUSH as ENV_PUSH
from pushenv.observation import decode, encode
from pushenv.physics import PhysicsParams, outside_workspace, step_bodies
from pushenv.scenarios import SCENARIOS, NoiseConfig
from pushenv.world import world_step

__all__ = [
    "RepushConfig",
    "RepushTables",
    "solve_eq9",
    "build_tables",
    "FixedThreshold",
    "ValueThreshold",
    "RepushPolicy",
    "REPUSH_POLICY_NAMES",
    "FIXED_FAMILY",
    "is_repush_policy_name",
    "fixed_threshold_name",
    "fixed_threshold",
    "make_repush_policy",
    "write_figures",
]

BACKWARD_STRAIGHT = 15  # motion index: 10 mm straight back
PLAN_APPROACH, PLAN_PUSH, PLAN_BACKOFF = 0, 1, 2
PLAN_MODE_NAMES = ("approach", "push", "back-off")
PARAMS = PhysicsParams()  # the env's default bodies (the observation carries no parameters)
CONTACT_DISTANCE = PARAMS.contact_distance  # [mm]
ANGLE_TOLERANCE = 1e-6  # |psi| must exceed phi_a by this much [rad]: phi_0 = 10 deg is not above 10 deg


# -- eq. 9 on arrays --------------------------------------------------------------------------------


def solve_eq9(
    inside: np.ndarray,
    cont: np.ndarray,
    next_r: np.ndarray,
    next_spread: np.ndarray,
    outside_cost: np.ndarray,
    lost: np.ndarray,
    lost_cost: np.ndarray,
    phi0_index: int,
    terminal: np.ndarray,
    steps: np.ndarray | None = None,
    allowed: np.ndarray | None = None,
    step_cost: float = 1.0,
    max_value: float = 400.0,
    tol: float = 1e-9,
    max_sweeps: int = 10_000,
) -> tuple[np.ndarray, np.ndarray, int]:
    """Value iteration of eq. 9 over states (r_i, phi_j) and thresholds a.

    Arrays of shape (K, M, A) for K distances, M spreads, A thresholds, each a fraction of the
    N particles of state (i, j) or a cost [steps]:

    - ``inside``: N1 / N, particles within threshold a (they take one push step, cost
      ``step_cost``);
    - ``cont``: those of them still pushing afterwards and not yet in the goal; they continue in
      state (``next_r``, ``next_spread``) (int indices);
    - ``lost``: those of them that lost push contact in the step; they pay ``lost_cost`` (the mean
      re-approach cost d over them) and restart at (i, phi0);
    - ``outside_cost``: (1 / N) sum over the N2 particles outside the threshold of d(phi_k),
      i.e. N2 / N times their mean re-approach cost; they restart at (i, phi0) too.

    (In the paper's eq. 9 ``cont`` = ``inside`` and ``lost`` = 0.) ``steps``: (1 / N) times the
    push steps the inside particles take before they continue, stop or are lost (default:
    ``inside``, one step each; longer with ``RepushConfig.horizon``), times ``step_cost``.
    ``allowed`` (A,) bool: the thresholds that may be chosen (``build_tables`` allows none below
    phi_0: re-approaching what lies within an approach's own error cannot help). ``terminal`` (K,) bool marks
    distances inside the goal (V = 0). V is capped at ``max_value`` (the cost of a failure).
    Returns (V (K, M), best threshold index (K, M), sweeps); among equally good thresholds the
    largest is chosen (thresholds above the spread all mean "continue every particle").
    """
    k, m, a = inside.shape
    for name, arr in (("cont", cont), ("next_r", next_r), ("next_spread", next_spread), ("lost", lost)):
        if arr.shape != (k, m, a):
            raise ValueError(f"solve_eq9: {name} has shape {arr.shape}, expected {(k, m, a)}")
    if outside_cost.shape != (k, m, a) or lost_cost.shape != (k, m, a):
        raise ValueError("solve_eq9: outside_cost and lost_cost must have the shape of inside")
    if terminal.shape != (k,):
        raise ValueError(f"solve_eq9: terminal has shape {terminal.shape}, expected {(k,)}")
    if not 0 <= phi0_index < m:
        raise ValueError(f"solve_eq9: phi0_index {phi0_index} outside [0, {m})")
    outside = 1.0 - inside
    push_steps = inside if steps is None else steps
    if push_steps.shape != (k, m, a):
        raise ValueError(f"solve_eq9: steps has shape {push_steps.shape}, expected {(k, m, a)}")
    value = np.zeros((k, m))
    best = np.zeros((k, m), dtype=np.int64)
    for sweep in range(1, max_sweeps + 1):
        restart = value[:, phi0_index][:, None, None]  # V(r_i, phi_0)
        q = (
            push_steps * step_cost
            + cont * value[next_r, next_spread]
            + lost * (lost_cost + restart)
            + outside_cost
            + outside * restart
        )
        if allowed is not None:
            q = np.where(allowed[None, None, :], q, np.inf)
        new = np.minimum(q.min(axis=2), max_value)
        new[terminal] = 0.0
        best = a - 1 - q[:, :, ::-1].argmin(axis=2)  # ties: the largest threshold (keep pushing)
        delta = float(np.max(np.abs(new - value)))
        value = new
        if delta < tol:
            return value, best, sweep
    return value, best, max_sweeps


# -- configuration and tables ------------------------------------------------------------------------


REAPPROACH_MODELS = ("values", "simulated")


@dataclass(frozen=True)
class RepushConfig:
    """Everything that shapes the re-push tables (a hash of it keys their cache).

    distance: "robot" (the paper: the robot's distance to the goal) or "object" (§5.2's
        suggestion: the object's distance to the goal) as the r of the state [-].
    r_step, r_max: the r grid [mm] (one step of travel per cell, as eq. 9's r_{i-1} assumes).
    spread_step, spread_max: the grid of spreads phi_j, 0 .. spread_max [rad].
    thresholds: candidate phi_a [rad]; ``inf`` (never re-push) is always added.
    n_particles: particles per state (stratified over [-phi_j, phi_j]).
    approach_error: where an approach really ends (half a cell of the approach grid).
    backoff_steps: straight-back steps before a re-approach.
    reapproach: where d(psi) comes from: "values" (the paper's model and the issue's: the backing-off
        steps plus the approach planner's value V_approach at the backed-off state, as the planner
        believes it) or "simulated" (the steps the approach planner takes on the env's physics).
    reapproach_cap: cap on d [steps] (a re-approach that long counts as failed).
    horizon: push steps a particle set takes before it is summarised again (1: eq. 9 as printed).
    noise: the world's noise while the particles are pushed ("-best": the scenario's, or a noise
        sweep protocol's; the paper variant models none, as eq. 9 is printed).
    goal: goal of the particle states [mm]; r grows along the diagonal from it toward (0, 0), so
        r_max must keep the robot inside the workspace (the paper's absolute push planner only
        knows its own goal, (200, 200) mm: there r_max <= 250 mm).
    """

    distance: str = "robot"
    r_step: float = STEP_LENGTH
    r_max: float = 300.0
    spread_step: float = math.radians(2.5)
    spread_max: float = math.radians(30.0)
    thresholds: tuple[float, ...] = tuple(math.radians(d) for d in (2.5, 5, 7.5, 10, 12.5, 15, 20, 25, 30))
    n_particles: int = 41
    approach_error: ApproachError = field(default_factory=ApproachError)
    backoff_steps: int = 1
    reapproach: str = "values"
    reapproach_cap: int = 150
    max_value: float = 400.0
    goal: tuple[float, float] = (225.0, 225.0)
    horizon: int = 1
    noise: NoiseConfig = field(default_factory=NoiseConfig)

    def __post_init__(self) -> None:
        if self.distance not in ("robot", "object"):
            raise ValueError(f"RepushConfig.distance must be 'robot' or 'object', got {self.distance!r}")
        if self.reapproach not in REAPPROACH_MODELS:
            raise ValueError(f"RepushConfig.reapproach must be one of {REAPPROACH_MODELS}, got {self.reapproach!r}")
        for name in ("r_step", "r_max", "spread_step", "spread_max", "max_value"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"RepushConfig.{name} must be a finite positive number, got {value!r}")
        if not self.thresholds or any(not (t > 0) for t in self.thresholds):
            raise ValueError(f"RepushConfig.thresholds must be positive angles [rad], got {self.thresholds!r}")
        if not isinstance(self.horizon, int) or self.horizon < 1:
            raise ValueError(f"RepushConfig.horizon must be an int >= 1, got {self.horizon!r}")
        for name in ("n_particles", "reapproach_cap"):
            if not isinstance(getattr(self, name), int) or getattr(self, name) < 2:
                raise ValueError(f"RepushConfig.{name} must be an int >= 2, got {getattr(self, name)!r}")
        if not isinstance(self.backoff_steps, int) or self.backoff_steps < 0:
            raise ValueError(f"RepushConfig.backoff_steps must be an int >= 0, got {self.backoff_steps!r}")

    @property
    def r_grid(self) -> np.ndarray:
        return np.arange(0.0, self.r_max + 0.5 * self.r_step, self.r_step)

    @property
    def spread_grid(self) -> np.ndarray:
        return np.arange(0.0, self.spread_max + 0.5 * self.spread_step, self.spread_step)

    @property
    def threshold_grid(self) -> np.ndarray:
        return np.array(sorted(self.thresholds) + [math.inf])

    def describe(self) -> dict[str, Any]:
        d = asdict(self)
        d["thresholds"] = list(self.thresholds)
        return d


class RepushTables(NamedTuple):
    """The solved eq. 9 and what the policy needs from it."""

    r_grid: np.ndarray  # (K,) [mm]
    spread_grid: np.ndarray  # (M,) [rad]
    threshold_grid: np.ndarray  # (A,) [rad], last = inf
    value: np.ndarray  # (K, M) [steps]
    best: np.ndarray  # (K, M) threshold index
    next_spread: np.ndarray  # (K, M, A) spread index after one push step
    phi0_index: int  # spread after an approach
    reapproach_psi: np.ndarray  # (P,) |psi| [rad] of the d table
    reapproach_cost: np.ndarray  # (P,) d(|psi|) [steps]
    sweeps: int

    def threshold(self, r_index: np.ndarray, spread_index: np.ndarray) -> np.ndarray:
        return self.threshold_grid[self.best[r_index, spread_index]]

    def spread_after(self, r_index: np.ndarray, spread_index: np.ndarray) -> np.ndarray:
        return self.next_spread[r_index, spread_index, self.best[r_index, spread_index]]

    def arrays(self) -> dict[str, np.ndarray]:
        d = {k: np.asarray(v) for k, v in self._asdict().items()}
        return d

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray]) -> RepushTables:
        values: dict[str, Any] = {k: arrays[k] for k in cls._fields}
        values["phi0_index"] = int(values["phi0_index"])
        values["sweeps"] = int(values["sweeps"])
        return cls(**values)


PREDICT = Callable[..., tuple[Any, Any]]


def _robot_for_distance(r: float, config: RepushConfig, params: PhysicsParams) -> tuple[float, float]:
    """Robot position on the diagonal whose robot (or object, ahead of it) lies r from the goal."""
    back = r + (params.contact_distance if config.distance == "object" else 0.0)
    u = 1.0 / math.sqrt(2.0)
    return config.goal[0] - back * u, config.goal[1] - back * u


def _distance(config: RepushConfig, rx: Any, ry: Any, ox: Any, oy: Any, gx: Any, gy: Any) -> Any:
    if config.distance == "object":
        return np.sqrt((np.asarray(gx) - ox) ** 2 + (np.asarray(gy) - oy) ** 2)
    return np.sqrt((np.asarray(gx) - rx) ** 2 + (np.asarray(gy) - ry) ** 2)


def _reapproach_starts(psi_grid: np.ndarray, params: PhysicsParams) -> Any:
    """Re-push states at |psi| = ``psi_grid`` on both sides: robot at (100, 100) mm facing the goal
    (200, 200) mm, the object touching it at deviation +-psi."""
    return particles_at_deviation(np.concatenate([psi_grid, -psi_grid]), (100.0, 100.0), (200.0, 200.0), params)


def reapproach_values(approach: Any, config: RepushConfig, params: PhysicsParams, psi_grid: np.ndarray) -> np.ndarray:
    """d(|psi|) [steps] as the approach planner values it: ``backoff_steps`` straight back from a
    re-push state, plus V_approach there (both sides averaged), capped at ``reapproach_cap``."""
    p = _reapproach_starts(psi_grid, params)
    motions = make_motions(params)
    back = np.full(p.robot_x.shape[0], BACKWARD_STRAIGHT)
    rx, ry, th, ox, oy = p.robot_x, p.robot_y, p.robot_theta, p.object_x, p.object_y
    for _ in range(config.backoff_steps):
        rx, ry, th, ox, oy = step_bodies(rx, ry, th, ox, oy, motions[back, 0], motions[back, 1], params)
    planner = getattr(approach, "approach", approach)  # a policy wraps its planner
    value = np.asarray(planner.value(rx, ry, th, ox, oy, p.goal_x, p.goal_y), dtype=np.float64)
    d = np.minimum(config.backoff_steps + value, float(config.reapproach_cap))
    n = len(psi_grid)
    return 0.5 * (d[:n] + d[n:])


def reapproach_costs(
    approach: Any,
    config: RepushConfig,
    params: PhysicsParams,
    psi_grid: np.ndarray,
    arrived: Callable[[np.ndarray], np.ndarray] | None = None,
) -> np.ndarray:
    """d(|psi|) [steps]: back off, then approach to push contact, simulated with the approach planner.

    From a re-push state: robot at (100, 100) mm facing the goal (200, 200) mm, the object
    touching it at deviation psi (and -psi, averaged: the two sides). Capped at ``reapproach_cap``.
    """
    p = _reapproach_starts(psi_grid, params)
    motions = make_motions(params)
    n = p.robot_x.shape[0]
    rx, ry, th, ox, oy = (np.array(a, dtype=np.float64) for a in p[:5])
    gx, gy = p.goal_x, p.goal_y
    mode = np.full(n, ENV_PUSH, dtype=np.int64)
    steps = np.full(n, float(config.reapproach_cap))
    done = np.zeros(n, dtype=bool)
    state: Any = None
    for t in range(config.reapproach_cap):
        if t < config.backoff_steps:
            actions = np.full(n, BACKWARD_STRAIGHT, dtype=np.int64)
        else:
            obs = encode(rx, ry, th, ox, oy, gx, gy, mode)
            acts, state = approach.predict(obs, state=state, episode_start=np.full(n, t == config.backoff_steps))
            actions = np.asarray(acts, dtype=np.int64).reshape(n)
        r = world_step(rx, ry, th, ox, oy, gx, gy, mode, motions[actions, 0], motions[actions, 1], params)
        rx, ry, th, ox, oy, mode = r.robot_x, r.robot_y, r.robot_theta, r.object_x, r.object_y, r.mode
        at_target = r.mode == ENV_PUSH
        if arrived is not None:
            at_target = at_target | np.asarray(arrived(encode(rx, ry, th, ox, oy, gx, gy, mode)), dtype=bool)
        arrived_now = at_target & (t >= config.backoff_steps) & ~done
        steps[arrived_now] = t + 1
        done |= arrived_now | r.failure
        if done.all():
            break
    return 0.5 * (steps[: len(psi_grid)] + steps[len(psi_grid) :])


def approach_spread(config: RepushConfig, params: PhysicsParams) -> int:
    """Index of phi_0, the spread of |psi| that an approach leaves (Fig. 6), rounded up."""
    rng = np.random.default_rng(0)
    p = particles_after_approach(2000, (120.0, 120.0), (200.0, 200.0), config.approach_error, rng, params)
    psi = np.abs(deviation(p.robot_x, p.robot_y, p.object_x, p.object_y, p.goal_x, p.goal_y))
    spread = float(np.quantile(psi, 0.95))
    return int(min(math.ceil(spread / config.spread_step - 1e-9), len(config.spread_grid) - 1))


def transition_arrays(
    push: Any, config: RepushConfig, params: PhysicsParams, d_of: Callable[[np.ndarray], np.ndarray]
) -> dict[str, np.ndarray]:
    """The arrays of ``solve_eq9``: every state's particles pushed ``config.horizon`` steps.

    With ``horizon = 1`` this is eq. 9 as printed: one push step, then the spread of the
    survivors. With a longer horizon the particles inside the threshold are pushed as one set for
    that many steps before the set is summarised again: the push planner's corrections, which
    first let psi grow and then bring it back (Fig. 8), are not cut into one-step pieces that
    each restart from a robot facing the goal (which made every spread look as if it only grew).
    A particle stops at its first success or lost push (``in_push_reach``) within the horizon.
    """
    r_grid, spreads, thresholds = config.r_grid, config.spread_grid, config.threshold_grid
    k, m, n, h = len(r_grid), len(spreads), config.n_particles, config.horizon
    unit = np.linspace(-1.0, 1.0, n)
    parts = []
    for r in r_grid:
        robot = _robot_for_distance(float(r), config, params)
        parts.append(particles_at_deviation((spreads[:, None] * unit[None, :]).ravel(), robot, config.goal, params))
    batch = [np.concatenate([getattr(p, f) for p in parts]) for f in parts[0]._fields]
    particles = type(parts[0])(*batch)
    paths = push_particles(push, particles, h, params, config.noise, np.random.default_rng(0))
    gx, gy = particles.goal_x, particles.goal_y
    psi_t = np.abs(deviation(paths.robot_x, paths.robot_y, paths.object_x, paths.object_y, gx, gy))  # (H+1, P)
    r_t = _distance(config, paths.robot_x, paths.robot_y, paths.object_x, paths.object_y, gx, gy)
    success_t = paths.success[1:]
    lost_t = (~paths.pushing[1:] | ~paths.active[1:]) & ~success_t  # push lost, or left the workspace
    ended_t = success_t | lost_t
    ended = ended_t.any(axis=0)
    end_step = np.where(ended, ended_t.argmax(axis=0) + 1, h)  # steps taken (1..H)
    success = ended & success_t[end_step - 1, np.arange(end_step.shape[0])]
    lost_mask = ended & ~success
    psi_end = psi_t[end_step, np.arange(end_step.shape[0])]
    shape = (k, m, n)
    psi0 = psi_t[0].reshape(shape)
    psi_h = psi_t[h].reshape(shape)
    r_h = r_t[h].reshape(shape)
    pushing = (~ended).reshape(shape)
    lost_mask = lost_mask.reshape(shape)
    steps = end_step.reshape(shape).astype(np.float64)
    d0 = d_of(psi0)
    d_end = d_of(psi_end.reshape(shape))
    inside = psi0[:, :, None, :] <= thresholds[None, None, :, None] + 1e-9  # (K, M, A, N)
    cont_mask = inside & pushing[:, :, None, :]
    lost_in = inside & lost_mask[:, :, None, :]
    frac = 1.0 / n
    out: dict[str, np.ndarray] = {
        "inside": inside.sum(axis=3) * frac,
        "steps": np.where(inside, steps[:, :, None, :], 0.0).sum(axis=3) * frac,
        "cont": cont_mask.sum(axis=3) * frac,
        "lost": lost_in.sum(axis=3) * frac,
        "outside_cost": np.where(~inside, d0[:, :, None, :], 0.0).sum(axis=3) * frac,
    }
    n_lost = lost_in.sum(axis=3)
    out["lost_cost"] = np.where(
        n_lost > 0, np.where(lost_in, d_end[:, :, None, :], 0.0).sum(axis=3) / np.maximum(n_lost, 1), 0.0
    )
    n_cont = cont_mask.sum(axis=3)
    spread_h = np.where(cont_mask, psi_h[:, :, None, :], 0.0).max(axis=3)
    r_mean = np.where(cont_mask, r_h[:, :, None, :], 0.0).sum(axis=3) / np.maximum(n_cont, 1)
    out["next_spread"] = np.clip(np.rint(spread_h / config.spread_step), 0, m - 1).astype(np.int64)
    out["next_r"] = np.clip(np.rint(r_mean / config.r_step), 0, k - 1).astype(np.int64)
    return out


def build_tables(
    approach: Any,
    push: Any,
    config: RepushConfig,
    params: PhysicsParams | None = None,
    arrived: Callable[[np.ndarray], np.ndarray] | None = None,
) -> RepushTables:
    """Simulate the particles and the re-approaches, then solve eq. 9 (``arrived``: see ``RepushPolicy``)."""
    params = params or PhysicsParams()
    psi_grid = np.radians(np.arange(0.0, 92.5, 5.0))
    if config.reapproach == "values":
        d_table = reapproach_values(approach, config, params, psi_grid)
    else:
        d_table = reapproach_costs(approach, config, params, psi_grid, arrived)

    def d_of(psi: np.ndarray) -> np.ndarray:
        return np.interp(np.abs(psi), psi_grid, d_table)

    arrays = transition_arrays(push, config, params, d_of)
    phi0 = approach_spread(config, params)
    value, best, sweeps = solve_eq9(
        arrays["inside"],
        arrays["cont"],
        arrays["next_r"],
        arrays["next_spread"],
        arrays["outside_cost"],
        arrays["lost"],
        arrays["lost_cost"],
        phi0,
        # No state is terminal by its distance alone: a particle's cost ends when it is in the goal
        # (simulated), so a wide spread near the goal still pays for the particles that miss it.
        np.zeros(len(config.r_grid), dtype=bool),
        steps=arrays["steps"],
        allowed=config.threshold_grid >= config.spread_grid[phi0] - 1e-9,
        max_value=config.max_value,
    )
    return RepushTables(
        config.r_grid,
        config.spread_grid,
        config.threshold_grid,
        value,
        best,
        arrays["next_spread"],
        phi0,
        psi_grid,
        d_table,
        sweeps,
    )


# -- cache ----------------------------------------------------------------------------------------------

CACHE_VERSION = 8  # bump whenever the tables' model or solver changes (the planners' CODE_VERSION is in the key too)


def cache_dir(root: Path | None = None) -> Path:
    """Where solved re-push tables live: ``repush/`` in the planners' cache directory
    (``root``, else ``$PUSHENV_CACHE``, else ``~/.cache/pushenv``)."""
    if root is None:
        env = os.environ.get("PUSHENV_CACHE")
        root = Path(env) if env else Path.home() / ".cache" / "pushenv"
    return Path(root) / "repush"


def cached_tables(key: dict[str, Any], build: Callable[[], RepushTables], root: Path | None = None) -> RepushTables:
    """Load the tables for ``key`` from the cache, or build and store them (a corrupt file is rebuilt)."""
    digest = hashlib.sha256(json.dumps(key, sort_keys=True, default=str).encode()).hexdigest()[:20]
    path = cache_dir(root) / f"repush-{digest}.npz"
    if path.exists():
        try:
            return RepushTables.from_arrays(load_arrays(path))
        except (CorruptFileError, KeyError):
            pass  # rebuilt below
    tables = build()
    save_arrays(path, tables.arrays())
    return tables


# -- threshold rules and the policy ------------------------------------------------------------------


@dataclass(frozen=True)
class FixedThreshold:
    """Re-push when |psi| exceeds ``phi_a`` [rad] (``inf``: never, the push-only ablation)."""

    phi_a: float

    def threshold(self, r: np.ndarray, spread: np.ndarray) -> np.ndarray:
        return np.full(r.shape, self.phi_a)

    def spread_after(self, r: np.ndarray, spread: np.ndarray) -> np.ndarray:
        return spread

    def r_index(self, rx: Any, ry: Any, ox: Any, oy: Any, gx: Any, gy: Any) -> np.ndarray:
        return np.zeros(np.shape(rx), dtype=np.int64)

    def spread_index(self, psi: np.ndarray) -> np.ndarray:
        return np.zeros(np.shape(psi), dtype=np.int64)

    phi0_index: int = 0


class ValueThreshold:
    """Eq. 9's threshold rule: phi_a(r, spread) from the solved tables; the spread is tracked."""

    def __init__(self, tables: RepushTables, config: RepushConfig) -> None:
        self.tables = tables
        self.config = config
        self.phi0_index = tables.phi0_index

    def r_index(self, rx: Any, ry: Any, ox: Any, oy: Any, gx: Any, gy: Any) -> np.ndarray:
        r = _distance(self.config, rx, ry, ox, oy, gx, gy)
        return np.clip(np.rint(r / self.config.r_step), 0, len(self.tables.r_grid) - 1).astype(np.int64)

    def spread_index(self, psi: np.ndarray) -> np.ndarray:
        """The smallest spread of the grid that contains |psi| (clipped to the grid)."""
        index = np.ceil(np.abs(psi) / self.config.spread_step - 1e-9)
        return np.clip(index, 0, len(self.tables.spread_grid) - 1).astype(np.int64)

    def threshold(self, r: np.ndarray, spread: np.ndarray) -> np.ndarray:
        return self.tables.threshold(r, spread)

    def spread_after(self, r: np.ndarray, spread: np.ndarray) -> np.ndarray:
        """The belief's spread after a push step: eq. 9's table (horizon 1); with a longer horizon
        the table speaks of sets several steps on, so the belief is the observed deviation (0 here,
        widened to the observation by the policy)."""
        if self.config.horizon > 1:
            return np.zeros(np.shape(r), dtype=np.int64)
        return self.tables.spread_after(r, spread)


STATE_SIZE = 6
MAX_CLOSING_GAP = 10.0  # a push phase that starts short of contact may close at most this gap [mm]


class RepushPolicy:
    """Fig. 5's mode machine over an approach and a push planner, with SB3's ``predict``.

    state: (N, 6) float array per environment: plan mode (0 approach, 1 push, 2 back-off),
    back-off steps left, spread index, current threshold phi_a [rad], voluntary re-pushes, and
    whether push contact was made in this push phase (an approach may stop just short of it).

    ``arrived(observations) -> bool (N,)`` ends an approach (default: the env's push flag, i.e.
    the robot touches the object with it ahead); a push phase that has made contact ends when
    the push is lost (the object out of reach: ``in_push_reach``), or when |psi| exceeds the
    rule's threshold (a voluntary re-push).
    """

    def __init__(
        self,
        approach: Any,
        push: Any,
        rule: Any,
        backoff_steps: int = 1,
        name: str = "repush",
        arrived: Callable[[np.ndarray], np.ndarray] | None = None,
    ) -> None:
        self.approach = approach
        self.push = push
        self.rule = rule
        self.backoff_steps = int(backoff_steps)
        self.name = name
        self.arrived = arrived

    def __repr__(self) -> str:
        return f"RepushPolicy({self.name!r})"

    def initial_state(self, n: int) -> np.ndarray:
        state = np.zeros((n, STATE_SIZE))
        state[:, 2] = self.rule.phi0_index
        return state

    def describe_state(self, state: np.ndarray) -> list[str]:
        """The plan mode of each environment, by name (the evaluator records it with trajectories)."""
        return [PLAN_MODE_NAMES[int(m)] for m in np.asarray(state)[:, 0]]

    def predict(
        self, observation: Any, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> tuple[np.ndarray, np.ndarray]:
        obs = np.asarray(observation, dtype=np.float64)
        single = obs.ndim == 1
        d = decode(obs)
        n = d.robot_x.shape[0]
        batch = obs.reshape(n, -1)
        if state is None:
            state = self.initial_state(n)
            starting = np.ones(n, dtype=bool)
        else:
            state = np.array(state, dtype=np.float64, copy=True)
            if state.shape != (n, STATE_SIZE):
                raise ValueError(f"RepushPolicy state must have shape ({n}, {STATE_SIZE}), got {state.shape}")
            starting = np.ones(n, dtype=bool) if episode_start is None else np.asarray(episode_start, bool).reshape(n)
        pushing = d.mode == ENV_PUSH
        if starting.any():
            state[starting] = self.initial_state(int(starting.sum()))
            state[starting, 0] = np.where(pushing[starting], PLAN_PUSH, PLAN_APPROACH)
        r_idx = self.rule.r_index(d.robot_x, d.robot_y, d.object_x, d.object_y, d.goal_x, d.goal_y)
        psi = np.abs(deviation(d.robot_x, d.robot_y, d.object_x, d.object_y, d.goal_x, d.goal_y))
        # approach -> push on arrival: at the approach planner's target, or in push contact with
        # |psi| within the threshold (so that touching the object off-line is no arrival to leave
        # at once again); the spread is then what an approach leaves, widened to the observed |psi|.
        approaching = state[:, 0] == PLAN_APPROACH
        if approaching.any():
            phi0 = np.full(n, self.rule.phi0_index, dtype=np.int64)
            spread0 = np.maximum(phi0, self.rule.spread_index(psi))
            done = pushing & (psi <= self.rule.threshold(r_idx, spread0) + ANGLE_TOLERANCE)
            if self.arrived is not None:
                done[approaching] |= np.asarray(self.arrived(batch[approaching]), dtype=bool).reshape(-1)
            arrived = approaching & done
            state[arrived, 0] = PLAN_PUSH
            state[arrived, 2] = self.rule.phi0_index
            state[arrived, 5] = 0.0
        # push -> back-off when the push is lost, or when |psi| exceeds the threshold.
        # The belief's spread widens to include the deviation actually observed.
        spread = np.maximum(state[:, 2].astype(np.int64), self.rule.spread_index(psi))
        threshold = self.rule.threshold(r_idx, spread)
        gap = np.hypot(d.object_x - d.robot_x, d.object_y - d.robot_y) - CONTACT_DISTANCE
        in_push = state[:, 0] == PLAN_PUSH
        state[in_push & pushing, 5] = 1.0
        touched = state[:, 5] > 0
        state[in_push, 3] = threshold[in_push]
        exceeded = psi > threshold + ANGLE_TOLERANCE
        # Once touched, the push is lost when the object is out of reach (not merely micrometres
        # off contact after a deflected step: ``in_push_reach``); before, when the gap is too wide.
        reach = in_push_reach(d.robot_x, d.robot_y, d.robot_theta, d.object_x, d.object_y, PARAMS)
        lost = np.where(touched, ~reach, gap > MAX_CLOSING_GAP)
        leave = in_push & (lost | exceeded)
        state[leave & ~lost, 4] += 1
        state[leave, 0] = PLAN_BACKOFF
        state[leave, 1] = self.backoff_steps
        # back-off -> approach when its steps are used up.
        backed = (state[:, 0] == PLAN_BACKOFF) & (state[:, 1] <= 0)
        state[backed, 0] = PLAN_APPROACH
        actions = np.empty(n, dtype=np.int64)
        mode = state[:, 0]
        rows = mode == PLAN_BACKOFF
        actions[rows] = BACKWARD_STRAIGHT
        state[rows, 1] -= 1
        # A push phase that starts short of contact first closes the gap straight ahead (the push
        # planner's states are all in contact).
        closing = (mode == PLAN_PUSH) & (state[:, 5] == 0) & ~pushing
        actions[closing] = STRAIGHT
        for rows, planner in ((mode == PLAN_APPROACH, self.approach), ((mode == PLAN_PUSH) & ~closing, self.push)):
            if rows.any():
                acts, _ = planner.predict(batch[rows], state=None, episode_start=None, deterministic=True)
                actions[rows] = np.asarray(acts, dtype=np.int64).reshape(-1)
        rows = mode == PLAN_PUSH
        state[rows, 2] = self.rule.spread_after(r_idx[rows], spread[rows])
        return (actions.reshape(()) if single else actions), state  # as SB3: (N,), or () for one observation


class WallAwareApproach:
    """The approach planner's one-step lookahead with moves that take the robot centre out of the
    workspace ruled out (the approach planner works in the object's frame and does not see the
    walls; near them its best move can be a failure of the episode). Same ``predict`` API."""

    def __init__(self, approach_policy: Any) -> None:
        self.policy = approach_policy
        self.approach = approach_policy.approach  # the planner: ``at_target`` and ``q_values``
        self.act = "lookahead-walls"

    def __repr__(self) -> str:
        return f"WallAwareApproach({self.policy!r})"

    def predict(
        self, observation: Any, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> tuple[np.ndarray, Any]:
        obs = np.asarray(observation, dtype=np.float64)
        d = decode(obs)
        args = (d.robot_x, d.robot_y, d.robot_theta, d.object_x, d.object_y, d.goal_x, d.goal_y)
        q = np.array(self.approach.q_values(*args), dtype=np.float64)
        n, na = q.shape
        params = self.approach.problem.params
        motions = make_motions(params)
        rep = [np.repeat(v, na) for v in args[:5]]
        acts = np.tile(np.arange(na), n)
        rx1, ry1, _, _, _ = step_bodies(
            rep[0], rep[1], rep[2], rep[3], rep[4], motions[acts, 0], motions[acts, 1], params
        )
        leaves = np.asarray(outside_workspace(rx1, ry1, params)).reshape(n, na)
        q[leaves] += WALL_PENALTY
        actions = np.argmin(q + PREFERENCE_TIEBREAK * np.arange(na)[None, :], axis=1).astype(np.int64)
        return (actions.reshape(()) if obs.ndim == 1 else actions), state


WALL_PENALTY = 1e6  # [steps]: a move out of the workspace ends the episode
PREFERENCE_TIEBREAK = 1e-9  # equal values: the lower motion index


# -- names and variants ----------------------------------------------------------------------------------

# The planners' settings of each variant: the paper's discretization, and our best.
PAPER_SETTINGS: dict[str, Any] = {"scheme": "snap", "act": "cell"}
BEST_SETTINGS: dict[str, Any] = {"scheme": "interp", "act": "lookahead"}

REPUSH_POLICY_NAMES = (
    "repush",
    "fixed-10",
    "fixed-20",
    "push-only",
    "repush-best",
    "fixed-10-best",
    "fixed-20-best",
    "push-only-best",
)


# Any fixed threshold by name: "fixed-7.5" (the paper's discretization), "fixed-7.5-best" (ours) [deg].
MAX_FIXED_DEG = 90.0  # a larger threshold is push-only
FIXED_FAMILY = f"fixed-<deg>[-best] (0 < deg <= {MAX_FIXED_DEG:g}, plain decimals, no padding: 7.5, not 07.5 or 7.50)"
_FIXED_NAME = re.compile(r"fixed-([0-9]+(?:\.[0-9]+)?)(-best)?")


def _fixed_degrees(name: str) -> float | None:
    """phi_a [deg] of a valid ``fixed-<deg>[-best]`` name (one spelling per threshold), else None."""
    match = _FIXED_NAME.fullmatch(name)
    if match is None:
        return None
    deg = float(match.group(1))
    return deg if 0.0 < deg <= MAX_FIXED_DEG and match.group(1) == f"{deg:g}" else None


def is_repush_policy_name(name: str) -> bool:
    """A listed name (``REPUSH_POLICY_NAMES``) or a valid ``fixed-<deg>[-best]`` (``FIXED_FAMILY``)."""
    return name in REPUSH_POLICY_NAMES or _fixed_degrees(name) is not None


def _rule_name(name: str) -> tuple[str, bool]:
    if not is_repush_policy_name(name):
        raise ValueError(f"unknown re-push policy {name!r}; known: {list(REPUSH_POLICY_NAMES)} and {FIXED_FAMILY}")
    best = name.endswith("-best")
    return (name[: -len("-best")] if best else name), best


def fixed_threshold_name(phi_a: float, best: bool = True) -> str:
    """The policy name of the fixed threshold ``phi_a`` [rad], e.g. ``fixed-7.5-best`` (degrees
    to 6 significant digits; ValueError outside (0, 90] deg or below 1e-4 deg)."""
    deg = math.degrees(phi_a)
    name = f"fixed-{deg:g}" + ("-best" if best else "")
    if not is_repush_policy_name(name):
        raise ValueError(f"a fixed threshold must be in [1e-4, {MAX_FIXED_DEG:g}] deg, got {deg:g} deg")
    return name


def fixed_threshold(name: str) -> float:
    """phi_a [rad] of a ``fixed-<deg>[-best]`` name (ValueError if it is none)."""
    deg = _fixed_degrees(name)
    if deg is None:
        raise ValueError(f"{name!r} is not a fixed-threshold name: {FIXED_FAMILY}")
    return math.radians(deg)


def _planner_kwargs(best: bool, overrides: dict[str, Any]) -> dict[str, Any]:
    kwargs = dict(BEST_SETTINGS if best else PAPER_SETTINGS)
    kwargs.update(overrides)
    return kwargs


def _planner_identity(planner_policy: Any) -> dict[str, Any]:
    """What a planner policy's solved table is: its problem, scheme, act and a hash of its values."""
    planner = getattr(planner_policy, "approach", None) or getattr(planner_policy, "push", None)
    ident: dict[str, Any] = {"repr": type(planner_policy).__name__, "act": getattr(planner_policy, "act", None)}
    if planner is not None:
        problem: Any = getattr(planner, "problem", None)
        ident["problem"] = problem.describe() if hasattr(problem, "describe") else repr(problem)
        ident["scheme"] = getattr(planner, "scheme", None)
        values = getattr(planner, "values", None)
        if values is not None:
            ident["values_sha256"] = hashlib.sha256(np.ascontiguousarray(values).tobytes()).hexdigest()
    return ident


def _arrival_test(approach: Any) -> Callable[[np.ndarray], np.ndarray] | None:
    """The approach planner's own target test on observations, if it has one."""
    planner = getattr(approach, "approach", None)
    at_target = getattr(planner, "at_target", None)
    if at_target is None:
        return None

    def arrived(observations: np.ndarray) -> np.ndarray:
        d = decode(observations)
        return np.asarray(
            at_target(d.robot_x, d.robot_y, d.robot_theta, d.object_x, d.object_y, d.goal_x, d.goal_y), dtype=bool
        )

    return arrived


BEST_HORIZON = 5


def default_config(best: bool, push: Any, scenario: str = "paper", noise: NoiseConfig | None = None) -> RepushConfig:
    """The variant's re-push settings; the table's goal is the push planner's own in its absolute frame.

    Paper: r = the robot's distance, the approach error of Table 1's cells (+-5 mm, +-5 deg).
    Best: r = the object's distance (§5.2), the smaller error that an interpolated approach
    with lookahead leaves (half of it: +-2.5 mm, +-2.5 deg), and particle sets pushed
    ``BEST_HORIZON`` steps at a time under the world's noise (``noise``, default the scenario's:
    the particles then also express the slip and deflection of ``noisy``).
    """
    problem = getattr(getattr(push, "push", None), "problem", None)
    extra: dict[str, Any] = {}
    if getattr(problem, "frame", None) == "absolute":
        extra = {"goal": tuple(problem.goal), "r_max": 250.0}  # type: ignore[union-attr]
    if best:
        return RepushConfig(
            distance="object",
            approach_error=ApproachError(2.5, math.radians(2.5)),
            horizon=BEST_HORIZON,
            noise=SCENARIOS[scenario].noise if noise is None else noise,
            **extra,
        )
    return RepushConfig(**extra)


def make_repush_policy(
    name: str,
    scenario: str = "paper",
    make_planner: Callable[..., Any] | None = None,
    config: RepushConfig | None = None,
    noise: NoiseConfig | None = None,
    **planner_kwargs: Any,
) -> RepushPolicy:
    """The policy called ``name`` (``REPUSH_POLICY_NAMES``, or ``fixed-<deg>[-best]`` for any
    fixed threshold, e.g. ``fixed-7.5-best``) on ``scenario``.

    ``make_planner(kind, scenario, **kwargs)`` builds the approach and push planners (default:
    ``planners.make_policy``); ``planner_kwargs`` override the variant's planner settings
    (``scheme``, ``act``, grids: see ``planners``). ``noise``: the world's noise when it is not
    the scenario's (a noise sweep); the ``-best`` variants push their particles under it. The
    eq. 9 tables are cached on disk, keyed by the re-push settings and by the planners' problems
    and solved values.
    """
    rule_name, best = _rule_name(name)
    if config is not None and noise is not None:
        raise ValueError("make_repush_policy: give the noise in config, or noise without config, not both")
    if noise is not None and not isinstance(noise, NoiseConfig):
        raise TypeError(f"make_repush_policy: noise must be a NoiseConfig or None, got {noise!r}")
    if make_planner is None:
        import planners

        make_planner = getattr(planners, "make_policy")  # noqa: B009  (the planners' factory, defined there)
    kwargs = _planner_kwargs(best, planner_kwargs)
    approach = make_planner("approach", scenario, **kwargs)
    if (
        best
        and getattr(approach, "act", None) == "lookahead"
        and hasattr(getattr(approach, "approach", None), "q_values")
    ):
        approach = WallAwareApproach(approach)
    push = make_planner("push", scenario, **kwargs)
    config = config or default_config(best, push, scenario, noise)
    arrived = _arrival_test(approach)
    rule: Any
    if rule_name == "repush":
        key = {
            "version": CACHE_VERSION,
            "planners_code_version": PLANNERS_CODE_VERSION,
            "config": config.describe(),
            "planner_kwargs": {k: repr(v) for k, v in sorted(kwargs.items())},
            "scenario": scenario,
            "approach": _planner_identity(approach),
            "push": _planner_identity(push),
        }
        tables = cached_tables(
            key, lambda: build_tables(approach, push, config, arrived=arrived), kwargs.get("cache_dir")
        )
        rule = ValueThreshold(tables, config)
    elif rule_name == "push-only":
        rule = FixedThreshold(math.inf)
    else:
        rule = FixedThreshold(fixed_threshold(name))
    return RepushPolicy(approach, push, rule, config.backoff_steps, name, arrived=arrived)


def _register() -> None:
    """Add the re-push names to ``planners.make_policy`` (the planners load this module as a plugin)."""
    try:
        import planners
    except ImportError:  # pragma: no cover - the package is always there
        return
    register = getattr(planners, "register_policy", None)
    if register is None:
        return
    for policy_name in REPUSH_POLICY_NAMES:

        def factory(scenario: str = "paper", _name: str = policy_name, **kwargs: Any) -> RepushPolicy:
            return make_repush_policy(_name, scenario, **kwargs)

        register(policy_name, factory)
    register_family = getattr(planners, "register_policy_family", None)
    if register_family is not None:

        def family_factory(name: str, scenario: str = "paper", **kwargs: Any) -> RepushPolicy:
            return make_repush_policy(name, scenario, **kwargs)

        register_family("fixed-", FIXED_FAMILY, is_repush_policy_name, family_factory)


def write_figures(out: Path, policy: RepushPolicy, label: str | None = None, stem: str | None = None) -> list[Path]:
    """Fig. 8 (particles after an approach, pushed by the policy's push planner) and, for the
    value-based rule, Fig. 9 (the eq. 9 value map and threshold policy); PNGs in ``out`` named
    ``<stem>_particles.png`` and ``<stem>_value_map.png`` (stem: the label, file-safe)."""
    from pushenv.evaluation import figures

    label = label or policy.name
    safe = "".join(c if c.isalnum() or c in "-_" else "_" for c in (stem or label))
    paths = []
    config = policy.rule.config if isinstance(policy.rule, ValueThreshold) else RepushConfig()
    if isinstance(policy.rule, ValueThreshold):
        t = policy.rule.tables
        paths.append(
            figures.value_map_figure(
                t.r_grid,
                t.spread_grid,
                t.value,
                t.threshold_grid[t.best],
                Path(out) / f"{safe}_value_map.png",
                f"{label}: eq. 9 value and threshold (r = {config.distance}'s distance to the goal)",
            )
        )
    params = PhysicsParams()
    goal = config.goal if config.goal == (200.0, 200.0) else (200.0, 200.0)
    start = particles_after_approach(100, (98.3, 98.3), goal, config.approach_error, np.random.default_rng(0), params)
    pushed = push_particles(policy.push, start, 16, params, config.noise, np.random.default_rng(0))
    obj = np.stack([pushed.object_x, pushed.object_y], axis=-1)
    rob = np.stack([pushed.robot_x, pushed.robot_y], axis=-1)
    paths.append(
        figures.particles_figure(
            rob,
            obj,
            goal,
            Path(out) / f"{safe}_particles.png",
            f"{label}: 100 particles after an approach (+-{config.approach_error.position:g} mm), pushed 16 steps",
        )
    )
    return paths


_register()
