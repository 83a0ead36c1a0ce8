"""Scenarios: how an episode starts, and how noisy the world is (SPEC §2).

A scenario is data: a name, a noise level and a sampling function that draws the start from the
env's generator. ``paper`` is §5.1 of the paper, ``random`` a solvable random start, ``noisy``
``random`` with slip. Every sampler takes an ``np.random.Generator``: no other randomness.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pushenv.physics import PhysicsParams

Pose = tuple[float, float, float]  # (x [mm], y [mm], theta [rad])
Point = tuple[float, float]  # (x [mm], y [mm])


@dataclass(frozen=True)
class Start:
    """Initial robot pose, object centre and goal centre of an episode."""

    robot: Pose
    object: Point
    goal: Point


@dataclass(frozen=True)
class NoiseConfig:
    """Per-step noise of the world (SPEC §1, beyond the paper). Zero means the paper's model.

    wheel_slip_std: std of the relative error of each wheel speed, drawn per wheel and step
        [dimensionless: 0.05 is 5 % of the commanded speed].
    push_deflection_std: std of the angle [rad] by which a step's push deflects the object from
        the line of centres, drawn per step (as friction at the contact would).
    """

    wheel_slip_std: float = 0.0
    push_deflection_std: float = 0.0

    def __post_init__(self) -> None:
        for name in ("wheel_slip_std", "push_deflection_std"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
        if self.push_deflection_std >= math.pi / 4:
            raise ValueError(f"push_deflection_std must be below pi/4 rad, got {self.push_deflection_std!r}")

    @property
    def enabled(self) -> bool:
        return self.wheel_slip_std > 0 or self.push_deflection_std > 0


Sampler = Callable[[np.random.Generator, Mapping[str, Any], PhysicsParams], Start]


@dataclass(frozen=True)
class Scenario:
    """A named start distribution with its noise level."""

    name: str
    sample: Sampler = field(repr=False)
    noise: NoiseConfig = NoiseConfig()
    description: str = ""


# -- paper (§5.1) -----------------------------------------------------------------------------

PAPER_ROBOT: Pose = (70.0, 70.0, math.radians(45.0))
PAPER_GOAL: Point = (200.0, 200.0)
PAPER_PHI0_RANGE = math.radians(10.0)  # a reset without options draws phi_0 in +-10 deg [rad]
PAPER_PROTOCOL_PHI0 = tuple(math.radians(d) for d in range(-10, 11))  # Table 2: 21 episodes


def object_ahead(robot: Pose, phi0: float, params: PhysicsParams) -> Point:
    """Object centre touching the robot at relative angle ``phi0`` [rad] from its heading."""
    x, y, theta = robot
    d = params.contact_distance
    return (x + d * math.cos(theta + phi0), y + d * math.sin(theta + phi0))


def paper_start(phi0: float, params: PhysicsParams | None = None) -> dict[str, Any]:
    """Reset options of the paper's §5.1 start with the object at ``phi0`` [rad]."""
    params = params or PhysicsParams()
    return {"robot": PAPER_ROBOT, "object": object_ahead(PAPER_ROBOT, phi0, params), "goal": PAPER_GOAL}


def _sample_paper(rng: np.random.Generator, fixed: Mapping[str, Any], params: PhysicsParams) -> Start:
    robot = fixed.get("robot", PAPER_ROBOT)
    phi0 = float(rng.uniform(-PAPER_PHI0_RANGE, PAPER_PHI0_RANGE))
    obj = fixed.get("object", object_ahead(robot, phi0, params))
    return Start(robot=robot, object=obj, goal=fixed.get("goal", PAPER_GOAL))


# -- random ----------------------------------------------------------------------------------

ROBOT_MARGIN = 25.0  # robot centre at least this far inside the walls [mm]
OBJECT_MARGIN = 30.0  # object centre at least this far inside the walls [mm]
GOAL_MARGIN = 20.0  # goal centre at least this far inside the walls [mm]
MIN_OBJECT_GOAL = 50.0  # object centre at least this far from the goal centre [mm]
MIN_GAP = 10.0  # robot and object at least this far apart (surface to surface) [mm]
MAX_TRIES = 10_000


def pre_push_pose(obj: Point, goal: Point, params: PhysicsParams, standoff: float = 0.0) -> Pose:
    """The pose behind the object on the goal-object line, facing the goal (§3.2).

    ``standoff`` [mm] is the gap left between the bodies (0: touching).
    """
    ux, uy = goal[0] - obj[0], goal[1] - obj[1]
    norm = math.sqrt(ux * ux + uy * uy)
    ux, uy = ux / norm, uy / norm
    back = params.contact_distance + standoff
    return (obj[0] - back * ux, obj[1] - back * uy, math.atan2(uy, ux))


def _inside(point: Point, margin: float, params: PhysicsParams) -> bool:
    hi = params.workspace_size - margin
    return margin <= point[0] <= hi and margin <= point[1] <= hi


def _uniform_point(draws: Iterator[float], margin: float, params: PhysicsParams) -> Point:
    """A point uniform in the workspace shrunk by ``margin``, from two draws in [0, 1)."""
    lo, hi = margin, params.workspace_size - margin
    return (lo + (hi - lo) * next(draws), lo + (hi - lo) * next(draws))


def _distance(a: tuple[float, ...], b: tuple[float, ...]) -> float:
    return math.sqrt((a[0] - b[0]) ** 2 + (a[1] - b[1]) ** 2)


def _sample_random(rng: np.random.Generator, fixed: Mapping[str, Any], params: PhysicsParams) -> Start:
    """Rejection sampling; a constraint is imposed only where it involves a sampled part."""
    free = {name for name in ("robot", "object", "goal") if name not in fixed}
    n_draws = 2 * ("goal" in free) + 2 * ("object" in free) + 3 * ("robot" in free)
    for _ in range(MAX_TRIES):
        # One generator call per try; lo + (hi - lo) * u is exactly what rng.uniform(lo, hi)
        # computes, so the starts are those of one uniform() call per coordinate, only faster.
        draws = iter(rng.random(n_draws).tolist())
        goal = fixed["goal"] if "goal" in fixed else _uniform_point(draws, GOAL_MARGIN, params)
        obj = fixed["object"] if "object" in fixed else _uniform_point(draws, OBJECT_MARGIN, params)
        if "robot" in fixed:
            robot = fixed["robot"]
        else:
            rx, ry = _uniform_point(draws, ROBOT_MARGIN, params)
            robot = (rx, ry, -math.pi + (math.pi - -math.pi) * next(draws))
        if free & {"object", "goal"}:
            if _distance(obj, goal) < MIN_OBJECT_GOAL:
                continue
            if not _inside(pre_push_pose(obj, goal, params)[:2], ROBOT_MARGIN, params):
                continue
        if free & {"robot", "object"} and _distance(robot, obj) < params.contact_distance + MIN_GAP:
            continue
        return Start(robot=robot, object=obj, goal=goal)
    raise ValueError(
        f"no solvable random start exists with the fixed options {sorted(fixed)}: "
        f"the object must be >= {MIN_OBJECT_GOAL} mm from the goal, the robot >= {MIN_GAP} mm from "
        "the object, and the pre-push pose inside the workspace"
    )


NOISY_DEFAULT = NoiseConfig(wheel_slip_std=0.05, push_deflection_std=math.radians(5.0))

SCENARIOS: dict[str, Scenario] = {
    "paper": Scenario(
        "paper",
        _sample_paper,
        description="§5.1: robot (70, 70, 45 deg), object touching ahead at phi_0 in +-10 deg, goal (200, 200)",
    ),
    "random": Scenario(
        "random",
        _sample_random,
        description="robot pose, object and goal uniform with margins; needs approach and push",
    ),
    "noisy": Scenario(
        "noisy",
        _sample_random,
        NOISY_DEFAULT,
        description="random, with 5 % wheel slip and 5 deg push deflection (std, per step)",
    ),
}


def get_scenario(name: str) -> Scenario:
    """The scenario called ``name``; ValueError listing the known ones otherwise."""
    try:
        return SCENARIOS[name]
    except (KeyError, TypeError):
        raise ValueError(f"unknown scenario {name!r}; choose one of {sorted(SCENARIOS)}") from None
