"""Agents: feature transform, configuration, tiny trainings, loading and its errors, shipped models."""

from __future__ import annotations

import math
import re
import shutil
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import pushenv
import pushenv_agents
import pushenv_agents.paths
from pushenv.io import CorruptFileError
from pushenv.observation import encode
from pushenv_agents import features as features_module
from pushenv_agents.config import DQNConfig, PPOConfig, TrainConfig, config_from_dict, config_to_dict
from pushenv_agents.features import FEATURE_NAMES, N_FEATURES, egocentric_features, feature_space

pytest.importorskip("stable_baselines3")

# -- feature transform ----------------------------------------------------------------------------


def test_feature_names_match_the_documented_table() -> None:
    doc = features_module.__doc__ or ""
    rows = re.findall(r"^(\d+) {2,}([a-z_]+) {2,}", doc, flags=re.MULTILINE)
    assert [(int(i), name) for i, name in rows] == list(enumerate(FEATURE_NAMES))
    assert N_FEATURES == 23


def test_features_of_a_hand_computed_state() -> None:
    # Robot at (100, 100) facing +y; object 40 mm ahead; goal up-left of the object.
    obs = encode(100.0, 100.0, math.pi / 2, 100.0, 140.0, 50.0, 190.0, pushenv.PUSH)
    f = dict(zip(FEATURE_NAMES, egocentric_features(obs).tolist()))
    w = 250.0
    expected = {
        "object_ahead": 40 / w,
        "object_left": 0.0,
        "goal_ahead": 90 / w,
        "goal_left": 50 / w,  # -x is to the left of a robot facing +y
        "push_ahead": 50 / w,
        "push_left": 50 / w,
        "cos_phi": 1.0,
        "sin_phi": 0.0,
        "cos_psi": math.cos(math.pi / 4),
        "sin_psi": math.sin(math.pi / 4),
        "gap": 0.0,
        "object_to_goal": math.hypot(50, 50) / w,
        # pre-push point: 40 mm from the object away from the goal, object + 40 (1, -1) / sqrt 2 in
        # the world = robot + (28.3, 11.7); robot frame (ahead = +y, left = -x): ahead 11.7, left -28.3
        "prepush_ahead": (40 - 40 / math.sqrt(2)) / w,
        "prepush_left": -(40 / math.sqrt(2)) / w,
        "robot_x": 2 * 100 / w - 1,
        "robot_y": 2 * 100 / w - 1,
        "cos_theta": 0.0,
        "sin_theta": 1.0,
        "object_x": 2 * 100 / w - 1,
        "object_y": 2 * 140 / w - 1,
        "mode_approach": 0.0,
        "mode_push": 1.0,
        "mode_repush": 0.0,
    }
    for name, value in expected.items():
        assert f[name] == pytest.approx(value, abs=1e-6), name


def test_features_batched_equal_single_and_lie_in_the_space() -> None:
    env = gym.make(pushenv.ENV_ID, scenario="random")
    raws = [env.reset(seed=seed)[0] for seed in range(20)]
    singles = [egocentric_features(raw) for raw in raws]
    assert all(f.shape == (N_FEATURES,) and feature_space().contains(f) for f in singles)
    batch = egocentric_features(np.stack(raws))
    assert batch.shape == (20, N_FEATURES) and batch.dtype == np.float32
    np.testing.assert_array_equal(batch, np.stack(singles))


def test_the_policies_extractor_computes_exactly_the_features() -> None:
    """The features of the env's float32 observation, in every SB3 path, for both policies; a
    float64 input is first rounded to the model's float32 space (the features are a function of
    the float32 observation), and a float64 model sees its observations unrounded."""
    import torch as th
    from stable_baselines3 import DQN, PPO

    from pushenv_agents.extractor import EgocentricActorCriticPolicy, EgocentricDQNPolicy, EgocentricExtractor

    env = gym.make(pushenv.ENV_ID, scenario="random")
    obs = np.stack([env.reset(seed=seed)[0] for seed in range(20)])
    assert obs.dtype == np.float32
    expected = th.as_tensor(egocentric_features(obs))
    assert th.equal(expected, th.as_tensor(egocentric_features(obs.astype(np.float64))))
    extractor = EgocentricExtractor(env.observation_space)
    assert extractor.features_dim == N_FEATURES and not list(extractor.parameters())
    assert th.equal(extractor(th.as_tensor(obs)), expected)
    exact = obs.astype(np.float64)
    exact[:, :7] += 1e-4 * np.random.default_rng(0).random((20, 7))  # between float32 values
    rounded = th.as_tensor(egocentric_features(exact.astype(np.float32)))
    assert not th.equal(rounded, th.as_tensor(egocentric_features(exact)))
    assert th.equal(extractor(th.as_tensor(exact)), rounded)
    wide = EgocentricExtractor(gym.make(pushenv.ENV_ID, observation_dtype=np.float64).observation_space)
    assert th.equal(wide(th.as_tensor(exact)), th.as_tensor(egocentric_features(exact)))
    seen: list[th.Tensor] = []
    ppo = PPO(EgocentricActorCriticPolicy, env, n_steps=16, batch_size=16, device="cpu")
    dqn = DQN(EgocentricDQNPolicy, env, buffer_size=100, device="cpu")
    for extractor in (ppo.policy.features_extractor, dqn.q_net.features_extractor):
        extractor.register_forward_hook(lambda module, args, out: seen.append(out))
    ppo.predict(obs)
    ppo.policy.predict_values(th.as_tensor(obs))
    ppo.policy.evaluate_actions(th.as_tensor(obs), th.zeros(20))
    dqn.predict(obs)
    assert len(seen) == 4 and all(th.equal(features, expected) for features in seen)


# -- configuration --------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "make",
    [
        lambda: PPOConfig(gamma=1.5),
        lambda: PPOConfig(n_steps=0),
        lambda: PPOConfig(net_arch=()),
        lambda: PPOConfig(activation="gelu"),
        lambda: DQNConfig(learning_rate=float("nan")),
        lambda: DQNConfig(learning_starts=-1),
        lambda: TrainConfig(algo="sac"),
        lambda: TrainConfig(scenario="moon"),
        lambda: TrainConfig(total_timesteps=0),
        lambda: TrainConfig(algo="dqn", algo_config=PPOConfig()),
    ],
)
def test_bad_configuration_is_refused(make) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(ValueError):
        make()


def test_a_ppo_rollout_that_its_batch_size_does_not_divide_is_refused_naming_the_fix(tmp_path: Path) -> None:
    """The recipe's 32 steps x 64 envs in mini-batches of 512: 4 envs (128 steps, the first thing
    one tries on a small machine) would make SB3 warn and train on one short batch an epoch. A new
    run and a new sweep trial are refused; a run saved before the check resumes as it was."""
    from pushenv.io import atomic_write_json
    from pushenv_agents.cli import parse_args
    from pushenv_agents.config import check_ppo_rollout
    from scripts import sweep

    with pytest.raises(ValueError, match=r"n_steps 32 x n_envs 4 = 128 steps is no multiple of its batch_size 512; "
                       r"give n_envs a multiple of 16"):  # fmt: skip
        check_ppo_rollout(TrainConfig(algo="ppo", n_envs=4))
    with pytest.raises(ValueError, match="n_envs 24 = 768"):
        check_ppo_rollout(TrainConfig(algo="ppo", n_envs=24))
    for n_envs, hyper in ((16, PPOConfig()), (4, PPOConfig(batch_size=128)), (3, PPOConfig(n_steps=64, batch_size=64))):
        check_ppo_rollout(TrainConfig(algo="ppo", n_envs=n_envs, algo_config=hyper))
    check_ppo_rollout(TrainConfig(algo="dqn", n_envs=3))  # DQN has no rollout

    with pytest.raises(SystemExit) as exit_:  # pushenv-train: before any work
        parse_args(["--algo", "ppo", "--n-envs", "4", "--output-dir", str(tmp_path / "new")])
    assert exit_.value.code == 2 and not (tmp_path / "new").exists()
    old = tmp_path / "old"  # a run saved with 4 envs, when SB3 only warned
    old.mkdir()
    atomic_write_json(old / "config.json", config_to_dict(TrainConfig(algo="ppo", n_envs=4, output_dir=str(old))))
    config, _ = parse_args(["--resume", "--output-dir", str(old)])
    assert config.num_envs == 4

    flags = ["--algos", "ppo", "--scenarios", "paper", "--seeds", "0", "--n-envs", "4", "--no-progress"]
    args = sweep.build_parser().parse_args(["--out", str(tmp_path / "sweep"), *flags])
    with pytest.raises(ValueError, match=r"trial .*: PPO's rollout .* = 128 steps"):
        sweep.tasks_of(sweep.grid_of(args), tmp_path / "sweep")


def test_configuration_round_trips_and_maps_onto_sb3() -> None:
    for algo in ("ppo", "dqn"):
        config = TrainConfig(algo=algo, seed=3)
        assert config_from_dict(config_to_dict(config)) == config
        prepush = TrainConfig(algo=algo, seed=3, shaping_target="prepush")
        assert config_from_dict(config_to_dict(prepush)) == prepush != config
        kwargs = config.hyper.to_sb3_kwargs()
        assert "policy_kwargs" in kwargs and "net_arch" not in kwargs


def test_a_sweep_trials_partial_ppo_overrides_keep_the_recipes_activation(tmp_path: Path) -> None:
    from scripts.trial import train_config

    data = train_config("ppo", "random", 0, {"ent_coef": 0.01}, {}, tmp_path / "trial")
    config = config_from_dict(data)
    assert isinstance(config.hyper, PPOConfig)
    assert config.hyper.ent_coef == 0.01
    assert config.hyper.activation == "relu" == PPOConfig().activation


def test_a_full_saved_ppo_dump_without_activation_gets_tanh() -> None:
    saved = config_to_dict(TrainConfig(algo="ppo", seed=1))
    del saved["algo_config"]["activation"]
    config = config_from_dict(saved)
    assert isinstance(config.hyper, PPOConfig)
    assert config.hyper.activation == "tanh"
    assert config.hyper == PPOConfig(activation="tanh")


def test_a_saved_ppo_dump_from_before_the_schedule_gets_tanh_and_the_constant_rate() -> None:
    saved = config_to_dict(TrainConfig(algo="ppo", seed=1))
    del saved["algo_config"]["activation"], saved["algo_config"]["lr_schedule"]
    config = config_from_dict(saved)
    assert config.hyper == PPOConfig(activation="tanh", lr_schedule="constant")


@pytest.mark.parametrize("cls, recipe_rate", [(PPOConfig, 3e-4), (DQNConfig, 2e-4)])
def test_lr_schedule_is_constant_or_sb3s_linear_decay_to_zero(cls, recipe_rate) -> None:
    from stable_baselines3.common.utils import LinearSchedule

    assert cls().to_sb3_kwargs()["learning_rate"] == recipe_rate and "lr_schedule" not in cls().to_sb3_kwargs()
    linear = cls(lr_schedule="linear", learning_rate=1e-3).to_sb3_kwargs()["learning_rate"]
    assert isinstance(linear, LinearSchedule)
    assert linear(1.0) == pytest.approx(1e-3) and linear(0.25) == pytest.approx(2.5e-4) and linear(0.0) == 0.0
    message = rf"{cls.__name__}.lr_schedule must be one of \('constant', 'linear'\), got 'cosine'"
    with pytest.raises(ValueError, match=message):
        cls(lr_schedule="cosine")


def test_a_dqn_card_without_lr_schedule_loads_at_the_constant_rate() -> None:
    """A DQN run or card without ``lr_schedule`` (the shipped cards have none) trained at a constant rate."""
    saved = config_to_dict(TrainConfig(algo="dqn", seed=1))
    del saved["algo_config"]["lr_schedule"]
    assert config_from_dict(saved).hyper == DQNConfig(lr_schedule="constant")


def test_ppo_activation_maps_onto_sb3s_activation_fn() -> None:
    import torch as th

    relu = PPOConfig(activation="relu").to_sb3_kwargs()
    assert relu["policy_kwargs"]["activation_fn"] is th.nn.ReLU and "activation" not in relu
    assert "activation_fn" not in PPOConfig(activation="tanh").to_sb3_kwargs()["policy_kwargs"]  # SB3's default


def test_train_command_help_and_bad_hyperparameter(capsys) -> None:  # type: ignore[no-untyped-def]
    from pushenv_agents.train import parse_args

    with pytest.raises(SystemExit) as exit_info:
        parse_args(["--help"])
    assert exit_info.value.code == 0
    assert "--total-timesteps" in capsys.readouterr().out
    with pytest.raises(SystemExit) as exit_info:
        parse_args(["--hp", "no_such_thing=1"])
    assert exit_info.value.code == 2


# -- tiny trainings -------------------------------------------------------------------------------


def tiny_config(algo: str, out: Path, total: int) -> TrainConfig:
    hyper = (
        PPOConfig(n_steps=64, batch_size=64, n_epochs=1)
        if algo == "ppo"
        else DQNConfig(learning_starts=64, buffer_size=1_000, batch_size=32)
    )
    return TrainConfig(
        algo=algo,
        scenario="random",
        total_timesteps=total,
        n_envs=2,
        eval_freq=128,
        n_eval_episodes=1,
        checkpoint_freq=128,
        output_dir=str(out),
        algo_config=hyper,
    )


@pytest.mark.parametrize("algo", ["ppo", "dqn"])
def test_tiny_training_saves_loads_predicts_and_resumes(algo: str, tmp_path: Path) -> None:
    from pushenv_agents.train import checkpoints, ship, train

    out = tmp_path / "run"
    train(tiny_config(algo, out, 256), progress_bar=False)
    for name in ("config.json", "learning_curve.json", "best_model.zip", "final_model.zip"):
        assert (out / name).is_file(), name
    assert [steps for steps, _ in checkpoints(out / "checkpoints")] == [256, 128]

    policy = pushenv_agents.load_agent(out / "final_model.zip", scenario="random")
    env = gym.make(pushenv.ENV_ID, scenario="random")
    obs = np.stack([env.reset(seed=s)[0] for s in range(5)])
    actions, state = policy.predict(obs, deterministic=True)
    assert actions.shape == (5,) and actions.dtype == np.int64 and state is None
    assert all(env.action_space.contains(a) for a in actions)

    with pytest.raises(FileExistsError):
        train(tiny_config(algo, out, 256), progress_bar=False)
    (out / "checkpoints" / "ckpt_256.zip").write_bytes(b"truncated")  # a damaged newest checkpoint is skipped
    train(tiny_config(algo, out, 384), resume=True, progress_bar=False)
    assert pushenv_agents.load_agent(out / "final_model.zip", "random").model.num_timesteps >= 384

    shipped = ship(out, f"{algo}-tiny", models_dir=tmp_path / "models")
    card = pushenv.io.load_json(shipped.with_suffix(".json"))
    assert card["algo"] == algo and card["learning_curve"]
    (figure,) = pushenv_agents.plot_learning_curves(tmp_path / "figures", models_dir=tmp_path / "models")
    assert figure.stat().st_size > 1000


def test_a_budget_below_eval_freq_writes_an_empty_curve_and_names_only_files_that_exist(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """No evaluation runs: the command still leaves the whole layout (learning_curve.json with no
    points, best_model.zip = final_model.zip), says so, and every file it names is there; a resume
    that evaluates no more keeps it so."""
    from pushenv_agents.train import main

    out = tmp_path / "run"
    tiny = ["--algo", "dqn", "--scenario", "random", "--n-envs", "2", "--eval-freq", "128", "--n-eval-episodes", "1"]
    tiny += ["--checkpoint-freq", "64", "--hp", "learning_starts=64", "--hp", "buffer_size=1000"]
    tiny += ["--hp", "batch_size=32"]
    for extra in (["--total-timesteps", "64"], ["--resume", "--total-timesteps", "96"]):
        assert main([*tiny, *extra, "--output-dir", str(out), "--no-progress-bar"]) == 0
        printed = capsys.readouterr().out.strip().splitlines()[-1]
        named = re.findall(r"(\S+\.(?:zip|json))", printed)
        assert named == [f"{out}/best_model.zip", f"{out}/learning_curve.json", "best_model.zip"], printed
        assert all((out / Path(name).name).is_file() for name in named), printed
        assert "no points: no evaluation ran" in printed and "--eval-freq 128" in printed
        assert pushenv.io.load_json(out / "learning_curve.json") == {"points": []}
        assert (out / "best_model.zip").read_bytes() == (out / "final_model.zip").read_bytes()


# -- loading errors -------------------------------------------------------------------------------


def test_bad_names_and_paths_give_clear_errors(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="unknown agent 'sac'"):
        pushenv_agents.load_agent("sac")
    with pytest.raises(ValueError, match="unknown scenario"):
        pushenv_agents.load_agent("ppo", scenario="moon")
    with pytest.raises(FileNotFoundError, match="does not exist"):
        pushenv_agents.load_agent(str(tmp_path / "missing.zip"))
    with pytest.raises(ValueError, match="directory"):
        pushenv_agents.load_agent(str(tmp_path))
    with pytest.raises(TypeError):
        pushenv_agents.load_agent(3)  # type: ignore[arg-type]


def test_corrupt_model_files_give_corrupt_file_error(tmp_path: Path) -> None:
    source = pushenv_agents.shipped_model_path("ppo", "paper")
    data = source.read_bytes()
    truncated = tmp_path / "truncated.zip"
    truncated.write_bytes(data[: len(data) // 2])
    not_zip = tmp_path / "text.zip"
    not_zip.write_text("not a model")
    flipped = tmp_path / "flipped.zip"
    damaged = bytearray(data)
    damaged[len(data) // 3] ^= 0xFF
    flipped.write_bytes(bytes(damaged))
    for path in (truncated, not_zip, flipped):
        with pytest.raises(CorruptFileError, match=re.escape(path.name)):
            pushenv_agents.load_agent(str(path))


# -- shipped models -------------------------------------------------------------------------------


@pytest.mark.parametrize("algo", ["ppo", "dqn"])
@pytest.mark.parametrize("scenario", ["paper", "random", "noisy"])
def test_shipped_models_load_and_act_in_the_action_space(algo: str, scenario: str) -> None:
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.monitor import Monitor

    policy = pushenv_agents.load_agent(algo, scenario)
    assert policy.path == pushenv_agents.shipped_model_path(algo, scenario)
    assert policy.path.stat().st_size < 1_000_000
    env = gym.make(pushenv.ENV_ID, scenario=scenario)
    obs, _ = env.reset(seed=1)
    single, _ = policy.predict(obs)
    assert env.action_space.contains(int(single))
    # The raw env (Monitor only records): the transform runs inside predict, as for a planner.
    rewards, lengths = evaluate_policy(policy, Monitor(env), n_eval_episodes=2, return_episode_rewards=True)
    assert len(rewards) == 2 and all(1 <= n <= 400 for n in lengths)


def test_shipped_model_cards_name_their_command() -> None:
    for algo in ("ppo", "dqn"):
        for scenario in ("paper", "random", "noisy"):
            seeds = pushenv_agents.available_seeds(algo, scenario, models_dir=pushenv_agents.SHIPPED_MODELS_DIR)
            assert len(seeds) >= 5, f"{algo} on {scenario}: five training seeds shipped"
            for seed in seeds:
                card = pushenv.io.load_json(
                    pushenv_agents.shipped_model_path(algo, scenario, seed).with_suffix(".json")
                )
                assert card["algo"] == algo and card["scenario"] == scenario and card["config"]["seed"] == seed
                command = card["command"]
                assert command.startswith(("pushenv-sweep ", "python -m scripts.sweep ")), command  # either spelling
                algos, scenarios = command.split("--algos")[1].split("--")[0], command.split("--scenarios")[1]
                assert algo in algos and scenario in scenarios
                assert card["learning_curve"], "a learning curve for the figure"


def test_missing_shipped_model_names_the_training_command(tmp_path: Path, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    monkeypatch.setattr(pushenv_agents.paths, "SHIPPED_MODELS_DIR", tmp_path / "shipped")
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path / "data"))
    with pytest.raises(FileNotFoundError, match="pushenv-train --algo dqn --scenario random --seed 0"):
        pushenv_agents.load_agent("dqn", "random")
    with pytest.raises(FileNotFoundError, match="--scenario noisy --seed 2 --ship-as dqn-noisy-seed2"):
        pushenv_agents.load_agent("dqn", "noisy", seed=2)  # the noisy scenario's agents are trained under noise


def test_agent_names_and_model_folder_have_one_source() -> None:
    import pushenv_agents.config
    import pushenv_agents.paths

    assert pushenv_agents.AGENT_NAMES is pushenv_agents.paths.AGENT_NAMES
    assert pushenv_agents.AGENT_NAMES == (*pushenv_agents.config.ALGOS, "bc")  # the RL algorithms, then BC
    assert pushenv_agents.SHIPPED_MODELS_DIR is pushenv_agents.paths.SHIPPED_MODELS_DIR
    sources = [p.read_text() for p in Path(pushenv_agents.__file__).parent.glob("*.py")]
    assert sum(s.count('("ppo", "dqn")') for s in sources) == 1
    assert sum(s.count('/ "models"') for s in sources) == 2  # the shipped folder and the user's


def test_training_is_reproducible_from_its_seed(tmp_path: Path) -> None:
    """The same configuration trains the same weights: the shipped commands reproduce their models."""
    import torch

    from pushenv_agents.train import train

    params = []
    for run in ("a", "b"):
        out = train(tiny_config("ppo", tmp_path / run, 128), progress_bar=False)
        model = pushenv_agents.load_agent(out / "final_model.zip", "random").model
        params.append(torch.nn.utils.parameters_to_vector(model.policy.parameters()).detach())
    assert torch.equal(params[0], params[1])


def _snapshot(directory: Path) -> dict[str, tuple[bytes, int]]:
    return {
        str(p.relative_to(directory)): (p.read_bytes(), p.stat().st_mtime_ns)
        for p in directory.rglob("*")
        if p.is_file()
    }


def test_resume_of_a_copied_run_writes_only_into_the_copy(tmp_path: Path) -> None:
    """``--resume --output-dir COPY`` continues in COPY, although COPY/config.json names the original."""
    from pushenv_agents.train import main, train

    original, copy = tmp_path / "original", tmp_path / "copy"
    train(tiny_config("dqn", original, 128), progress_bar=False)
    shutil.copytree(original, copy)
    before = _snapshot(original)
    assert pushenv.io.load_json(copy / "config.json")["output_dir"] == str(original)

    assert main(["--resume", "--output-dir", str(copy), "--total-timesteps", "256", "--no-progress-bar"]) == 0
    assert _snapshot(original) == before  # not a byte nor a timestamp changed, nothing added
    assert sorted(p.name for p in tmp_path.iterdir()) == ["copy", "original"]
    saved = pushenv.io.load_json(copy / "config.json")
    assert saved["output_dir"] == str(copy) and saved["total_timesteps"] == 256
    assert (copy / "checkpoints" / "ckpt_256.zip").is_file()
    assert pushenv_agents.load_agent(copy / "final_model.zip", "random").model.num_timesteps >= 256


# -- user models and the rl extra -------------------------------------------------------------------


def test_ship_writes_to_the_user_folder_which_load_agent_searches_after_the_shipped_one(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from pushenv_agents.ship import ship
    from pushenv_agents.train import train

    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path / "data"))
    user = tmp_path / "data" / "pushenv" / "models"
    assert pushenv_agents.user_models_dir() == user
    shipped_before = _snapshot(pushenv_agents.SHIPPED_MODELS_DIR)
    out = train(tiny_config("ppo", tmp_path / "run", 128), progress_bar=False)

    mine = ship(out, "ppo-mine")
    assert mine == user / "ppo-mine.zip" and (user / "ppo-mine.json").is_file()
    assert pushenv_agents.load_agent("ppo-mine").path == mine
    ship(out, "ppo-paper-seed0")  # the shipped name: the shipped file still comes first
    assert pushenv_agents.load_agent("ppo", "paper").path == pushenv_agents.shipped_model_path("ppo", "paper")
    assert _snapshot(pushenv_agents.SHIPPED_MODELS_DIR) == shipped_before  # the package is never written

    monkeypatch.setattr(pushenv_agents.paths, "SHIPPED_MODELS_DIR", tmp_path / "no-shipped-models")
    assert (
        pushenv_agents.load_agent("ppo", "paper").path == user / "ppo-paper-seed0.zip"
    )  # fills in a missing shipped one
    assert pushenv_agents.model_path("ppo", "paper") == user / "ppo-paper-seed0.zip"
    with pytest.raises(ValueError, match=r"no model ppo-other\.zip in .*no-shipped-models.*data/pushenv/models"):
        pushenv_agents.load_agent("ppo-other")


def test_training_without_the_rl_extra_names_it_in_one_line(tmp_path: Path) -> None:
    code = (
        "import sys\n"
        "sys.modules['stable_baselines3'] = None  # as if not installed\n"
        "from agents.train import main\n"
        f"sys.exit(main(['--algo', 'ppo', '--output-dir', {str(tmp_path / 'run')!r}]))\n"
    )
    root = Path(__file__).resolve().parents[1]
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=root, timeout=120)
    assert done.returncode == 1
    assert done.stdout == ""
    assert done.stderr.strip().count("\n") == 0 and "Traceback" not in done.stderr
    assert 'pip install "pushenv[rl]"' in done.stderr
    assert not (tmp_path / "run").exists()


# -- predict on any batch, and on bad observations ---------------------------------------------------


def _bad_observations() -> dict[str, object]:
    good = np.stack([gym.make(pushenv.ENV_ID, scenario="random").reset(seed=s)[0] for s in range(3)])
    nan, inf, two_modes, half_mode = good.copy(), good.copy(), good.copy(), good.copy()
    nan[1, 0] = np.nan
    inf[2, 5] = -np.inf
    two_modes[0, 7:10] = [1.0, 1.0, 0.0]
    half_mode[1, 7:10] = [0.5, 0.5, 0.0]
    return {
        "nan": nan,
        "inf": inf,
        "two modes": two_modes,
        "half mode": half_mode,
        "9 columns": good[:, :9],
        "3-d": good[None],
        "0-d": np.float64(1.0),
        "text": [["a"] * 10],
    }


@pytest.mark.parametrize("algo", ["ppo", "dqn"])
def test_predict_refuses_bad_observations_with_the_decoders_error(algo: str, monkeypatch: pytest.MonkeyPatch) -> None:
    from pushenv.observation import decode

    policy = pushenv_agents.load_agent(algo, "random")

    def network_must_not_run(*args: object, **kwargs: object) -> None:
        raise AssertionError("the network saw a bad observation")

    monkeypatch.setattr(policy.model, "predict", network_must_not_run)
    for what, bad in _bad_observations().items():
        with pytest.raises(ValueError) as expected:
            decode(bad)
        with pytest.raises(ValueError) as got:
            policy.predict(bad)
        assert str(got.value) == str(expected.value), what


@pytest.mark.parametrize("algo", ["ppo", "dqn"])
@pytest.mark.parametrize("scenario", ["paper", "random"])
def test_predict_gives_one_int64_action_per_observation_for_any_batch(algo: str, scenario: str) -> None:
    policy = pushenv_agents.load_agent(algo, scenario)
    env = gym.make(pushenv.ENV_ID, scenario=scenario)
    batch = np.stack([env.reset(seed=s)[0] for s in range(5)])
    every = policy.predict(batch)[0]
    for n in (0, 1, 5):
        actions, state = policy.predict(batch[:n])
        assert actions.shape == (n,) and actions.dtype == np.int64 and state is None
        np.testing.assert_array_equal(actions, every[:n])
    one, _ = policy.predict(batch[2])
    assert one.shape == () and one.dtype == np.int64 and int(one) == every[2]  # 0-d, as SB3 for one observation
    raw, _ = policy.model.predict(batch[2], deterministic=True)
    assert np.shape(raw) == one.shape
    assert policy.predict(batch.tolist())[0].tolist() == every.tolist()  # lists are observations too


def test_resume_from_a_checkpoint_of_the_features_format_stops_instead_of_restarting(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from stable_baselines3 import PPO

    from pushenv_agents.train import main, train

    out = tmp_path / "run"
    train(tiny_config("ppo", out, 128), progress_bar=False)
    for path in (out / "checkpoints").glob("*.zip"):  # as made before the features moved into the policy
        old = PPO("MlpPolicy", gym.make(pushenv.ENV_ID), n_steps=16, batch_size=16, device="cpu")
        old.observation_space = feature_space()
        old.save(path)
    before = _snapshot(out)
    assert main(["--resume", "--output-dir", str(out), "--total-timesteps", "256", "--no-progress-bar"]) == 2
    assert "python -m pushenv_agents.convert" in capsys.readouterr().err
    assert _snapshot(out) == before
