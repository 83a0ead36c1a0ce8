"""The planner names of ``pushenv_planners.make_policy``: a static table of names and factories.

Listed names: ``"approach"``, ``"push"``, ``"approach-push"`` (``pushenv_planners.loading``) and the
re-push policies ``REPUSH_POLICY_NAMES`` (``pushenv_planners.repush``). A family covers names a list
cannot hold: ``fixed-<deg>[-best]``, any fixed re-push threshold. ``register_policy`` and
``register_policy_family`` add more at run time (tests, experiments).
"""

from __future__ import annotations

from collections.abc import Callable
from functools import partial
from typing import Any, NamedTuple

from pushenv_planners.loading import approach_policy, approach_push_policy, push_policy
from pushenv_planners.repush.factory import make_repush_policy
from pushenv_planners.repush.names import FIXED_FAMILY, REPUSH_POLICY_NAMES, is_repush_policy_name

__all__ = [
    "is_policy_name",
    "make_policy",
    "policy_families",
    "policy_family",
    "policy_names",
    "register_policy",
    "register_policy_family",
]


class Family(NamedTuple):
    describe: str  # how its names look, for messages
    matches: Callable[[str], bool]
    factory: Callable[..., Any]  # factory(name, scenario=..., **kwargs)


def _fixed_family_factory(name: str, scenario: str = "paper", **kwargs: Any) -> Any:
    return make_repush_policy(name, scenario, **kwargs)


_FACTORIES: dict[str, Callable[..., Any]] = {
    "approach": approach_policy,
    "push": push_policy,
    "approach-push": approach_push_policy,
    **{name: partial(make_repush_policy, name) for name in REPUSH_POLICY_NAMES},
}
_FAMILIES: dict[str, Family] = {"fixed-": Family(FIXED_FAMILY, is_repush_policy_name, _fixed_family_factory)}


def register_policy(name: str, factory: Callable[..., Any]) -> None:
    """Make ``make_policy(name, scenario, **kwargs)`` call ``factory(scenario=scenario, **kwargs)``."""
    if not isinstance(name, str) or not name:
        raise ValueError(f"policy name must be a non-empty string, got {name!r}")
    _FACTORIES[name] = factory


def register_policy_family(
    prefix: str, describe: str, matches: Callable[[str], bool], factory: Callable[..., Any]
) -> None:
    """Names a list cannot hold (such as the re-push planner's ``fixed-<deg>[-best]``).

    ``make_policy(name, ...)`` calls ``factory(name, scenario=scenario, **kwargs)`` for a name
    that ``matches(name)``. Names starting with ``prefix`` belong to the family: one that does
    not match gets the family's ``describe`` (how its names look) in the error.
    """
    _FAMILIES[prefix] = Family(describe, matches, factory)


def policy_families() -> list[str]:
    """How the families' names look (e.g. ``"fixed-<deg>[-best] ..."``)."""
    return [family.describe for family in _FAMILIES.values()]


def policy_family(name: str) -> str | None:
    """The ``describe`` of the family whose prefix ``name`` has (valid name or not), else None."""
    return next((family.describe for prefix, family in _FAMILIES.items() if name.startswith(prefix)), None)


def is_policy_name(name: str) -> bool:
    """Whether ``make_policy`` knows ``name`` (a listed name or one of a family)."""
    return name in _FACTORIES or any(family.matches(name) for family in _FAMILIES.values())


def policy_names() -> list[str]:
    """Every listed name ``make_policy`` accepts (the families' names come on top)."""
    return sorted(_FACTORIES)


def make_policy(name: str, scenario: str = "paper", **kwargs: Any) -> Any:
    """A planner policy by name (see ``planners``); ValueError listing the names otherwise."""
    if name in _FACTORIES:
        return _FACTORIES[name](scenario=scenario, **kwargs)
    for family in _FAMILIES.values():
        if family.matches(name):
            return family.factory(name, scenario=scenario, **kwargs)
    families = "".join(f" or {family.describe}" for family in _FAMILIES.values())
    raise ValueError(f"unknown planner {name!r}; choose one of {sorted(_FACTORIES)}{families}")
