"""pushenv: mobile-robot pushing with recovery motion, as a Gymnasium environment.

``import pushenv`` registers, each with a 400-step TimeLimit and the native vector env:

- ``pushenv/Push-v0``: the scenario by keyword (``scenario="paper"``, ``"random"`` or ``"noisy"``);
- ``pushenv/PushPaper-v0``, ``pushenv/PushRandom-v0``, ``pushenv/PushNoisy-v0``: one scenario
  each (a registration with ``scenario`` among its kwargs; other keywords still apply).

``pushenv.policies`` names every policy (planners, agents, model files, one's own factories):
``pushenv.policies.make("repush-best", "paper")``.
"""

from __future__ import annotations

from gymnasium.envs.registration import register, registry

from pushenv import policies
from pushenv.env import DEFAULT_MAX_EPISODE_STEPS, PushEnv
from pushenv.motions import N_MOTIONS, make_motions
from pushenv.observation import APPROACH, MODE_NAMES, PUSH, REPUSH
from pushenv.physics import PhysicsParams
from pushenv.scenarios import SCENARIOS, NoiseConfig, paper_start

__version__ = "0.1.0"
ENV_ID = "pushenv/Push-v0"
SCENARIO_IDS = {name: f"pushenv/Push{name.capitalize()}-v0" for name in SCENARIOS}  # scenario -> its id
ENV_IDS = (ENV_ID, *SCENARIO_IDS.values())

__all__ = [
    "APPROACH",
    "DEFAULT_MAX_EPISODE_STEPS",
    "ENV_ID",
    "ENV_IDS",
    "MODE_NAMES",
    "N_MOTIONS",
    "PUSH",
    "REPUSH",
    "SCENARIOS",
    "SCENARIO_IDS",
    "NoiseConfig",
    "PhysicsParams",
    "PushEnv",
    "make_motions",
    "paper_start",
    "policies",
]

for _id, _kwargs in ((ENV_ID, {}), *((i, {"scenario": name}) for name, i in SCENARIO_IDS.items())):
    if _id not in registry:
        register(
            id=_id,
            entry_point="pushenv.env:PushEnv",
            vector_entry_point="pushenv.vector:PushVectorEnv",
            max_episode_steps=DEFAULT_MAX_EPISODE_STEPS,
            kwargs=_kwargs,
        )
