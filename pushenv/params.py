"""The world model's parameters: frozen dataclasses, each field with its unit and valid range.

Every field is checked on construction: a value outside its range raises a ValueError naming the
field and the range. The ranges keep the model what ``docs/model.md`` describes and bound every
compiled loop (``PhysicsParams.max_substeps``).

``PhysicsParams`` is re-exported by ``pushenv.physics`` and ``NoiseConfig`` by
``pushenv.scenarios``; the reward's parameters are ``pushenv.world.RewardParams``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from functools import cached_property
from numbers import Real
from typing import Any

import numpy as np

from pushenv._kernels import KERNEL_CONSTANTS

DEFAULT_MAX_EPISODE_STEPS = 400  # step limit of the registered ids (TimeLimit) [steps]
SUBSTEP_TRAVEL_LIMIT = 4.0  # a step is cut into at most this many workspace sides / max_substep_travel [1]


def check_range(
    name: str,
    value: Any,
    low: float,
    high: float,
    *,
    open_low: bool = False,
    open_high: bool = False,
    unit: str = "",
    interval: str | None = None,
) -> float:
    """``value`` as a float if it is a finite real number in its range, else a ValueError naming
    the parameter and the range (``interval`` spells the range when the numbers would not)."""
    ok = isinstance(value, Real) and not isinstance(value, (bool, np.bool_)) and math.isfinite(value)
    if ok:
        ok = (low < value if open_low else low <= value) and (value < high if open_high else value <= high)
    if not ok:
        interval = interval or f"{'(' if open_low else '['}{low:g}, {high:g}{')' if open_high else ']'}"
        raise ValueError(f"{name} must be in {interval}{' ' + unit if unit else ''}, got {value!r}")
    return float(value)


@dataclass(frozen=True)
class PhysicsParams:
    """Physical constants of the world (paper §5.1). Ranges are inclusive unless marked open."""

    wheel_radius: float = 20.0  # R [mm], in [1, 1000]
    axle_length: float = 50.0  # L, distance between the wheels [mm], in [1, 1000]
    robot_radius: float = 25.0  # robot body disk, centred on the axle midpoint [mm], in [1, 1000]
    object_radius: float = 15.0  # pushed disk [mm], in [1, 1000]
    workspace_size: float = 250.0  # the workspace is [0, size] x [0, size] [mm], in [10, 10000]
    goal_size: float = 20.0  # side of the goal square (R_g of the paper) [mm], in (0, workspace_size]
    dt: float = 1.0  # duration of one env step [s], in [0.001, 1000]
    max_substep_travel: float = 0.5  # robot-centre travel per contact substep [mm], in [0.001, 1e6]
    contact_tolerance: float = 1e-6  # gap below which the bodies count as touching [mm], in [0, 1]
    push_half_angle: float = math.radians(30.0)  # |phi| limit of the push mode (Table 1) [rad], in (0, pi]

    def __post_init__(self) -> None:
        name = type(self).__name__
        for field in ("wheel_radius", "axle_length", "robot_radius", "object_radius"):
            check_range(f"{name}.{field}", getattr(self, field), 1.0, 1000.0, unit="mm")
        check_range(f"{name}.workspace_size", self.workspace_size, 10.0, 10_000.0, unit="mm")
        size = float(self.workspace_size)
        check_range(f"{name}.goal_size", self.goal_size, 0.0, size, open_low=True, unit="mm",
                    interval=f"(0, workspace_size = {size:g}]")  # fmt: skip
        check_range(f"{name}.dt", self.dt, 1e-3, 1000.0, unit="s")
        check_range(f"{name}.max_substep_travel", self.max_substep_travel, 1e-3, 1e6, unit="mm")
        check_range(f"{name}.contact_tolerance", self.contact_tolerance, 0.0, 1.0, unit="mm")
        check_range(f"{name}.push_half_angle", self.push_half_angle, 0.0, math.pi, open_low=True, unit="rad",
                    interval="(0, pi]")  # fmt: skip

    @property
    def contact_distance(self) -> float:
        """Centre distance at which robot and object touch [mm]."""
        return self.robot_radius + self.object_radius

    @property
    def max_substeps(self) -> int:
        """The most contact substeps of one step: a step whose robot centre travels farther than
        ``SUBSTEP_TRAVEL_LIMIT`` workspace sides (no motion of the table does, with any noise in
        its range) takes this many longer substeps. It bounds the compiled step's loop."""
        return math.ceil(SUBSTEP_TRAVEL_LIMIT * self.workspace_size / self.max_substep_travel)

    def as_dict(self) -> dict[str, float]:
        """The constants by name (``env.unwrapped.params`` is this object)."""
        return {f.name: float(getattr(self, f.name)) for f in fields(self)}

    @cached_property
    def kernel_constants(self) -> tuple[float, ...]:
        """The constants as the compiled kernels take them, in the order of ``KERNEL_CONSTANTS``."""
        values = {
            "wheel_radius": float(self.wheel_radius),
            "axle_length": float(self.axle_length),
            "dt": float(self.dt),
            "max_substep_travel": float(self.max_substep_travel),
            "contact_tolerance": float(self.contact_tolerance),
            "contact_distance": float(self.contact_distance),
            "touch_distance": float(self.contact_distance + self.contact_tolerance),
            "cos_push_half_angle": math.cos(self.push_half_angle),
            "goal_half_size": 0.5 * self.goal_size,
            "workspace_size": float(self.workspace_size),
            "max_substeps": float(self.max_substeps),
        }
        return tuple(values[name] for name in KERNEL_CONSTANTS)


@dataclass(frozen=True)
class NoiseConfig:
    """Per-step noise of the world (beyond the paper, docs/model.md). Zero means the paper's model.

    wheel_slip_std: std of the relative error of each wheel speed, drawn per wheel and step
        [1: 0.05 is 5 % of the commanded speed], in [0, 1].
    push_deflection_std: std of the angle [rad] by which a step's push deflects the object from
        the line of centres, drawn per step (as friction at the contact would), in [0, pi/4).
    """

    wheel_slip_std: float = 0.0
    push_deflection_std: float = 0.0

    def __post_init__(self) -> None:
        check_range("NoiseConfig.wheel_slip_std", self.wheel_slip_std, 0.0, 1.0)
        check_range("NoiseConfig.push_deflection_std", self.push_deflection_std, 0.0, math.pi / 4, open_high=True,
                    unit="rad", interval="[0, pi/4)")  # fmt: skip

    @property
    def enabled(self) -> bool:
        return self.wheel_slip_std > 0 or self.push_deflection_std > 0
