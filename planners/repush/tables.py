"""The re-push tables: eq. 9's arrays filled by pushing particles, solved, and cached.

``build_tables`` simulates, for every state (r_i, phi_j) of the grid, particles spread over
[-phi_j, phi_j] pushed by the push planner on the env's physics (``pushenv_planners.particles``), takes
the re-approach cost d(psi) from the approach planner (its values after backing off, or its
simulated steps: ``RepushConfig.reapproach``), and solves eq. 9 (``pushenv_planners.repush.eq9``).
``cached_tables`` stores the result in the planners' one cache (``pushenv_planners.cache``).

Units: mm, rad; costs in steps.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from pushenv.motions import BACKWARD, make_motions
from pushenv.observation import PUSH as ENV_PUSH
from pushenv.observation import encode
from pushenv.physics import PhysicsParams, step_bodies
from pushenv.world import world_step
from pushenv_planners.cache import cached_arrays
from pushenv_planners.particles import (
    Particles,
    PushPaths,
    deviation,
    particles_after_approach,
    particles_at_deviation,
    push_particles,
)
from pushenv_planners.repush.config import RepushConfig, goal_distance, robot_for_distance
from pushenv_planners.repush.eq9 import solve_eq9

__all__ = [
    "BACKWARD_STRAIGHT",
    "CACHE_VERSION",
    "RepushTables",
    "approach_spread",
    "build_tables",
    "cached_tables",
    "reapproach_costs",
    "reapproach_values",
    "transition_arrays",
]

BACKWARD_STRAIGHT = BACKWARD[len(BACKWARD) // 2]  # motion index: straight back, one step
CACHE_VERSION = 9  # bump whenever the tables' model or solver changes (the planners' CODE_VERSION is in the key too)
REAPPROACH_PSI = np.radians(np.arange(0.0, 92.5, 5.0))  # |psi| nodes of the d(psi) table: 0, 5, ..., 90 deg [rad]
# The re-push state of the d(psi) table: robot here, facing the goal, the object touching it at +-psi [mm].
REAPPROACH_ROBOT = (100.0, 100.0)
REAPPROACH_GOAL = (200.0, 200.0)
SPREAD_SAMPLES = 2000  # particles after an approach from which phi_0 is measured
SPREAD_QUANTILE = 0.95  # phi_0: this quantile of their |psi|
SPREAD_OBJECT = (120.0, 120.0)  # object of those particles [mm] (goal: REAPPROACH_GOAL)
ANGLE_EPS = 1e-9  # [rad] rounding slack of the grid comparisons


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


def _reapproach_starts(psi_grid: np.ndarray, params: PhysicsParams) -> Particles:
    """Re-push states at |psi| = ``psi_grid`` on both sides: robot at ``REAPPROACH_ROBOT`` facing
    ``REAPPROACH_GOAL``, the object touching it at deviation +-psi."""
    return particles_at_deviation(np.concatenate([psi_grid, -psi_grid]), REAPPROACH_ROBOT, REAPPROACH_GOAL, params)


def reapproach_values(approach: Any, config: RepushConfig, params: PhysicsParams, psi_grid: np.ndarray) -> np.ndarray:
    """d(|psi|) [steps] as the approach planner values it: ``backoff_steps`` straight back from a
    re-push state, plus V_approach there (both sides averaged), capped at ``reapproach_cap``.

    ``approach``: the approach planner (``value(rx, ry, th, ox, oy, gx, gy)``)."""
    p = _reapproach_starts(psi_grid, params)
    motions = make_motions(params)
    back = np.full(p.robot_x.shape[0], BACKWARD_STRAIGHT)
    rx, ry, th, ox, oy = p.robot_x, p.robot_y, p.robot_theta, p.object_x, p.object_y
    for _ in range(config.backoff_steps):
        rx, ry, th, ox, oy = step_bodies(rx, ry, th, ox, oy, motions[back, 0], motions[back, 1], params)
    value = np.asarray(approach.value(rx, ry, th, ox, oy, p.goal_x, p.goal_y), dtype=np.float64)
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

    From a re-push state (``_reapproach_starts``; +psi and -psi averaged: the two sides), with
    the approach policy ``approach`` (``predict``). Capped at ``reapproach_cap``.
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
            obs = encode(rx, ry, th, ox, oy, gx, gy, mode, np.float64)  # the model's exact state, not rounded
            acts, state = approach.predict(obs, state=state, episode_start=np.full(n, t == config.backoff_steps))
            actions = np.asarray(acts, dtype=np.int64).reshape(n)
        r = world_step(rx, ry, th, ox, oy, gx, gy, mode, motions[actions, 0], motions[actions, 1], params)
        rx, ry, th, ox, oy, mode = r.robot_x, r.robot_y, r.robot_theta, r.object_x, r.object_y, r.mode
        at_target = r.mode == ENV_PUSH
        if arrived is not None:
            exact = encode(rx, ry, th, ox, oy, gx, gy, mode, np.float64)
            at_target = at_target | np.asarray(arrived(exact), dtype=bool)
        arrived_now = at_target & (t >= config.backoff_steps) & ~done
        steps[arrived_now] = t + 1
        done |= arrived_now | r.failure
        if done.all():
            break
    return 0.5 * (steps[: len(psi_grid)] + steps[len(psi_grid) :])


def approach_spread(config: RepushConfig, params: PhysicsParams) -> int:
    """Index of phi_0, the spread of |psi| that an approach leaves (Fig. 6), rounded up."""
    rng = np.random.default_rng(0)
    p = particles_after_approach(SPREAD_SAMPLES, SPREAD_OBJECT, REAPPROACH_GOAL, config.approach_error, rng, params)
    psi = np.abs(deviation(p.robot_x, p.robot_y, p.object_x, p.object_y, p.goal_x, p.goal_y))
    spread = float(np.quantile(psi, SPREAD_QUANTILE))
    return int(min(math.ceil(spread / config.spread_step - ANGLE_EPS), len(config.spread_grid) - 1))


def _state_particles(config: RepushConfig, params: PhysicsParams) -> Particles:
    """Every state's particles: for each r of the grid (robot on the diagonal, ``robot_for_distance``)
    and each spread phi_j, ``n_particles`` deviations evenly over [-phi_j, phi_j]; (K * M * N,)."""
    unit = np.linspace(-1.0, 1.0, config.n_particles)
    spreads = config.spread_grid
    parts = []
    for r in config.r_grid:
        robot = robot_for_distance(float(r), config, params)
        parts.append(particles_at_deviation((spreads[:, None] * unit[None, :]).ravel(), robot, config.goal, params))
    return Particles(*(np.concatenate([getattr(p, f) for p in parts]) for f in Particles._fields))


class _Outcomes(NamedTuple):
    """What the particles of every state did within the horizon; arrays of shape (K, M, N)."""

    psi0: np.ndarray  # |psi| at the start [rad]
    psi_end: np.ndarray  # |psi| when the particle stopped (or at the horizon) [rad]
    psi_h: np.ndarray  # |psi| at the horizon [rad]
    r_h: np.ndarray  # r at the horizon [mm]
    pushing: np.ndarray  # still pushing at the horizon, not in the goal
    lost: np.ndarray  # lost the push (or left the workspace) within the horizon
    steps: np.ndarray  # push steps taken (1..H)


def _outcomes(config: RepushConfig, particles: Particles, paths: PushPaths) -> _Outcomes:
    """Each particle stops at its first success or lost push (``in_push_reach``) within the horizon."""
    h = config.horizon
    shape = (len(config.r_grid), len(config.spread_grid), config.n_particles)
    gx, gy = particles.goal_x, particles.goal_y
    psi_t = np.abs(deviation(paths.robot_x, paths.robot_y, paths.object_x, paths.object_y, gx, gy))  # (H+1, P)
    r_t = goal_distance(config, paths.robot_x, paths.robot_y, paths.object_x, paths.object_y, gx, gy)
    success_t = paths.success[1:]
    lost_t = (~paths.pushing[1:] | ~paths.active[1:]) & ~success_t  # push lost, or left the workspace
    ended_t = success_t | lost_t
    ended = ended_t.any(axis=0)
    end_step = np.where(ended, ended_t.argmax(axis=0) + 1, h)  # steps taken (1..H)
    columns = np.arange(end_step.shape[0])
    success = ended & success_t[end_step - 1, columns]
    return _Outcomes(
        psi0=psi_t[0].reshape(shape),
        psi_end=psi_t[end_step, columns].reshape(shape),
        psi_h=psi_t[h].reshape(shape),
        r_h=r_t[h].reshape(shape),
        pushing=(~ended).reshape(shape),
        lost=(ended & ~success).reshape(shape),
        steps=end_step.reshape(shape).astype(np.float64),
    )


def _summarise(config: RepushConfig, o: _Outcomes, d_of: Callable[[np.ndarray], np.ndarray]) -> dict[str, np.ndarray]:
    """The (K, M, A) arrays of ``solve_eq9`` from the particles' outcomes, per threshold a."""
    k, m, n = o.psi0.shape
    d0 = d_of(o.psi0)
    d_end = d_of(o.psi_end)
    inside = o.psi0[:, :, None, :] <= config.threshold_grid[None, None, :, None] + ANGLE_EPS  # (K, M, A, N)
    cont_mask = inside & o.pushing[:, :, None, :]
    lost_in = inside & o.lost[:, :, None, :]
    frac = 1.0 / n
    out: dict[str, np.ndarray] = {
        "inside": inside.sum(axis=3) * frac,
        "steps": np.where(inside, o.steps[:, :, None, :], 0.0).sum(axis=3) * frac,
        "cont": cont_mask.sum(axis=3) * frac,
        "lost": lost_in.sum(axis=3) * frac,
        "outside_cost": np.where(~inside, d0[:, :, None, :], 0.0).sum(axis=3) * frac,
    }
    n_lost = lost_in.sum(axis=3)
    out["lost_cost"] = np.where(
        n_lost > 0, np.where(lost_in, d_end[:, :, None, :], 0.0).sum(axis=3) / np.maximum(n_lost, 1), 0.0
    )
    n_cont = cont_mask.sum(axis=3)
    spread_h = np.where(cont_mask, o.psi_h[:, :, None, :], 0.0).max(axis=3)
    r_mean = np.where(cont_mask, o.r_h[:, :, None, :], 0.0).sum(axis=3) / np.maximum(n_cont, 1)
    out["next_spread"] = np.clip(np.rint(spread_h / config.spread_step), 0, m - 1).astype(np.int64)
    out["next_r"] = np.clip(np.rint(r_mean / config.r_step), 0, k - 1).astype(np.int64)
    return out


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
    particles = _state_particles(config, params)
    paths = push_particles(push, particles, config.horizon, params, config.noise, np.random.default_rng(0))
    return _summarise(config, _outcomes(config, particles, paths), d_of)


def build_tables(
    approach: Any,
    push: Any,
    config: RepushConfig,
    params: PhysicsParams,
    arrived: Callable[[np.ndarray], np.ndarray] | None = None,
    approach_planner: Any = None,
) -> RepushTables:
    """Simulate the particles and the re-approaches, then solve eq. 9.

    ``approach``: the approach policy (``predict``: the simulated re-approach); ``approach_planner``:
    its planner (``value``: d(psi) from its values; default ``approach`` itself); ``push``: the push
    policy; ``arrived``: see ``RepushPolicy``.
    """
    psi_grid = REAPPROACH_PSI
    if config.reapproach == "values":
        valued = approach if approach_planner is None else approach_planner
        d_table = reapproach_values(valued, config, params, psi_grid)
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
        allowed=config.threshold_grid >= config.spread_grid[phi0] - ANGLE_EPS,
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


def cached_tables(
    key: dict[str, Any], build: Callable[[], RepushTables], root: str | Path | None = None
) -> RepushTables:
    """The tables for ``key`` from the planners' cache (``pushenv_planners.cache``), or built and stored.

    A file holding another key, none, a table too few, or failing its checksum is rebuilt.
    """
    arrays, _ = cached_arrays(
        "repush", {"repush_version": CACHE_VERSION, **key}, lambda: build().arrays(), root, RepushTables._fields
    )
    return RepushTables.from_arrays(arrays)
