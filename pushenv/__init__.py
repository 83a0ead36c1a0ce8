"""pushenv: mobile-robot pushing with recovery motion, as a Gymnasium environment.

``import pushenv`` registers ``pushenv/Push-v0`` (scenario ``"paper"``, ``"random"`` or
``"noisy"`` by keyword) with a 400-step TimeLimit.
"""

from __future__ import annotations

from gymnasium.envs.registration import register, registry

from pushenv.env import DEFAULT_MAX_EPISODE_STEPS, PushEnv
from pushenv.motions import N_MOTIONS, make_motions
from pushenv.observation import APPROACH, MODE_NAMES, PUSH, REPUSH
from pushenv.physics import PhysicsParams
from pushenv.scenarios import SCENARIOS, NoiseConfig, paper_start

__version__ = "0.1.0"
ENV_ID = "pushenv/Push-v0"

__all__ = [
    "APPROACH",
    "DEFAULT_MAX_EPISODE_STEPS",
    "ENV_ID",
    "MODE_NAMES",
    "N_MOTIONS",
    "PUSH",
    "REPUSH",
    "SCENARIOS",
    "NoiseConfig",
    "PhysicsParams",
    "PushEnv",
    "make_motions",
    "paper_start",
]

if ENV_ID not in registry:
    register(
        id=ENV_ID,
        entry_point="pushenv.env:PushEnv",
        vector_entry_point="pushenv.vector:PushVectorEnv",
        max_episode_steps=DEFAULT_MAX_EPISODE_STEPS,
    )
