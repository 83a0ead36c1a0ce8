"""The SB3 adapter: SB3's VecEnv conventions, agreement with DummyVecEnv, and a short PPO run."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor

from pushenv import ENV_ID, N_MOTIONS
from pushenv.sb3_vec import PushSB3VecEnv, make_sb3_vec_env


def dummy(n: int, **kwargs) -> DummyVecEnv:
    return DummyVecEnv([lambda: gym.make(ENV_ID, **kwargs) for _ in range(n)])


@pytest.mark.parametrize("full_infos", [False, True])
@pytest.mark.parametrize("scenario", ["paper", "noisy"])
def test_adapter_matches_dummy_vec_env_of_single_envs(scenario, full_infos):
    kwargs = {"scenario": scenario, "max_episode_steps": 30}
    ours, theirs = PushSB3VecEnv(5, full_infos=full_infos, **kwargs), dummy(5, **kwargs)
    assert ours.observation_space == theirs.observation_space and ours.action_space == theirs.action_space
    assert ours.seed(21) == theirs.seed(21)
    o1, o2 = ours.reset(), theirs.reset()
    assert o1.tobytes() == o2.tobytes()
    assert ours.reset_infos == theirs.reset_infos
    rng = np.random.default_rng(0)
    ends = {"terminated": 0, "truncated": 0}
    for t in range(120):
        a = np.where(rng.random(5) < 0.5, 6, rng.integers(0, N_MOTIONS, 5))
        (o1, r1, d1, i1), (o2, r2, d2, i2) = ours.step(a), theirs.step(a)
        assert o1.tobytes() == o2.tobytes(), t
        assert r1.dtype == r2.dtype == np.float32 and r1.tobytes() == r2.tobytes(), t
        assert d1.dtype == np.bool_ and np.array_equal(d1, d2), t
        assert ours.reset_infos == theirs.reset_infos, t  # the new episodes' starts, after autoresets too
        for i in range(5):
            if d2[i]:
                assert i1[i]["terminal_observation"].tobytes() == i2[i]["terminal_observation"].tobytes()
                ends["truncated" if i2[i]["TimeLimit.truncated"] else "terminated"] += 1
            expected = i2[i] if d2[i] or full_infos else {}
            mine = {k: v for k, v in i1[i].items() if k != "terminal_observation"}
            assert mine == {k: v for k, v in expected.items() if k != "terminal_observation"}, (t, i)
    assert ends["terminated"] > 0 and ends["truncated"] > 0, ends  # both kinds of reset were exercised


@pytest.mark.parametrize("dtype", [None, np.float64])
def test_adapter_observations_are_float32_and_in_the_space_unless_float64_is_asked(dtype):
    kwargs = {} if dtype is None else {"observation_dtype": dtype}
    want = np.float32 if dtype is None else np.float64
    env = PushSB3VecEnv(4, scenario="noisy", max_episode_steps=25, **kwargs)
    assert env.observation_space.dtype == want
    env.seed(3)
    obs = env.reset()
    rng, ended = np.random.default_rng(1), 0
    for _ in range(80):
        assert obs.dtype == want and all(env.observation_space.contains(row) for row in obs)
        obs, _, done, infos = env.step(np.where(rng.random(4) < 0.5, 6, rng.integers(0, N_MOTIONS, 4)))
        for i in np.flatnonzero(done):
            final = infos[i]["terminal_observation"]
            assert final.dtype == want and env.observation_space.contains(final)
            ended += 1
    assert ended > 0


def test_adapter_supports_what_sb3_asks_of_a_vec_env():
    env = PushSB3VecEnv(3, scenario="random", render_mode="rgb_array")
    assert env.get_attr("render_mode") == ["rgb_array"] * 3
    assert env.get_attr("scenario", indices=[1])[0].name == "random"
    assert env.env_is_wrapped(gym.Wrapper) == env.env_is_wrapped(gym.wrappers.TimeLimit) == [True] * 3
    assert env.env_is_wrapped(gym.wrappers.RecordEpisodeStatistics) == [False] * 3
    assert PushSB3VecEnv(2, max_episode_steps=None).env_is_wrapped(gym.wrappers.TimeLimit) == [False] * 2
    assert env.has_attr("params") and not env.has_attr("no_such_attribute")
    env.set_options({"goal": (125.0, 125.0)})
    obs = env.reset()
    assert np.all(obs[:, 5:7] == 125.0)
    frames = env.get_images()
    assert len(frames) == 3 and frames[0].dtype == np.uint8
    assert len(env.env_method("render", indices=[0, 2])) == 2
    env.set_options([{"goal": (125.0, 125.0)}, {}, {}])
    with pytest.raises(ValueError, match="options"):
        env.reset()
    with pytest.raises(ValueError, match="autoreset_mode"):
        PushSB3VecEnv(2, autoreset_mode="NextStep")
    env.close()


def test_ppo_learns_on_the_adapter():
    torch.set_num_threads(1)
    env = make_sb3_vec_env(4, seed=0, scenario="paper", shaping_weight=1.0, shaping_gamma=0.99, max_episode_steps=50)
    assert isinstance(env, VecMonitor)
    model = PPO("MlpPolicy", env, n_steps=64, batch_size=64, n_epochs=2, seed=0, device="cpu")
    model.learn(total_timesteps=512)
    assert model.num_timesteps >= 512
    actions, _ = model.predict(env.reset(), deterministic=True)
    assert actions.shape == (4,) and actions.dtype.kind == "i"
    assert len(model.ep_info_buffer) > 0  # VecMonitor saw episodes end through the adapter


def test_dqn_learns_on_the_adapter():
    """Off-policy SB3 reads terminal_observation for the next state of an ended episode."""
    from stable_baselines3 import DQN

    torch.set_num_threads(1)
    env = make_sb3_vec_env(4, seed=1, scenario="random", max_episode_steps=20)
    model = DQN("MlpPolicy", env, learning_starts=64, buffer_size=1000, train_freq=4, seed=0, device="cpu")
    model.learn(total_timesteps=400)
    assert model.num_timesteps >= 400 and len(model.ep_info_buffer) > 0
    done = model.replay_buffer.dones[: model.replay_buffer.pos].astype(bool).ravel()
    assert done.any()  # episode ends reached the replay buffer


def test_per_sub_env_attributes_and_methods_as_dummy_vec_env():
    """SB3's per-index calls reach only the sub-envs named: their own generator seeds (as
    DummyVecEnv's), a noise scale set on one sub-env only (SB3's way of randomizing per sub-env);
    a method the native vector env has once for all is refused for some indices, not run on all."""
    ours, theirs = PushSB3VecEnv(3, scenario="noisy"), dummy(3, scenario="noisy")
    ours.seed(3), theirs.seed(3)
    ours.reset(), theirs.reset()
    for indices in ([1], [0, 2], None):
        assert ours.get_attr("np_random_seed", indices) == theirs.get_attr("np_random_seed", indices)
    ours.env_method("set_noise_scale", 2.0, indices=[0])
    assert ours.get_attr("noise_scale") == [2.0, 1.0, 1.0]
    for args, kwargs in (((2.0, [1]), {}), ((2.0,), {"index": [1]})):  # the vector env's own index: refused
        with pytest.raises(ValueError, match="give the sub-envs as indices=..., not as index"):
            ours.env_method("set_noise_scale", *args, **kwargs)
    assert ours.get_attr("noise_scale") == [2.0, 1.0, 1.0]
    assert [g.bit_generator.state for g in ours.get_attr("np_random", [2, 0])] == [
        g.bit_generator.state for g in theirs.get_attr("np_random", [2, 0])
    ]
    direct = PushSB3VecEnv(3, scenario="noisy")  # the scale set on the native vector env itself
    direct.seed(3), direct.reset()
    direct.venv.set_noise_scale(2.0, index=[0])
    rng = np.random.default_rng(2)
    for t in range(40):
        a = rng.integers(0, N_MOTIONS, 3)
        assert ours.step(a)[0].tobytes() == direct.step(a)[0].tobytes(), t
    before = ours.venv.np_random_seed
    with pytest.raises(ValueError, match=r"calls reset once for all sub-envs .* indices \[0\] name only some"):
        ours.env_method("reset", indices=[0])
    assert ours.venv.np_random_seed == before
