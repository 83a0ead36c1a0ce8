"""Training on the native vector env: per-sub-env noise levels, the wrappers, the training path."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from pushenv.vector import PushVectorEnv  # noqa: E402
from pushenv.world import WorldParams  # noqa: E402
from pushenv_agents.config import PPOConfig, TrainConfig  # noqa: E402
from pushenv_agents.envs import make_native_env  # noqa: E402
from pushenv_agents.vec_wrappers import FixedEpisodes, RandomNoiseLevel, TerminalTimeLimit, native_vector_env  # noqa: E402


def _run(venv: PushVectorEnv, steps: int, seed: int = 3) -> np.ndarray:
    venv.reset(seed=seed)
    rng = np.random.default_rng(0)
    out = []
    for _ in range(steps):
        obs, *_ = venv.step(rng.integers(0, 20, size=venv.num_envs))
        out.append(obs)
    return np.stack(out)


def test_noise_scale_one_changes_nothing_and_scale_k_equals_k_times_the_noise() -> None:
    base = PushVectorEnv(3, scenario="noisy")
    unit = PushVectorEnv(3, scenario="noisy")
    unit.set_noise_scale(1.0)
    assert np.array_equal(_run(base, 30), _run(unit, 30))  # bit for bit

    noise = WorldParams.from_env_arguments("noisy").noise
    doubled = PushVectorEnv(
        3, scenario="noisy", wheel_slip_std=2 * noise.wheel_slip_std, push_deflection_std=2 * noise.push_deflection_std
    )
    scaled = PushVectorEnv(3, scenario="noisy")
    scaled.set_noise_scale(2.0)
    assert np.allclose(_run(doubled, 30), _run(scaled, 30), atol=1e-6)  # rounding of std * z only

    mixed = PushVectorEnv(3, scenario="noisy")
    mixed.set_noise_scale([1.0, 2.0], index=[0, 2])
    assert mixed.noise_scale.tolist() == [1.0, 1.0, 2.0]
    run = _run(mixed, 30)
    assert np.array_equal(run[:, 0], _run(base, 30)[:, 0]) and not np.array_equal(run[:, 2], _run(base, 30)[:, 2])


@pytest.mark.parametrize(
    "scale, index, match",
    [
        (math.nan, None, "finite"),
        (-1.0, None, ">= 0"),
        (50.0, None, "too large"),
        (1.0, [5], r"index must be in \[0, 3\)"),
    ],
)
def test_bad_noise_scales_are_refused(scale: float, index: list[int] | None, match: str) -> None:
    venv = PushVectorEnv(3, scenario="noisy")
    with pytest.raises(ValueError, match=match):
        venv.set_noise_scale(scale, index)
    assert venv.noise_scale.tolist() == [1.0, 1.0, 1.0]


def test_random_noise_level_draws_per_episode_and_keeps_it_within_the_episode() -> None:
    env = make_native_env("noisy", 4, seed=0, max_episode_steps=5, noise_scales=(1.0, 4.0))
    target = native_vector_env(env)
    env.reset()
    levels = [target.noise_scale]
    ends = []
    for _ in range(12):
        env.step_async(np.zeros(4, dtype=np.int64))
        _, _, done, _ = env.step_wait()
        levels.append(target.noise_scale)
        ends.append(done)
    for t, done in enumerate(ends):  # a level changes exactly where an episode ended
        assert np.array_equal(levels[t + 1] != levels[t], done)
    drawn = np.concatenate(levels)
    assert drawn.min() >= 1.0 and drawn.max() <= 4.0 and len(np.unique(drawn)) > 4

    again = make_native_env("noisy", 4, seed=0, max_episode_steps=5, noise_scales=(1.0, 4.0))
    again.reset()
    assert np.array_equal(native_vector_env(again).noise_scale, levels[0])  # seeded


def test_fixed_episodes_replays_the_same_episodes_at_every_reset() -> None:
    env = make_native_env("noisy", 3, seed=5_000, noise_scales=(1.0, 4.0), fixed_episodes=True)
    assert isinstance(env, FixedEpisodes)
    runs = []
    for _ in range(2):
        obs = [env.reset()]
        for _ in range(10):
            env.step_async(np.full(3, 7, dtype=np.int64))
            obs.append(env.step_wait()[0])
        runs.append(np.stack(obs))
    assert np.array_equal(runs[0], runs[1])


def test_wrappers_refuse_what_they_cannot_handle() -> None:
    from stable_baselines3.common.vec_env import DummyVecEnv

    from pushenv_agents.envs import make_env_fn

    with pytest.raises(ValueError, match="native vector env"):
        RandomNoiseLevel(DummyVecEnv([make_env_fn("noisy")]), (1.0, 2.0), 0)
    with pytest.raises(ValueError, match="low <= high"):
        make_native_env("noisy", 2, seed=0, noise_scales=(3.0, 1.0))


@pytest.mark.parametrize(
    "fields, match",
    [
        ({"noise_scales": (1.0, 4.0), "vec_env": "dummy"}, "needs vec_env='native'"),
        ({"noise_scales": (1.0, 4.0), "scenario": "random"}, "no noise to scale"),
        ({"noise_scales": (4.0, 1.0)}, "low <= high"),
        ({"noise_scales": (1.0, math.inf)}, "low <= high"),
    ],
)
def test_bad_noise_scales_in_the_configuration(fields: dict, match: str) -> None:
    base = {"scenario": "noisy", "vec_env": "native"}
    with pytest.raises(ValueError, match=match):
        TrainConfig(**{**base, **fields})


def test_native_training_with_noise_levels_writes_a_run(tmp_path: Path) -> None:
    from pushenv_agents.train import train

    config = TrainConfig(
        algo="ppo",
        scenario="noisy",
        total_timesteps=256,
        n_envs=4,
        vec_env="native",
        noise_scales=(1.0, 4.0),
        eval_freq=128,
        n_eval_episodes=3,
        checkpoint_freq=128,
        output_dir=str(tmp_path / "run"),
        algo_config=PPOConfig(n_steps=32, batch_size=64, n_epochs=1),
    )
    out = train(config, progress_bar=False)
    curve = __import__("json").loads((out / "learning_curve.json").read_text())["points"]
    assert [p["timesteps"] for p in curve] == [128, 256] and all(p["n_episodes"] == 3 for p in curve)
    assert (out / "best_model.zip").is_file()


def test_the_training_failure_cost_prices_a_failure_in_the_training_envs() -> None:
    """``make_native_env(failure_cost=...)`` (``TrainConfig.failure_cost``): a failing step pays
    -1 - cost (no shaping here); the default is the env's 400, which evaluation always uses."""
    for cost in (400.0, 1000.0):
        env = make_native_env("random", 16, 0, failure_cost=cost)
        env.reset()
        rng = np.random.default_rng(0)
        paid: set[float] = set()
        for _ in range(400):
            _, reward, dones, infos = env.step(rng.integers(0, 20, size=16))
            for k in np.flatnonzero(dones):
                if not infos[k].get("is_success") and not infos[k].get("TimeLimit.truncated"):
                    paid.add(float(reward[k]))
        assert paid == {-1.0 - cost}
    assert TrainConfig().failure_cost == 400.0
    with pytest.raises(ValueError, match="failure_cost"):
        TrainConfig(failure_cost=-1.0)


def tiny_ppo_run(tmp_path: Path, vec_env: str, **fields: object) -> TrainConfig:
    """A 64-step PPO run on 2 ``random`` envs into ``tmp_path / "run"``, no evaluation or checkpoint."""
    settings: dict = {"eval_freq": 1_000_000, "checkpoint_freq": 1_000_000, "total_timesteps": 64, **fields}
    return TrainConfig(
        algo="ppo",
        scenario="random",
        n_envs=2,
        vec_env=vec_env,
        output_dir=str(tmp_path / "run"),
        algo_config=PPOConfig(n_steps=32, batch_size=64, n_epochs=1),
        **settings,
    )


@pytest.mark.parametrize("vec_env", ["native", "dummy"])
def test_train_hands_the_configured_failure_cost_to_the_training_envs(
    vec_env: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """``train`` builds its training envs with ``TrainConfig.failure_cost`` and its evaluation env
    with the env's default (400), on either kind of vector env."""
    import inspect

    import pushenv_agents.train

    received: list[float] = []

    def recording(real):  # type: ignore[no-untyped-def]
        signature = inspect.signature(real)

        def wrapper(*args, **kwargs):  # type: ignore[no-untyped-def]
            bound = signature.bind(*args, **kwargs)
            bound.apply_defaults()
            received.append(bound.arguments["failure_cost"])
            return real(*args, **kwargs)

        return wrapper

    name = "make_native_env" if vec_env == "native" else "make_env_fn"
    monkeypatch.setattr(pushenv_agents.train, name, recording(getattr(pushenv_agents.train, name)))
    pushenv_agents.train.train(
        tiny_ppo_run(tmp_path, vec_env, failure_cost=1234.0, n_eval_episodes=2), progress_bar=False
    )
    training = [1234.0] if vec_env == "native" else [1234.0, 1234.0]  # one vector env, or one factory per env
    assert received == [*training, 400.0]
    assert (tmp_path / "run" / "final_model.zip").is_file()


def test_terminal_time_limit_reports_the_training_limit_as_terminal() -> None:
    """``TerminalTimeLimit`` changes only the truncation flag: the same observations, rewards,
    dones and terminal observations, and SB3 is told not to bootstrap at the limit."""
    plain = make_native_env("paper", 4, 0, max_episode_steps=3)
    terminal = TerminalTimeLimit(make_native_env("paper", 4, 0, max_episode_steps=3))
    np.testing.assert_array_equal(plain.reset(), terminal.reset())
    actions = np.array([0, 5, 10, 19])
    for _ in range(3):
        obs_p, rew_p, done_p, infos_p = plain.step(actions)
        obs_t, rew_t, done_t, infos_t = terminal.step(actions)
        np.testing.assert_array_equal(obs_p, obs_t)
        np.testing.assert_array_equal(rew_p, rew_t)
        np.testing.assert_array_equal(done_p, done_t)
    assert done_p.all()  # the paper starts cannot be solved or failed in 3 steps: every episode hit the limit
    assert all(info["TimeLimit.truncated"] for info in infos_p)
    assert not any(info["TimeLimit.truncated"] for info in infos_t)
    for info_p, info_t in zip(infos_p, infos_t, strict=True):
        np.testing.assert_array_equal(info_p["terminal_observation"], info_t["terminal_observation"])


@pytest.mark.parametrize(("vec_env", "bootstrap"), [("native", False), ("dummy", False), ("native", True)])
def test_train_makes_the_training_limit_terminal_only_without_the_bootstrap(
    vec_env: str, bootstrap: bool, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """``TrainConfig.bootstrap_time_limit=False`` wraps the training envs (not the evaluation env)
    in ``TerminalTimeLimit`` (the recipe); ``True`` leaves them as they are."""
    import pushenv_agents.train
    import pushenv_agents.vec_wrappers

    wrapped: list[int] = []

    class Recording(TerminalTimeLimit):
        def __init__(self, venv, *args, **kwargs):  # type: ignore[no-untyped-def]
            wrapped.append(venv.num_envs)
            super().__init__(venv, *args, **kwargs)

    monkeypatch.setattr(pushenv_agents.vec_wrappers, "TerminalTimeLimit", Recording)
    pushenv_agents.train.train(
        tiny_ppo_run(  # bootstrapped, the invariant needs a failure dearer than going on for ever (999 steps)
            tmp_path, vec_env, bootstrap_time_limit=bootstrap, failure_cost=1000.0, n_eval_episodes=3
        ),
        progress_bar=False,
    )
    assert wrapped == ([] if bootstrap else [2])  # the 2 training envs, never the 3-episode evaluation env
    assert TrainConfig().bootstrap_time_limit is False
    with pytest.raises(ValueError, match="bootstrap_time_limit"):
        TrainConfig(bootstrap_time_limit=1)  # type: ignore[arg-type]


def _object_near_a_wall(obs: np.ndarray) -> np.ndarray:
    """Rows whose object centre (columns 3, 4) is closer than 40 mm to a wall of the 250 mm square."""
    clearance = np.minimum(obs[:, 3:5], 250.0 - obs[:, 3:5]).min(axis=1)
    return clearance < 40.0


def _new_episodes(env, steps: int) -> tuple[list[np.ndarray], list[np.ndarray]]:  # type: ignore[no-untyped-def]
    """First observations of every episode of ``steps`` random steps, and the true states behind them."""
    from pushenv_agents.vec_wrappers import native_vector_env

    first, states = [env.reset()], [native_vector_env(env)._obs.copy()]
    rng = np.random.default_rng(0)
    for _ in range(steps):
        obs, _, done, _ = env.step(rng.integers(0, 20, size=env.num_envs))
        first.append(obs[done])
        states.append(native_vector_env(env)._obs[done].copy())
    return first, states


def test_near_wall_starts_put_that_share_of_the_new_episodes_near_a_wall() -> None:
    """``NearWallStarts`` (``TrainConfig.near_wall_fraction``): about that share of the episodes
    start with the object 30-40 mm from a wall, the observation the agent gets is the restarted
    world's, the draws repeat with the seed, and fraction 0 leaves the scenario's starts."""
    from pushenv_agents.vec_wrappers import NearWallStarts, near_wall_object

    rng = np.random.default_rng(5)
    points = np.array([near_wall_object(rng, WorldParams().physics) for _ in range(400)])
    assert _object_near_a_wall(np.column_stack([np.zeros((400, 3)), points])).all()
    assert np.minimum(points, 250.0 - points).min() >= 30.0  # the random scenario's object margin

    shares = {}
    for fraction in (0.0, 0.5):
        first, states = _new_episodes(make_native_env("random", 32, 7, near_wall_fraction=fraction), 1500)
        obs = np.concatenate(first)
        np.testing.assert_array_equal(obs, np.concatenate(states).astype(np.float32))  # what the agent sees
        shares[fraction] = float(_object_near_a_wall(obs).mean())
        assert obs.shape[0] > 300
    assert shares[0.0] < 0.1 and 0.4 < shares[0.5] < 0.65  # about 3 % near a wall as drawn, + half of the rest
    again = np.concatenate(_new_episodes(make_native_env("random", 32, 7, near_wall_fraction=0.5), 1500)[0])
    np.testing.assert_array_equal(again, obs)
    plain = make_native_env("random", 16, 7)
    assert not isinstance(plain, NearWallStarts)
    with pytest.raises(ValueError, match="near-wall fraction"):
        make_native_env("random", 2, 0, near_wall_fraction=1.5)
    with pytest.raises(ValueError, match="near_wall_fraction"):
        TrainConfig(scenario="random", near_wall_fraction=-0.1)
    with pytest.raises(ValueError, match="needs vec_env='native'"):
        TrainConfig(scenario="random", near_wall_fraction=0.25, vec_env="dummy")
    with pytest.raises(ValueError, match="draws the whole start"):
        TrainConfig(scenario="paper", near_wall_fraction=0.25)
    reseeded = make_native_env("random", 32, 99, near_wall_fraction=0.5)
    reseeded.seed(7)  # as SB3 seeds its env: the same episodes as built with seed 7
    np.testing.assert_array_equal(np.concatenate(_new_episodes(reseeded, 1500)[0]), obs)


def test_train_hands_the_near_wall_fraction_to_the_training_env_only(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The training env gets ``TrainConfig.near_wall_fraction``; the evaluation env the scenario's starts."""
    import pushenv_agents.train

    received: list[float] = []
    real = pushenv_agents.train.make_native_env

    def recording(*args, near_wall_fraction: float = 0.0, **kwargs):  # type: ignore[no-untyped-def]
        received.append(near_wall_fraction)
        return real(*args, near_wall_fraction=near_wall_fraction, **kwargs)

    monkeypatch.setattr(pushenv_agents.train, "make_native_env", recording)
    pushenv_agents.train.train(
        tiny_ppo_run(tmp_path, "native", near_wall_fraction=0.25, n_eval_episodes=2), progress_bar=False
    )
    assert received == [0.25, 0.0]
    saved = __import__("json").loads((tmp_path / "run" / "config.json").read_text())
    assert saved["near_wall_fraction"] == 0.25


def _record_near_wall_shares(monkeypatch: pytest.MonkeyPatch) -> list[float]:
    """The share ``NearWallStarts`` draws with, appended at each of its restarts (reset and steps)."""
    from pushenv_agents.vec_wrappers import NearWallStarts

    shares: list[float] = []
    real = NearWallStarts._restart

    def recording(self, index, obs):  # type: ignore[no-untyped-def]
        shares.append(self.fraction)
        return real(self, index, obs)

    monkeypatch.setattr(NearWallStarts, "_restart", recording)
    return shares


def test_near_wall_after_starts_the_share_at_that_step(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """``TrainConfig.near_wall_after``: the training's episodes keep the scenario's starts until the
    model has taken that many env steps, then the share applies. A step never reached trains the
    recipe's weights bit for bit (the wrapper draws from a stream of its own)."""
    import torch

    import pushenv_agents
    from pushenv_agents.train import train

    shares = _record_near_wall_shares(monkeypatch)

    def weights(name: str, **fields: object) -> torch.Tensor:
        out = train(tiny_ppo_run(tmp_path / name, "native", total_timesteps=128, **fields), progress_bar=False)
        model = pushenv_agents.load_agent(out / "final_model.zip", "random").model
        return torch.nn.utils.parameters_to_vector(model.policy.parameters()).detach()

    recipe = weights("recipe")
    assert shares == []  # no wrapper without a share
    never = weights("never", near_wall_fraction=1.0, near_wall_after=10**6)
    assert torch.equal(recipe, never) and set(shares) == {0.0}
    shares.clear()
    switched = weights("switched", near_wall_fraction=1.0, near_wall_after=64)
    # the reset and the 32 vec-env steps (2 envs) up to 64 env steps at 0, the 32 after at 1
    assert shares == [0.0] * 33 + [1.0] * 32
    assert not torch.equal(recipe, switched)
    with pytest.raises(ValueError, match="near_wall_after needs a near_wall_fraction"):
        TrainConfig(scenario="random", near_wall_after=1000)
    with pytest.raises(ValueError, match=r"near_wall_after must be an integer >= 0 \[env steps\], got -1"):
        TrainConfig(scenario="random", near_wall_fraction=0.25, near_wall_after=-1)


def test_a_resumed_run_past_near_wall_after_starts_its_first_episodes_with_the_share(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Resuming past ``near_wall_after``: the reset that ``learn`` does first already draws with
    the share (SB3 resets the envs before any callback runs)."""
    from pushenv_agents.train import train

    shares = _record_near_wall_shares(monkeypatch)
    fields = {"near_wall_fraction": 1.0, "near_wall_after": 64, "checkpoint_freq": 64}
    train(tiny_ppo_run(tmp_path, "native", **fields), progress_bar=False)
    assert (tmp_path / "run" / "checkpoints" / "ckpt_64.zip").exists()
    shares.clear()
    train(tiny_ppo_run(tmp_path, "native", total_timesteps=128, **fields), resume=True, progress_bar=False)
    assert shares and set(shares) == {1.0}  # the reset and every step after it
