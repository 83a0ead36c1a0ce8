"""The re-push policies' names: the listed variants and the ``fixed-<deg>[-best]`` family.

Each name is a threshold rule ("repush": eq. 9's; "fixed-<deg>": a fixed phi_a; "push-only":
never) over one of three variants of the planners (``VARIANTS``, by suffix): the paper's
discretization in the paper's frame (no suffix: Table 1's grids in the workspace, the approach
knowing the walls), the paper's discretization with the approach in the object's frame
(``-object-frame``), or our settings (``-best``).
"""

from __future__ import annotations

import math
import re
from typing import Any

__all__ = [
    "BEST_SETTINGS",
    "FIXED_FAMILY",
    "MAX_FIXED_DEG",
    "MIN_FIXED_DEG",
    "PAPER_SETTINGS",
    "REPUSH_POLICY_NAMES",
    "VARIANTS",
    "fixed_degrees",
    "fixed_threshold",
    "fixed_threshold_name",
    "is_repush_policy_name",
    "planner_kwargs",
    "rule_name",
    "variant_suffix",
]

# The planners' settings of each variant: the paper's discretization, and our best.
PAPER_SETTINGS: dict[str, Any] = {"scheme": "snap", "act": "cell"}
BEST_SETTINGS: dict[str, Any] = {"scheme": "interp", "act": "lookahead"}

# The variants by name suffix: the paper's frame, the object-frame approach, our settings.
VARIANTS = {"": "paper", "-object-frame": "object-frame", "-best": "best"}
_RULES = ("repush", "fixed-10", "fixed-20", "push-only")
REPUSH_POLICY_NAMES = tuple(f"{rule}{suffix}" for suffix in VARIANTS for rule in _RULES)


# Any fixed threshold by name: "fixed-7.5" (the paper's frame), "fixed-7.5-object-frame",
# "fixed-7.5-best" (ours) [deg].
MAX_FIXED_DEG = 90.0  # a larger threshold is push-only
MIN_FIXED_DEG = 1e-4  # a smaller one has no plain-decimal name (%g writes 1e-05)
FIXED_FAMILY = (
    f"fixed-<deg>[-object-frame|-best] ({MIN_FIXED_DEG:g} <= deg <= {MAX_FIXED_DEG:g}, plain decimals, no padding: "
    "7.5, not 07.5 or 7.50)"
)
_FIXED_NAME = re.compile(r"fixed-([0-9]+(?:\.[0-9]+)?)(-best|-object-frame)?")


def fixed_degrees(text: str) -> float:
    """The threshold [deg] that ``text`` spells (``"7.5"``: the ``<deg>`` of ``fixed-<deg>[-best]``,
    one spelling per threshold); ValueError naming the rule otherwise."""
    if re.fullmatch(r"[0-9]+(?:\.[0-9]+)?", text):
        deg = float(text)
        if 0.0 < deg <= MAX_FIXED_DEG and text == f"{deg:g}":
            return deg
    raise ValueError(f"{text!r} is no threshold in degrees: {FIXED_FAMILY}")


def _fixed_degrees(name: str) -> float | None:
    """phi_a [deg] of a valid ``fixed-<deg>[-best]`` name (one spelling per threshold), else None."""
    match = _FIXED_NAME.fullmatch(name)
    if match is None:
        return None
    try:
        return fixed_degrees(match.group(1))
    except ValueError:
        return None


def is_repush_policy_name(name: str) -> bool:
    """A listed name (``REPUSH_POLICY_NAMES``) or a valid ``fixed-<deg>[-best]`` (``FIXED_FAMILY``)."""
    return name in REPUSH_POLICY_NAMES or _fixed_degrees(name) is not None


def rule_name(name: str) -> tuple[str, str]:
    """(the rule's name, the variant: "paper", "object-frame" or "best") of a re-push policy name;
    ValueError if it is none."""
    if not is_repush_policy_name(name):
        raise ValueError(f"unknown re-push policy {name!r}; known: {list(REPUSH_POLICY_NAMES)} and {FIXED_FAMILY}")
    for suffix, variant in VARIANTS.items():
        if suffix and name.endswith(suffix):
            return name[: -len(suffix)], variant
    return name, "paper"


def variant_suffix(variant: str) -> str:
    """The name suffix of a variant (``VARIANTS``' values: "paper", "object-frame", "best");
    ValueError naming the known ones otherwise."""
    for suffix, known in VARIANTS.items():
        if known == variant:
            return suffix
    raise ValueError(f"unknown planner variant {variant!r}; known: {list(VARIANTS.values())}")


def fixed_threshold_name(phi_a: float, variant: str = "best") -> str:
    """The policy name of the fixed threshold ``phi_a`` [rad] in ``variant`` ("best", "paper" or
    "object-frame"), e.g. ``fixed-7.5-best`` (degrees to 6 significant digits; ValueError outside
    (0, 90] deg, below 1e-4 deg or for an unknown variant; TypeError for a bool: a flag is no variant)."""
    if isinstance(variant, bool):
        raise TypeError(f"variant is a name ({list(VARIANTS.values())}), not a flag: got {variant!r}")
    suffix = variant_suffix(variant)
    deg = math.degrees(phi_a)
    name = f"fixed-{deg:g}{suffix}"
    if not is_repush_policy_name(name):
        raise ValueError(f"a fixed threshold must be in [{MIN_FIXED_DEG:g}, {MAX_FIXED_DEG:g}] deg, got {deg:g} deg")
    return name


def fixed_threshold(name: str) -> float:
    """phi_a [rad] of a ``fixed-<deg>[-best]`` name (ValueError if it is none)."""
    deg = _fixed_degrees(name)
    if deg is None:
        raise ValueError(f"{name!r} is not a fixed-threshold name: {FIXED_FAMILY}")
    return math.radians(deg)


def planner_kwargs(best: bool, overrides: dict[str, Any]) -> dict[str, Any]:
    """The planners' settings of the variant, with ``overrides`` on top."""
    kwargs = dict(BEST_SETTINGS if best else PAPER_SETTINGS)
    kwargs.update(overrides)
    return kwargs
