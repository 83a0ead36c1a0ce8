"""Scenarios: how an episode starts, and how noisy the world is (docs/model.md).

A scenario is data: a name, a noise level and a sampling function that draws the start from the
env's generator. ``paper`` is §5.1 of the paper, ``random`` a solvable random start, ``noisy``
``random`` with slip. Every sampler takes an ``np.random.Generator``: no other randomness.

Every start, sampled or given by reset options, passes ``check_start``: each centre inside the
workspace (the test a fixed option gets from ``validate_options``), the bodies not overlapping,
the object not in the goal.
"""

from __future__ import annotations

import ctypes
import math
from collections.abc import Callable, Collection, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pushenv._start_kernels import pre_push_point as _pre_push_point
from pushenv._start_kernels import random_starts as _random_starts
from pushenv.params import NoiseConfig, PhysicsParams
from pushenv.physics import object_in_goal, outside_workspace

Pose = tuple[float, float, float]  # (x [mm], y [mm], theta [rad])
Point = tuple[float, float]  # (x [mm], y [mm])


@dataclass(frozen=True)
class Start:
    """Initial robot pose, object centre and goal centre of an episode."""

    robot: Pose
    object: Point
    goal: Point


Sampler = Callable[[np.random.Generator, Mapping[str, Any], PhysicsParams], Start]
# The starts of several generators at once, one row (robot x, y, theta, object x, y, goal x, y)
# per generator, each drawn as ``Sampler`` draws it.
RowSampler = Callable[[Sequence[np.random.Generator], Mapping[str, Any], PhysicsParams], np.ndarray]


@dataclass(frozen=True)
class Scenario:
    """A named start distribution with its noise level.

    ``sample_rows`` (optional) samples the starts of several generators in one call, each
    generator drawn from exactly as ``sample`` draws it (the vector env's resets use it).
    """

    name: str
    sample: Sampler = field(repr=False)
    noise: NoiseConfig = NoiseConfig()
    description: str = ""
    sample_rows: RowSampler | None = field(default=None, repr=False)

    def sample_many(
        self, rngs: Sequence[np.random.Generator], fixed: Mapping[str, Any], params: PhysicsParams
    ) -> np.ndarray:
        """(len(rngs), 7) starts, row j from ``rngs[j]``: ``sample_rows``, else ``sample`` per generator."""
        if self.sample_rows is not None:
            return self.sample_rows(rngs, fixed, params)
        starts = [self.sample(rng, fixed, params) for rng in rngs]
        return np.array([(*s.robot, *s.object, *s.goal) for s in starts], dtype=np.float64).reshape(-1, 7)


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


_FUNCTIONS: dict[type, int] = {}  # next_double's address per bit generator class of numpy's own
_NUMPY_BIT_GENERATORS = (np.random.PCG64, np.random.PCG64DXSM, np.random.MT19937, np.random.Philox, np.random.SFC64)


def _addresses(rngs: Sequence[np.random.Generator]) -> tuple[np.ndarray, np.ndarray]:
    """The generators' ``next_double`` and state addresses (``BitGenerator.ctypes``), as the
    compiled sampler takes them."""
    functions = np.empty(len(rngs), dtype=np.intp)
    states = np.empty(len(rngs), dtype=np.intp)
    for j, rng in enumerate(rngs):
        bits = rng.bit_generator
        interface = bits.ctypes
        kind = type(bits)
        function = _FUNCTIONS.get(kind)
        if function is None:
            address = ctypes.cast(interface.next_double, ctypes.c_void_p).value
            if not address:
                raise ValueError(f"the bit generator {kind.__name__} has no next_double function")
            function = address
            if kind in _NUMPY_BIT_GENERATORS:  # one C function per class: looked up once
                _FUNCTIONS[kind] = function
        functions[j], states[j] = function, interface.state_address
    return functions, states


def _random_rows(rngs: Sequence[np.random.Generator], fixed: Mapping[str, Any], params: PhysicsParams) -> np.ndarray:
    """Rejection sampling, one start per generator (``random_starts``, compiled); a constraint is
    imposed only where it involves a sampled part.

    Each try draws the k free coordinates (goal x, y, object x, y, robot x, y, theta, in that
    order) as one ``rng.random(k)`` would, and tests them with the compiled ``random_try``.
    """
    free_goal, free_object, free_robot = ("goal" not in fixed), ("object" not in fixed), ("robot" not in fixed)
    given: tuple[float, ...] = _NOTHING_FIXED
    if fixed:  # the fixed parts as a start (the free ones are placeholders)
        robot, obj = fixed.get("robot", (0.0, 0.0, 0.0)), fixed.get("object", (0.0, 0.0))
        given = tuple(map(float, (*robot, *obj, *fixed.get("goal", (0.0, 0.0)))))
    reach, size = float(params.contact_distance), float(params.workspace_size)
    functions, states = _addresses(rngs)
    out = np.empty((len(rngs), 7))
    bad = _random_starts(
        functions, states, free_goal, free_object, free_robot, given, RANDOM_LIMITS, reach, size, MAX_TRIES, out
    )
    if bad >= 0:
        raise ValueError(
            f"no solvable random start exists with the fixed options {sorted(fixed)}: "
            f"the object must be >= {MIN_OBJECT_GOAL} mm from the goal, the robot >= {MIN_GAP} mm from "
            "the object, and the pre-push pose inside the workspace"
        )
    return out


def _sample_random(rng: np.random.Generator, fixed: Mapping[str, Any], params: PhysicsParams) -> Start:
    """One random start from ``rng`` (``_random_rows`` of one generator)."""
    s = _random_rows((rng,), fixed, params)[0].tolist()
    return Start(robot=(s[0], s[1], s[2]), object=(s[3], s[4]), goal=(s[5], s[6]))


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
        sample_rows=_random_rows,
    ),
    "noisy": Scenario(
        "noisy",
        _sample_random,
        NOISY_DEFAULT,
        description="random, with 5 % wheel slip and 5 deg push deflection (std, per step)",
        sample_rows=_random_rows,
    ),
}


def get_scenario(name: str) -> Scenario:
    """The scenario called ``name``; ValueError listing the known ones otherwise."""
    try:
        return SCENARIOS[name]
    except (KeyError, TypeError):
        raise ValueError(f"unknown scenario {name!r}; choose one of {sorted(SCENARIOS)}") from None


# -- the start check ---------------------------------------------------------------------------

RESET_OPTIONS = ("robot", "object", "goal")


def _finite_tuple(name: str, value: Any, size: int) -> tuple[float, ...]:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError, OverflowError):  # OverflowError: an int past float's range (10**400)
        raise ValueError(f"reset option {name!r} must be {size} numbers, got {repr(value)[:80]}") from None
    if arr.shape != (size,):
        raise ValueError(f"reset option {name!r} must have shape ({size},), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"reset option {name!r} must be finite, got {value!r}")
    return tuple(float(v) for v in arr)


def validate_options(options: Mapping[str, Any] | None, params: PhysicsParams) -> dict[str, Any]:
    """Check ``reset`` options; return the fixed parts as float tuples. ValueError names the option."""
    if options is None:
        return {}
    if not isinstance(options, Mapping):
        raise ValueError(f"reset options must be a dict, got {type(options).__name__}")
    unknown = sorted(set(options) - set(RESET_OPTIONS), key=repr)  # keys of any type, e.g. {1: ..., "x": ...}
    if unknown:
        raise ValueError(f"unknown reset option(s) {unknown}; known: {list(RESET_OPTIONS)}")
    fixed: dict[str, Any] = {}
    for name, n in (("robot", 3), ("object", 2), ("goal", 2)):
        if name not in options or options[name] is None:
            continue
        value = _finite_tuple(name, options[name], n)
        if outside_workspace(value[0], value[1], params):
            raise ValueError(f"reset option {name!r} = {value[:2]} lies outside the workspace {_square(params)}")
        fixed[name] = value
    return fixed


def _square(params: PhysicsParams) -> str:
    return f"[0, {params.workspace_size}]^2 mm"


def check_start(start: Start, params: PhysicsParams, fixed: Collection[str] = RESET_OPTIONS) -> None:
    """ValueError if a centre lies outside the workspace, the bodies overlap (by more than the
    contact tolerance) or the object starts in the goal. The message names the reset options:
    ``fixed`` are the parts the options gave (all, by default); a sampled part outside the
    workspace is reported with the options it was placed from."""
    centres = {"robot": start.robot[:2], "object": start.object, "goal": start.goal}
    for name, (x, y) in centres.items():
        if not outside_workspace(x, y, params):
            continue
        if name in fixed:
            raise ValueError(f"reset option {name!r} = {(x, y)} lies outside the workspace {_square(params)}")
        given = sorted(set(fixed) & set(RESET_OPTIONS))
        cause = f"it was placed from the reset option(s) {given}; choose them farther from the walls" if given else (
            "the scenario's sampler placed it there"
        )  # fmt: skip
        raise ValueError(f"the sampled {name} centre {(x, y)} lies outside the workspace {_square(params)}: {cause}")
    (rx, ry, _), (ox, oy), (gx, gy) = start.robot, start.object, start.goal
    dx, dy = ox - rx, oy - ry
    dist = math.sqrt(dx * dx + dy * dy)
    if dist < params.contact_distance - params.contact_tolerance:
        raise ValueError(
            f"reset options 'robot' and 'object' overlap: centres {dist:.3f} mm apart, "
            f"they need at least {params.contact_distance} mm"
        )
    if object_in_goal(ox, oy, gx, gy, params):
        raise ValueError("reset options 'object' and 'goal': the object starts inside the goal square")
