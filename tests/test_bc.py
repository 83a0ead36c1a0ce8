"""The behaviour-cloning agent ``bc``: trained from a Minari dataset of a planner's episodes
(``scripts.train_bc``), it does better than its untrained policy, ships as plain PPO files with
cards, and is a row of the comparison across its seeds."""

from __future__ import annotations

import hashlib
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
pytest.importorskip("minari")

import pushenv_agents  # noqa: E402
from pushenv.io import load_json  # noqa: E402
from pushenv_agents.bc import BCConfig, action_accuracy, build_student, split_episodes  # noqa: E402
from scripts import compare, train_bc  # noqa: E402
from scripts.demos import run_episode  # noqa: E402
from tests.conftest import _coarse_planner_kwargs, coarse_planner_ids  # noqa: E402

DEMONSTRATOR = "approach-push"  # on the coarse grids it solves some paper starts, built in seconds


@pytest.fixture(scope="module")
def trained(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Two bc seeds on paper from 20 demonstrations of the coarse approach-push planner, shipped
    into ``<run>/models`` (the user's folder moved to the run's)."""
    run = tmp_path_factory.mktemp("bc")
    with pytest.MonkeyPatch.context() as monkeypatch:
        monkeypatch.setenv("XDG_DATA_HOME", str(run / "data"))
        coarse_planner_ids(monkeypatch, _coarse_planner_kwargs(run / "cache"))
        argv = ["--scenario", "paper", "--seeds", "0", "1", "--demonstrator", DEMONSTRATOR, "--episodes", "20"]
        argv += ["--first-seed", "0", "--epochs", "300", "--batch-size", "16", "--learning-rate", "3e-3"]
        argv += ["--out", str(run / "out"), "--into", str(run / "models")]
        assert train_bc.main([*argv, "--no-progress"]) == 0
        monkeypatch.setattr("sys.argv", ["pytest"])
    return run


def demonstrated(run: Path) -> list[tuple[int, np.ndarray, np.ndarray]]:
    """(seed, observations acted in, actions) of the successful demonstrations, read back by Minari."""
    import minari

    with pytest.MonkeyPatch.context() as monkeypatch:
        monkeypatch.setenv("MINARI_DATASETS_PATH", str(run / "out" / "datasets"))
        dataset = minari.load_dataset(f"pushenv/paper/{DEMONSTRATOR}-bc-v0")
        seeds = [m["seed"] for m in dataset.storage.get_episode_metadata(range(dataset.total_episodes))]
        return [
            (seed, e.observations[:-1], e.actions)
            for seed, e in zip(seeds, dataset.iterate_episodes())
            if e.infos["is_success"][-1]
        ]


def test_bc_improves_on_its_untrained_policy(trained: Path) -> None:
    demos = demonstrated(trained)
    assert 2 <= len(demos) < 20  # the demonstrator solves some starts, not all
    train, _ = split_episodes(len(demos), BCConfig().validation_fraction, seed=0)
    observations = np.concatenate([demos[i][1] for i in train])
    actions = np.concatenate([demos[i][2] for i in train])
    untrained = build_student("paper", 0)
    bc = pushenv_agents.load_agent("bc", "paper", seed=0, models_dir=trained / "models")
    assert action_accuracy(bc.model, observations, actions) >= 0.9
    assert action_accuracy(untrained, observations, actions) <= 0.5
    env = gym.make("pushenv/Push-v0", scenario="paper")
    starts = [demos[i][0] for i in train]
    solved_bc = sum(run_episode(env, bc, seed).success for seed in starts)
    solved_untrained = sum(run_episode(env, untrained, seed).success for seed in starts)
    assert solved_bc >= len(starts) - 1 and solved_untrained < solved_bc


def test_bc_ships_as_plain_ppo_files_with_cards(trained: Path) -> None:
    from stable_baselines3 import PPO

    from pushenv_agents.loading import load_model

    models = trained / "models"
    assert sorted(p.name for p in models.iterdir()) == [
        "bc-paper-seed0.json", "bc-paper-seed0.zip", "bc-paper-seed1.json", "bc-paper-seed1.zip"
    ]  # fmt: skip
    assert pushenv_agents.available_seeds("bc", "paper", models) == [0, 1]
    for seed in (0, 1):
        path = models / f"bc-paper-seed{seed}.zip"
        card = load_json(models / f"bc-paper-seed{seed}.json")
        assert card["algo"] == "bc" and card["scenario"] == "paper" and card["config"]["seed"] == seed
        assert card["model_sha256"] == hashlib.sha256(path.read_bytes()).hexdigest()
        demos = card["config"]["demonstrations"]
        assert demos["episodes"] == 20 and demos["demonstrator"] == DEMONSTRATOR
        assert card["config"]["env_steps"] == demos["env_steps"] > 0
        assert card["training_wall_time_s"] > 0 and card["config"]["budget_wall_time_s"] > card["training_wall_time_s"]
        assert card["command"].startswith("pushenv-train-bc ")
        plain, checked = PPO.load(path, device="cpu"), load_model(path)
        obs = gym.make("pushenv/Push-v0", scenario="paper").reset(seed=3)[0]
        assert plain.predict(obs, deterministic=True)[0] == checked.predict(obs, deterministic=True)[0]
    from pushenv.sb3_vec import make_sb3_vec_env

    tuned = PPO.load(models / "bc-paper-seed0.zip", env=make_sb3_vec_env(64, seed=0, scenario="paper"), device="cpu")
    before = [p.detach().clone() for p in tuned.policy.parameters()]
    tuned.learn(total_timesteps=2048)  # one PPO update of the recipe's rollout: the file fine-tunes as it is
    assert tuned.num_timesteps == 2048
    assert not all(np.array_equal(x, y.detach()) for x, y in zip(before, tuned.policy.parameters()))
    a, b = (pushenv_agents.load_agent("bc", "paper", seed=s, models_dir=models) for s in (0, 1))
    assert not all(np.array_equal(x, y) for x, y in zip(a.model.policy.parameters(), b.model.policy.parameters()))


def test_a_missing_bc_model_names_its_command(tmp_path: Path) -> None:
    from pushenv import policies

    why = policies.check("bc", "random", tmp_path)
    assert why is not None and "pushenv-train-bc --scenario random --seeds 0" in why
    with pytest.raises(FileNotFoundError, match="train it with pushenv-train-bc --scenario noisy --seeds 2"):
        pushenv_agents.load_agent("bc", "noisy", seed=2, models_dir=tmp_path)


def test_bc_is_a_row_of_the_comparison_across_its_seeds(trained: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    out = trained / "results"
    argv = ["--protocols", "paper-small", "--policies", "bc", "straight", "--agent-models", str(trained / "models")]
    assert compare.main([*argv, "--out", str(out), "--workers", "1", "--no-progress"]) == 0
    doc = load_json(out / "paper-small.json")
    assert [s["policy"] for s in doc["summary"]] == ["bc@0", "bc@1", "straight"]
    agg = doc["aggregates"]["bc"]
    assert agg["seeds"] == [0, 1] and agg["success_rate"]["per_seed"] == [s["success_rate"] for s in doc["summary"][:2]]
    assert "| bc (2 seeds) | 2 x 5 | " in (out / "paper-small.md").read_text()
    assert "| bc (2 seeds) |" in capsys.readouterr().out


RERUN = ["--scenario", "paper", "--seeds", "0", "--demonstrator", DEMONSTRATOR, "--episodes", "20", "--first-seed", "0"]
RERUN += ["--epochs", "1", "--batch-size", "16", "--no-ship", "--no-progress"]


def _copy_of_the_run(trained: Path, tmp_path: Path) -> Path:
    import shutil

    copy = tmp_path / "copy"
    shutil.copytree(trained / "out", copy)
    return copy


def test_a_run_again_reads_its_own_folders_demonstrations(trained: Path, tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    """A copied run folder whose record names where it was first written reads the copy's dataset."""
    from pushenv.io import atomic_write_json

    copy = _copy_of_the_run(trained, tmp_path)
    record = load_json(copy / "demos.json")
    atomic_write_json(copy / "demos.json", {**record, "root": str(tmp_path / "gone" / "datasets")})
    assert train_bc.main([*RERUN, "--out", str(copy)]) == 0
    assert f"read back from {copy / 'datasets'}" in capsys.readouterr().err
    config = load_json(copy / "seed0" / "config.json")
    assert config["demo_episodes_used"] == record["successful_episodes"] and "root" not in config["demonstrations"]
    assert not (tmp_path / "gone").exists()


def test_a_run_folder_of_another_dataset_or_a_damaged_one_is_refused(trained: Path, tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    copy = _copy_of_the_run(trained, tmp_path)
    other = ["--scenario", "random", *RERUN[2:]]
    assert train_bc.main([*other, "--out", str(copy)]) == 2  # another scenario's run into the same folder
    assert f"holds the run of 'pushenv/paper/{DEMONSTRATOR}-bc-v0'" in capsys.readouterr().err
    record = load_json(copy / "demos.json")
    (copy / "demos.json").write_text("[1, 2]")
    assert train_bc.main([*RERUN, "--out", str(copy)]) == 2
    assert "demos.json: not a demonstrations record" in capsys.readouterr().err
    (copy / "demos.json").write_text(__import__("json").dumps(record))
    data = next((copy / "datasets").rglob("main_data.hdf5"))
    data.write_bytes(data.read_bytes()[:2000])  # truncated
    assert train_bc.main([*RERUN, "--out", str(copy)]) == 2
    assert "not a readable dataset" in capsys.readouterr().err
    model = Path("seed0") / "best_model.zip"
    assert (copy / model).read_bytes() == (trained / "out" / model).read_bytes()  # nothing trained on it


def test_bad_demonstrations_are_refused_before_any_episode(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    base = ["--scenario", "paper", "--seeds", "0", "--episodes", "3", "--out", str(tmp_path / "o"), "--no-ship"]
    assert train_bc.main([*base, "--demonstrator", "ppo"]) == 2
    assert "--demonstrator 'ppo' names every training seed; give one, e.g. ppo@0" in capsys.readouterr().err
    assert train_bc.main([*base, "--first-seed", "9998"]) == 2
    assert "must stay below 10000" in capsys.readouterr().err
    assert train_bc.check_demonstrations(train_bc.build_parser().parse_args([*base, "--demonstrator", "ppo@0"])) == (
        "pushenv/paper/ppo_0-bc-v0"
    )
    assert not (tmp_path / "o").exists()
