"""The planners' policy ids, registered in ``pushenv.policies`` (the ``pushenv.policies`` entry point).

- ``approach``, ``push``, ``approach-push``: the planners of §3 alone and composed
  (``pushenv_planners.loading``; keywords: ``scheme``, ``act``, grids, ``costs``, ``params``, ...);
- the re-push policies of §4.2 (``pushenv_planners.repush.factory.repush_policy``): ``repush``
  (eq. 9's threshold), ``fixed-10``, ``fixed-20`` (fixed thresholds [deg]), ``push-only`` (never),
  with the paper's discretization in the paper's frame (Table 1's grids in the workspace: the
  approach DP knows the walls), each also as ``<id>-object-frame`` (the paper's discretization
  with the approach in the object's frame) and with our settings as ``<id>-best``;
- the families ``fixed-<deg>``, ``fixed-<deg>-object-frame`` and ``fixed-<deg>-best``: any fixed
  threshold, e.g. ``fixed-7.5-best``.

The listed ids are registered in alphabetical order, the order of the comparison's rows.
"""

from __future__ import annotations

from typing import Any

from pushenv import policies

PLANNERS = "pushenv_planners.loading"
REPUSH = "pushenv_planners.repush.factory:repush_policy"
DEGREES = "pushenv_planners.repush.names:fixed_degrees"
REPUSH_CONTEXT = ("noise", "progress")  # the -best variants push their particles under the world's noise


def register_policies() -> None:
    """Register every planner id (called once by ``pushenv.policies`` through the entry point)."""
    basic = {
        "approach": ("approach_policy", "the approach planner alone (§3)"),
        "approach-push": ("approach_push_policy", "push in contact, approach (again) otherwise"),
        "push": ("push_policy", "the push planner alone (acts as if in push contact)"),
    }
    repush: dict[str, dict[str, Any]] = {
        "repush": {"rule": "repush"},
        "fixed-10": {"rule": "fixed", "deg": 10.0},
        "fixed-20": {"rule": "fixed", "deg": 20.0},
        "push-only": {"rule": "push-only"},
    }
    listed: dict[str, tuple[str, dict[str, Any], tuple[str, ...], str]] = {
        name: (f"{PLANNERS}:{factory}", {}, ("progress",), about) for name, (factory, about) in basic.items()
    }
    for name, settings in repush.items():
        listed[name] = (
            REPUSH,
            {**settings, "best": False, "approach_frame": "workspace"},
            REPUSH_CONTEXT,
            "re-push planner, the paper's discretization in the paper's frame (Table 2)",
        )
        listed[f"{name}-object-frame"] = (
            REPUSH,
            {**settings, "best": False, "approach_frame": "object"},
            REPUSH_CONTEXT,
            "re-push planner, the paper's discretization, approach in the object's frame",
        )
        listed[f"{name}-best"] = (REPUSH, {**settings, "best": True}, REPUSH_CONTEXT, "re-push planner, our settings")
    for name in sorted(listed):
        entry_point, kwargs, context, about = listed[name]
        policies.register(name, entry_point, context=context, description=about, **kwargs)
    families: tuple[tuple[str, dict[str, Any]], ...] = (
        ("", {"best": False, "approach_frame": "workspace"}),
        ("-object-frame", {"best": False, "approach_frame": "object"}),
        ("-best", {"best": True}),
    )
    for suffix, variant in families:
        policies.register(
            f"fixed-<deg>{suffix}",
            REPUSH,
            params={"deg": DEGREES},
            context=REPUSH_CONTEXT,
            # repush.names.MIN_FIXED_DEG and MAX_FIXED_DEG, as text: registering imports no planner code
            description="any fixed threshold [deg], 0.0001 <= deg <= 90, plain decimals (7.5, not 07.5 or 7.50)",
            rule="fixed",
            **variant,
        )
