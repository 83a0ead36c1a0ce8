"""Scenarios: how an episode starts, and how noisy the world is (SPEC §2).

A scenario is data: a name, a noise level and a sampling function that draws the start from the
env's generator. ``paper`` is §5.1 of the paper, ``random`` a solvable random start, ``noisy``
``random`` with slip. Every sampler takes an ``np.random.Generator``: no other randomness.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pushenv.physics import PhysicsParams, _pre_push_point, _random_try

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
    x, y, ux, uy = _pre_push_point(obj[0], obj[1], goal[0], goal[1], params.contact_distance + standoff)
    return (x, y, math.atan2(uy, ux))


# The random start's margins and distances, as _random_try takes them [mm].
RANDOM_LIMITS = (GOAL_MARGIN, OBJECT_MARGIN, ROBOT_MARGIN, MIN_OBJECT_GOAL, MIN_GAP)
_NOTHING_FIXED = (0.0,) * 7


def _sample_random(rng: np.random.Generator, fixed: Mapping[str, Any], params: PhysicsParams) -> Start:
    """Rejection sampling; a constraint is imposed only where it involves a sampled part.

    One generator call per try, ``rng.random(k)`` for the k free coordinates (goal x, y, object
    x, y, robot x, y, theta, in that order), tested by the compiled ``_random_try``.
    """
    free_goal, free_object, free_robot = ("goal" not in fixed), ("object" not in fixed), ("robot" not in fixed)
    n_draws = 2 * free_goal + 2 * free_object + 3 * free_robot
    given: tuple[float, ...] = _NOTHING_FIXED
    if fixed:  # the fixed parts as a start (the free ones are placeholders)
        robot, obj = fixed.get("robot", (0.0, 0.0, 0.0)), fixed.get("object", (0.0, 0.0))
        given = tuple(map(float, (*robot, *obj, *fixed.get("goal", (0.0, 0.0)))))
    k = params.kernel_constants
    for _ in range(MAX_TRIES):
        accepted, s = _random_try(rng.random(n_draws), free_goal, free_object, free_robot, given, RANDOM_LIMITS, k)
        if accepted:
            return Start(robot=(s[0], s[1], s[2]), object=(s[3], s[4]), goal=(s[5], s[6]))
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
