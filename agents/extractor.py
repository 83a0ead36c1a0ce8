"""The agents' SB3 policies: the egocentric features computed inside the policy, from the env's observation.

A model built with these policies observes the env's own observation (the 10-dim float64 Box of
``pushenv.observation``), so plain SB3 works on the plain env::

    model = PPO.load(path)  # or DQN.load; needs this module importable (pushenv installed)
    evaluate_policy(model, gym.make("pushenv/Push-v0", scenario="random"))

``EgocentricExtractor`` is an SB3 ``BaseFeaturesExtractor`` with no parameters: it runs
``pushenv_agents.features.egocentric_features`` (the one definition of the features, numpy, float64)
on the observation and hands the 23 float32 features to the networks. The policies give it the
observation as it arrives (float64): SB3's default preprocessing would first round it to
float32, and the features would then differ in their last bits from ``egocentric_features`` of
the env's observation.

Importing this module imports torch and stable-baselines3 (the ``rl`` extra).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3.common.policies import ActorCriticPolicy, BaseModel
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from stable_baselines3.dqn.policies import DQNPolicy, QNetwork

from pushenv_agents.features import N_FEATURES, egocentric_features


class EgocentricExtractor(BaseFeaturesExtractor):
    """Raw observations (N, 10) -> egocentric features (N, 23) float32 (``pushenv_agents.features``)."""

    def __init__(self, observation_space: gym.Space[Any]) -> None:
        super().__init__(observation_space, features_dim=N_FEATURES)

    def forward(self, observations: th.Tensor) -> th.Tensor:
        features = egocentric_features(observations.detach().cpu().numpy().reshape(-1, observations.shape[-1]))
        return th.as_tensor(np.ascontiguousarray(features), device=observations.device)


class RawObservation(BaseModel):
    """Replaces SB3's ``BaseModel.extract_features``: the extractor gets the observation as it
    arrives, not cast to float32 first. Listed after the SB3 class, it sits just before
    ``BaseModel`` in the method order, so every SB3 path to the extractor goes through it
    (``ActorCriticPolicy.extract_features``, ``get_distribution``, ``predict_values``,
    ``QNetwork.forward``)."""

    def extract_features(self, obs: Any, features_extractor: BaseFeaturesExtractor) -> th.Tensor:
        return features_extractor(obs)


class EgocentricActorCriticPolicy(ActorCriticPolicy, RawObservation):  # type: ignore[misc]
    """SB3's ``ActorCriticPolicy`` (PPO's "MlpPolicy") behind ``EgocentricExtractor``."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("features_extractor_class", EgocentricExtractor)
        super().__init__(*args, **kwargs)


class EgocentricQNetwork(QNetwork, RawObservation):
    """SB3's ``QNetwork`` (DQN's network) behind the raw observation."""


class EgocentricDQNPolicy(DQNPolicy):
    """SB3's ``DQNPolicy`` (DQN's "MlpPolicy") with ``EgocentricExtractor`` in its Q networks."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("features_extractor_class", EgocentricExtractor)
        super().__init__(*args, **kwargs)

    def make_q_net(self) -> QNetwork:
        net_args = self._update_features_extractor(self.net_args, features_extractor=None)
        return EgocentricQNetwork(**net_args).to(self.device)


POLICIES: dict[str, type[ActorCriticPolicy] | type[DQNPolicy]] = {
    "ppo": EgocentricActorCriticPolicy,
    "dqn": EgocentricDQNPolicy,
}
