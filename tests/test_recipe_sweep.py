"""The recipe end to end: a tiny sweep of PPO and DQN with the recipe's training envs, shipped,
loaded by the project's loader and by plain SB3."""

from __future__ import annotations

import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import pushenv
from pushenv.io import load_json
from scripts import ship_sweep, sweep

pytest.importorskip("stable_baselines3")


def test_a_tiny_sweep_trains_with_the_recipe_ships_and_loads(tmp_path: Path) -> None:
    """Each trial's resolved configuration is the recipe's (the 400-step limit a terminal state, the
    env's failure cost, gamma 0.999) and holds the reward invariant; the shipped models act on the
    env's observation through ``load_agent`` and through plain ``PPO.load`` / ``DQN.load``."""
    from stable_baselines3 import DQN, PPO

    import pushenv_agents
    from pushenv_agents.config import failure_margin

    out, models = tmp_path / "sweep", tmp_path / "models"
    argv = ["--out", str(out), "--algos", "ppo", "dqn", "--scenarios", "paper", "--seeds", "0"]
    argv += ["--n-envs", "2", "--total-timesteps", "256", "--eval-freq", "128", "--n-eval-episodes", "2"]
    argv += ["--checkpoint-freq", "10000", "--protocols", "paper-small", "--workers", "1", "--no-progress"]
    argv += ["--hp", "batch_size=64"]  # a minibatch that divides PPO's 2 x 32-step rollout
    assert sweep.main(argv) == 0
    assert load_json(out / "sweep.json")["status"] == "complete"
    for trial in ("ppo-paper-seed0-batch_size=64", "dqn-paper-seed0-batch_size=64"):
        config = load_json(out / trial / "config.json")
        assert (config["train_episode_steps"], config["bootstrap_time_limit"], config["failure_cost"]) == (
            400,
            False,
            400.0,
        )
        gamma = config["algo_config"]["gamma"]
        assert gamma == 0.999 and failure_margin(gamma, config["failure_cost"], config["train_episode_steps"]) > 70
        assert load_json(out / trial / "eval.json")["protocols"]["paper-small"]["summary"]["episodes"] == 5

    assert ship_sweep.main([str(out), "--into", str(models)]) == 0
    env = gym.make(pushenv.ENV_ID, scenario="paper")
    obs, _ = env.reset(seed=3)
    for algo, cls in (("ppo", PPO), ("dqn", DQN)):
        card = load_json(models / f"{algo}-paper-seed0.json")
        assert card["config"]["bootstrap_time_limit"] is False and card["config"]["train_episode_steps"] == 400
        policy = pushenv_agents.load_agent(algo, "paper", seed=0, models_dir=models)
        ours, _ = policy.predict(obs, deterministic=True)
        with warnings.catch_warnings():  # SB3's DQN.load warns of the saved n-step buffer class it rebuilds
            warnings.filterwarnings("ignore", message=r"`n_steps=\d+` is ignored", category=UserWarning)
            plain = cls.load(models / f"{algo}-paper-seed0.zip", device="cpu")
        theirs, _ = plain.predict(obs, deterministic=True)
        assert 0 <= int(ours) < 20 and int(ours) == int(theirs)
        batch, _ = policy.predict(np.stack([obs, obs]), deterministic=True)
        assert batch.tolist() == [int(ours)] * 2
    env.close()
