"""Particles: the object's position uncertainty after an approach, pushed forward (paper §4.2).

An approach planner on a grid reaches its pre-push pose only up to the grid's discretization
(Fig. 6): the robot ends anywhere within half a cell of it (``ApproachError``). A particle is
one such outcome: a full world state (robot pose, object, goal) simulated with the env's own
physics (``pushenv.world.world_step`` on arrays: one physics) while a push policy acts on it
through its ordinary ``predict``. How the particles spread while pushing (Fig. 8) is what the
re-push planner (``pushenv_planners.repush``) reasons about.

The angle that matters is the *deviation* psi: the object's bearing from the robot centre
relative to the goal's bearing from the robot centre. psi = 0 means robot, object and goal lie
on one line, the ideal push; a push that lets psi grow loses the object.

Units: mm, rad.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from pushenv.motions import make_motions
from pushenv.observation import PUSH, encode
from pushenv.physics import PhysicsParams, resolve_contact, wrap_angle
from pushenv.scenarios import NoiseConfig
from pushenv.world import noise_factors, world_step

__all__ = [
    "ApproachError",
    "Particles",
    "PUSH_REACH",
    "deviation",
    "in_push_reach",
    "particles_after_approach",
    "particles_at_deviation",
    "push_particles",
]


@dataclass(frozen=True)
class ApproachError:
    """Where an approach on a grid really ends: uniform within half a cell of the target pose.

    position: half the cell size in x and y [mm] (Table 1's 10 mm cells: 5 mm);
    heading: half the cell size in theta [rad] (Table 1's 10 deg cells: 5 deg).
    """

    position: float = 5.0
    heading: float = math.radians(5.0)

    def __post_init__(self) -> None:
        for name in ("position", "heading"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise ValueError(f"ApproachError.{name} must be a finite number >= 0, got {value!r}")


class Particles(NamedTuple):
    """World states of N particles; every field has shape (N,) [mm, rad]."""

    robot_x: np.ndarray
    robot_y: np.ndarray
    robot_theta: np.ndarray
    object_x: np.ndarray
    object_y: np.ndarray
    goal_x: np.ndarray
    goal_y: np.ndarray


def deviation(robot_x: Any, robot_y: Any, object_x: Any, object_y: Any, goal_x: Any, goal_y: Any) -> Any:
    """psi [rad] in [-pi, pi): the object's bearing from the robot minus the goal's bearing."""
    to_object = np.arctan2(np.asarray(object_y) - robot_y, np.asarray(object_x) - robot_x)
    to_goal = np.arctan2(np.asarray(goal_y) - robot_y, np.asarray(goal_x) - robot_x)
    return wrap_angle(to_object - to_goal)


PUSH_REACH = 2.0  # [mm]: a gap up to which a push goes on (the next step forward closes it)


def in_push_reach(
    robot_x: Any, robot_y: Any, robot_theta: Any, object_x: Any, object_y: Any, params: PhysicsParams
) -> Any:
    """True where a push goes on: the object within the push cone (|phi| <= push_half_angle) and
    at most ``PUSH_REACH`` [mm] from touching. The env's push flag asks for contact within 1e-6 mm,
    but a push step that noise deflects leaves the bodies some micrometres apart: no lost push."""
    dx, dy = np.asarray(object_x) - robot_x, np.asarray(object_y) - robot_y
    gap = np.hypot(dx, dy) - params.contact_distance
    phi = wrap_angle(np.arctan2(dy, dx) - robot_theta)
    return (gap <= PUSH_REACH) & (np.abs(phi) <= params.push_half_angle)


def particles_after_approach(
    n: int,
    obj: tuple[float, float],
    goal: tuple[float, float],
    error: ApproachError,
    rng: np.random.Generator,
    params: PhysicsParams,
) -> Particles:
    """Fig. 6: N outcomes of an approach to the pre-push pose behind ``obj`` (touching, facing the goal).

    The robot pose is the ideal one plus uniform errors within ``error``; where the error
    would make the bodies overlap, the contact rule moves the object out (the physics of the
    step that ended the approach).
    """
    ux, uy = goal[0] - obj[0], goal[1] - obj[1]
    norm = math.hypot(ux, uy)
    heading = math.atan2(uy, ux)
    back = params.contact_distance
    rx = obj[0] - back * ux / norm + rng.uniform(-error.position, error.position, n)
    ry = obj[1] - back * uy / norm + rng.uniform(-error.position, error.position, n)
    th = wrap_angle(heading + rng.uniform(-error.heading, error.heading, n))
    ox, oy = resolve_contact(rx, ry, np.full(n, float(obj[0])), np.full(n, float(obj[1])), params)
    return Particles(rx, ry, th, ox, oy, np.full(n, float(goal[0])), np.full(n, float(goal[1])))


def particles_at_deviation(
    psi: np.ndarray,
    robot: tuple[float, float],
    goal: tuple[float, float],
    params: PhysicsParams,
    heading_offset: np.ndarray | float = 0.0,
) -> Particles:
    """Particles with the robot at ``robot`` facing the goal (plus ``heading_offset`` [rad]) and the
    object touching it at deviation ``psi`` [rad] (array (N,)): the states (r, psi) of eq. 9."""
    psi = np.asarray(psi, dtype=np.float64)
    n = psi.shape[0]
    to_goal = math.atan2(goal[1] - robot[1], goal[0] - robot[0])
    rx, ry = np.full(n, float(robot[0])), np.full(n, float(robot[1]))
    d = params.contact_distance
    ox, oy = rx + d * np.cos(to_goal + psi), ry + d * np.sin(to_goal + psi)
    th = wrap_angle(to_goal + np.broadcast_to(np.asarray(heading_offset, dtype=np.float64), (n,)))
    return Particles(rx, ry, th, ox, oy, np.full(n, float(goal[0])), np.full(n, float(goal[1])))


class PushPaths(NamedTuple):
    """Particles over T steps: arrays of shape (T + 1, N); ``active`` False once an episode ended."""

    robot_x: np.ndarray
    robot_y: np.ndarray
    robot_theta: np.ndarray
    object_x: np.ndarray
    object_y: np.ndarray
    pushing: np.ndarray  # the push goes on after the step (``in_push_reach``)
    success: np.ndarray
    active: np.ndarray


def push_particles(
    policy: Any,
    particles: Particles,
    steps: int,
    params: PhysicsParams,
    noise: NoiseConfig | None = None,
    rng: np.random.Generator | None = None,
) -> PushPaths:
    """Push every particle ``steps`` times with ``policy.predict`` on its observation (mode push).

    A particle stops (its state frozen) once its object is in the goal or a body left the
    workspace. Vectorized: one ``predict`` and one ``world_step`` per step for all particles.
    With ``noise`` (the env's wheel slip and push deflection, docs/model.md "Noise") every
    particle draws its own noise each step from ``rng`` (default: seeded 0), as ``pushenv.world``
    applies it.
    """
    motions = make_motions(params)
    generator = rng if rng is not None else np.random.default_rng(0)
    p = particles
    n = p.robot_x.shape[0]
    rx, ry, th, ox, oy = (np.array(a, dtype=np.float64) for a in p[:5])
    gx, gy = p.goal_x, p.goal_y
    mode = np.full(n, PUSH, dtype=np.int64)
    active = np.ones(n, dtype=bool)
    success = np.zeros(n, dtype=bool)
    pushing = np.ones(n, dtype=bool)
    history = [(rx, ry, th, ox, oy, pushing, success, active)]
    episode_start = np.ones(n, dtype=bool)
    state: Any = None
    for _ in range(steps):
        obs = encode(rx, ry, th, ox, oy, gx, gy, mode, np.float64)  # the particles' exact state, not rounded
        actions, state = policy.predict(obs, state=state, episode_start=episode_start, deterministic=True)
        episode_start = np.zeros(n, dtype=bool)
        actions = np.asarray(actions, dtype=np.int64).reshape(n)
        omega_l, omega_r = motions[actions, 0], motions[actions, 1]
        slide: Any = 0.0
        if noise is not None and noise.enabled:
            z = generator.standard_normal((3, n))
            slip_l, slip_r, slide = noise_factors(z[0], z[1], z[2], noise)
            omega_l, omega_r = omega_l * slip_l, omega_r * slip_r
        r = world_step(rx, ry, th, ox, oy, gx, gy, mode, omega_l, omega_r, params, slide)
        keep = ~active
        rx, ry, th = (np.where(keep, old, new) for old, new in ((rx, r.robot_x), (ry, r.robot_y), (th, r.robot_theta)))
        ox, oy = np.where(keep, ox, r.object_x), np.where(keep, oy, r.object_y)
        mode = np.where(keep, mode, r.mode)
        pushing = np.where(
            keep, pushing, in_push_reach(r.robot_x, r.robot_y, r.robot_theta, r.object_x, r.object_y, params)
        )
        success = success | (active & r.success)
        active = active & ~(r.success | r.failure)
        history.append((rx, ry, th, ox, oy, pushing, success, active))
    stacked = [np.stack(column) for column in zip(*history)]
    return PushPaths(*stacked)
