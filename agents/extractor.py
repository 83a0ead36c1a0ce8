"""The agents' SB3 policies: the egocentric features computed inside the policy, from the env's observation.

A model built with these policies observes the env's own observation (the 10-dim float32 Box of
``pushenv.observation``), so plain SB3 works on the plain env::

    model = PPO.load(path)  # or DQN.load; needs pushenv_agents importable (pushenv installed)
    evaluate_policy(model, gym.make("pushenv/Push-v0", scenario="random"))

``EgocentricExtractor`` is an SB3 ``BaseFeaturesExtractor`` with no parameters: it rounds the
observation to its observation space's dtype (float32 for the env's space; a float64 input
holding a float32 observation, as ``AgentPolicy`` passes it, is unchanged), then runs
``pushenv_agents.features.egocentric_features`` (the one definition of the features, numpy, in
float64) on it and hands the 23 float32 features to the networks. The features are thus a
function of the float32 observation, the same in training (SB3's buffers store the space's
dtype), in ``predict`` whatever dtype it is given, and in ``egocentric_features`` of the env's
observation. The policies give the extractor the observation as it arrives
(``RawObservation``) rather than SB3's float32 cast, so that a model trained on the env's exact
float64 observations (``observation_dtype=np.float64``) sees them unrounded.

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
    """Raw observations (N, 10) -> egocentric features (N, 23) float32 (``pushenv_agents.features``),
    computed from the observations rounded to the observation space's dtype."""

    def __init__(self, observation_space: gym.Space[Any]) -> None:
        super().__init__(observation_space, features_dim=N_FEATURES)
        self.observation_dtype = np.dtype(observation_space.dtype or np.float32)

    def forward(self, observations: th.Tensor) -> th.Tensor:
        obs = observations.detach().cpu().numpy().reshape(-1, observations.shape[-1])
        features = egocentric_features(obs.astype(self.observation_dtype, copy=False))
        return th.as_tensor(np.ascontiguousarray(features), device=observations.device)


class RawObservation(BaseModel):
    """Replaces SB3's ``BaseModel.extract_features``: the extractor gets the observation as it
    arrives, not cast to float32 first (the extractor rounds it to its space's dtype itself).
    Listed after the SB3 class, it sits just before ``BaseModel`` in the method order, so every
    SB3 path to the extractor goes through it (``ActorCriticPolicy.extract_features``,
    ``get_distribution``, ``predict_values``, ``QNetwork.forward``)."""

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
