"""The re-push planner of the paper's §4.2 (eq. 9), its fixed-threshold baselines, as policies.

While pushing, the object's deviation psi (``pushenv_planners.particles.deviation``: its bearing from
the robot relative to the goal's) tends to grow. Past a threshold phi_a it pays to stop, back
off and re-approach (Fig. 5, Fig. 7). The paper chooses phi_a by value iteration over states
(r_i, phi_j): distance to the goal r and *spread* phi of the object's deviation, the particles
of that state being spread uniformly over [-phi_j, phi_j] (Fig. 6): eq. 9.

Modules, one job each:

- ``eq9``: ``solve_eq9``, eq. 9 on arrays;
- ``config``: ``RepushConfig`` (everything that shapes the tables), the variants' defaults;
- ``tables``: ``build_tables`` (particles pushed on the env's physics, re-approach costs d(psi),
  then eq. 9) and ``cached_tables`` (through the planners' one cache, ``pushenv_planners.cache``);
- ``rules``: the threshold rules, eq. 9's (``ValueThreshold``) and fixed ones (``FixedThreshold``);
- ``policy``: ``RepushPolicy``, the mode machine of Fig. 5 with SB3's ``predict``;
- ``walls``: ``WallAwareApproach``, the ``-best`` variants' approach that avoids the walls;
- ``names``: the policy names (``REPUSH_POLICY_NAMES``, the ``fixed-<deg>[-best]`` family);
- ``factory``: ``repush_policy(scenario, rule=..., best=..., deg=...)`` (what the ids build) and
  ``make_repush_policy(name, ...)`` (the same by name);
- ``figures``: Fig. 8 and Fig. 9.

The ids reach ``pushenv.policies`` through ``pushenv_planners.registration``. Units: mm, rad; costs in steps.
"""

from __future__ import annotations

from pushenv_planners.repush.config import BEST_HORIZON, REAPPROACH_MODELS, RepushConfig, default_config
from pushenv_planners.repush.eq9 import solve_eq9
from pushenv_planners.repush.factory import make_repush_policy, repush_policy
from pushenv_planners.repush.figures import particles_data, value_map_data, write_figures
from pushenv_planners.repush.names import (
    BEST_SETTINGS,
    FIXED_FAMILY,
    MAX_FIXED_DEG,
    MIN_FIXED_DEG,
    PAPER_SETTINGS,
    REPUSH_POLICY_NAMES,
    VARIANTS,
    fixed_threshold,
    fixed_threshold_name,
    is_repush_policy_name,
    variant_suffix,
)
from pushenv_planners.repush.policy import PLAN_MODE_NAMES, STATE_SIZE, RepushPolicy
from pushenv_planners.repush.rules import FixedThreshold, ValueThreshold
from pushenv_planners.repush.tables import (
    BACKWARD_STRAIGHT,
    CACHE_VERSION,
    RepushTables,
    approach_spread,
    build_tables,
    cached_tables,
    reapproach_costs,
    reapproach_values,
    transition_arrays,
)
from pushenv_planners.repush.walls import WallAwareApproach

__all__ = [
    "BACKWARD_STRAIGHT",
    "BEST_HORIZON",
    "BEST_SETTINGS",
    "CACHE_VERSION",
    "FIXED_FAMILY",
    "FixedThreshold",
    "MAX_FIXED_DEG",
    "MIN_FIXED_DEG",
    "PAPER_SETTINGS",
    "PLAN_MODE_NAMES",
    "REAPPROACH_MODELS",
    "REPUSH_POLICY_NAMES",
    "RepushConfig",
    "RepushPolicy",
    "RepushTables",
    "STATE_SIZE",
    "ValueThreshold",
    "VARIANTS",
    "WallAwareApproach",
    "approach_spread",
    "build_tables",
    "cached_tables",
    "default_config",
    "fixed_threshold",
    "fixed_threshold_name",
    "is_repush_policy_name",
    "make_repush_policy",
    "repush_policy",
    "particles_data",
    "reapproach_costs",
    "reapproach_values",
    "solve_eq9",
    "transition_arrays",
    "variant_suffix",
    "value_map_data",
    "write_figures",
]
