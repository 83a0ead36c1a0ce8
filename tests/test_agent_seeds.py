"""Every training seed of an agent is addressable: model files per seed, ``load_agent(..., seed=)``,
``ppo@k`` policy names, ``--agent-models``, the comparison's expansion into seeds, shipping a
sweep; and end to end, a two-seed sweep shipped and compared across seeds."""

from __future__ import annotations

import pickle
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import pushenv_agents
import pushenv_agents.paths
from pushenv import policies
from pushenv.evaluation.policies import PolicyRequest, RegistryBuilder
from pushenv.io import atomic_write_json, load_json
from scripts import compare, ship_sweep
from scripts.policies import build_policy, check_policy_names, default_policies

pytest.importorskip("stable_baselines3")


@pytest.fixture
def models(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A models folder with ppo on paper for seeds 0 and 2 (copies of the shipped seed 0), and an
    empty user folder."""
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path / "data"))
    folder = tmp_path / "models"
    folder.mkdir()
    for seed in (0, 2):
        shutil.copyfile(pushenv_agents.shipped_model_path("ppo", "paper"), folder / f"ppo-paper-seed{seed}.zip")
    (folder / "ppo-paper-seed1.json").write_text("{}")  # a card without its model is no seed
    (folder / "ppo-paper-seedx.zip").write_bytes(b"")  # nor is a file of another name
    (folder / "ppo-paper-seed01.zip").write_bytes(b"")
    return folder


def test_model_files_are_named_per_seed_and_listed(models: Path) -> None:
    assert pushenv_agents.available_seeds("ppo", "paper", models) == [0, 2]
    assert pushenv_agents.available_seeds("ppo", "random", models) == []
    assert pushenv_agents.available_seeds("ppo", "paper") == [0, 1, 2, 3, 4]  # the shipped folder (the user's is empty)
    assert pushenv_agents.paths.model_stem("dqn", "noisy", 4) == "dqn-noisy-seed4"
    assert pushenv_agents.paths.MODEL_SCENARIO["noisy"] == "noisy"
    assert pushenv_agents.model_path("ppo", "paper", models_dir=models) == models / "ppo-paper-seed0.zip"
    assert pushenv_agents.model_path("ppo", "paper", 2, models) == models / "ppo-paper-seed2.zip"
    assert pushenv_agents.model_path("ppo", "paper") == pushenv_agents.SHIPPED_MODELS_DIR / "ppo-paper-seed0.zip"
    assert pushenv_agents.shipped_model_path("dqn", "random", 3).name == "dqn-random-seed3.zip"
    for bad in (-1, True, 1.0, "1"):
        with pytest.raises(ValueError, match="seed must be an integer >= 0"):
            pushenv_agents.model_path("ppo", "paper", bad)  # type: ignore[arg-type]


def test_load_agent_by_seed(models: Path) -> None:
    policy = pushenv_agents.load_agent("ppo", "paper", seed=2, models_dir=models)
    assert policy.path == models / "ppo-paper-seed2.zip" and policy.name == "ppo@2"
    assert pushenv_agents.load_agent("ppo", "paper", models_dir=models).path == models / "ppo-paper-seed0.zip"
    assert pushenv_agents.load_agent("ppo", "paper", seed=0).path == pushenv_agents.shipped_model_path(
        "ppo", "paper", 0
    )
    assert pushenv_agents.load_agent("ppo-paper-seed2", models_dir=models).path == models / "ppo-paper-seed2.zip"
    with pytest.raises(FileNotFoundError, match=r"ppo-paper-seed1\.zip .*available seeds: \[0, 2\]"):
        pushenv_agents.load_agent("ppo", "paper", seed=1, models_dir=models)
    with pytest.raises(FileNotFoundError, match=r"no seed of it is there.*--scenario noisy --seed 0"):
        pushenv_agents.load_agent("dqn", "noisy", models_dir=models)
    with pytest.raises(ValueError, match="seed must be an integer >= 0, got -1"):
        pushenv_agents.load_agent("ppo", "paper", seed=-1)
    with pytest.raises(ValueError, match="applies to the agent names"):
        pushenv_agents.load_agent(models / "ppo-paper-seed2.zip", seed=2)


def test_the_user_folder_fills_in_a_missing_seed(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path / "data"))
    user = pushenv_agents.user_models_dir()
    user.mkdir(parents=True)
    shutil.copyfile(pushenv_agents.shipped_model_path("ppo", "paper"), user / "ppo-paper-seed7.zip")
    shutil.copyfile(pushenv_agents.shipped_model_path("ppo", "paper"), user / "ppo-paper-seed0.zip")
    assert pushenv_agents.available_seeds("ppo", "paper") == [0, 1, 2, 3, 4, 7]  # shipped 0-4, the user's 7
    assert pushenv_agents.model_path("ppo", "paper", 7) == user / "ppo-paper-seed7.zip"
    assert pushenv_agents.model_path("ppo", "paper", 0) == pushenv_agents.shipped_model_path(
        "ppo", "paper", 0
    )  # shipped first


def test_agent_policy_names_with_a_seed(models: Path) -> None:
    """``ppo``, ``ppo@k`` and model files: one lookup checks the name and finds what builds it."""
    assert policies.spec("ppo").kwargs == {"agent": "ppo"}
    assert policies.spec("dqn@3").kwargs == {"agent": "dqn", "seed": 3}
    assert policies.spec("dqn@3").family == "<agent>@<seed>"
    assert policies.spec("runs/ppo@3/best_model.zip").kwargs == {"file": "runs/ppo@3/best_model"}
    for bad in ("ppo@x", "ppo@01", "ppo@", "ppo@-1"):
        with pytest.raises(ValueError, match=r"not a valid name of the form <agent>@<seed> .*no training seed"):
            policies.spec(bad)
    check_policy_names(["ppo@2", "ppo", "straight"], ("paper",), models)
    with pytest.raises(ValueError, match=r"'ppo@1': no ppo model of seed 1 for scenario 'paper' .*seeds: \[0, 2\]"):
        check_policy_names(["ppo@1"], ("paper",), models)
    with pytest.raises(ValueError, match=r"policy 'ppo@x': not a valid name of the form <agent>@<seed>"):
        check_policy_names(["ppo@x"], ("paper",), models)
    with pytest.raises(ValueError, match=r"'ppo': no ppo model for scenario 'random'"):
        check_policy_names(["ppo"], ("paper", "random"), models)
    assert policies.variants("ppo", "paper", models) == ["ppo@0", "ppo@2"]
    chosen, notes = default_policies(("paper",), models)
    assert [r.name for r in chosen][-1] == "ppo" and not {"dqn", "bc"} & {r.name for r in chosen}
    assert len(notes) == 2 and notes[0].startswith("dqn skipped: no dqn model for scenario 'paper'")
    assert notes[1].startswith("bc skipped: no bc model for scenario 'paper'")
    assert build_policy(PolicyRequest("ppo@2"), "paper", models_dir=models).path == models / "ppo-paper-seed2.zip"  # type: ignore[attr-defined]
    with pytest.raises(ValueError, match=r"policy 'ppo@1': .*available seeds: \[0, 2\]"):
        build_policy(PolicyRequest("ppo@1"), "paper", models_dir=models)
    build = RegistryBuilder(progress=False, models_dir=models)
    assert pickle.loads(pickle.dumps(build)) == build
    assert build(PolicyRequest("ppo"), "paper").path == models / "ppo-paper-seed0.zip"  # type: ignore[attr-defined]


def test_the_comparison_expands_an_agent_into_its_seeds(models: Path, tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    specs, expanded = compare.expand_agents(
        [PolicyRequest("straight"), PolicyRequest("ppo"), PolicyRequest("dqn")], "paper", models
    )
    assert [s.label for s in specs] == ["straight", "ppo@0", "ppo@2"] and expanded == ["ppo", "dqn"]
    argv = ["--protocols", "paper-small", "--agent-models", str(models), "--out", str(tmp_path / "out")]
    protocols, specs, notes = compare.resolve(compare.build_parser().parse_args(argv))
    assert "ppo" in [s.name for s in specs] and "dqn" not in [s.name for s in specs]
    assert notes[0].startswith("dqn skipped: no dqn model for scenario 'paper'")
    kept, aggregate = compare.specs_for(specs, "paper", False, [], models)
    assert [s.label for s in kept][-2:] == ["ppo@0", "ppo@2"] and "ppo" in aggregate
    assert compare.main([*argv, "--policies", "ppo", "ppo@0"]) == 2
    assert "repeats a policy once the agents' seeds are listed" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exit_:
        compare.main(["--agent-models", str(tmp_path / "nowhere"), "--out", str(tmp_path / "out")])
    assert exit_.value.code == 2 and "--agent-models" in capsys.readouterr().err


def fake_sweep(folder: Path, trials: list[str]) -> Path:
    atomic_write_json(folder / "sweep.json", {"grid": {}, "trials": {t: {"status": "done"} for t in trials}})
    return folder


def test_ship_sweep_refuses_a_folder_that_is_no_sweep_and_names_that_clash(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    (tmp_path / "empty").mkdir()
    with pytest.raises(SystemExit) as exit_:
        ship_sweep.main([str(tmp_path / "empty"), "--into", str(tmp_path / "models")])
    assert exit_.value.code == 2 and "is no sweep: it holds no sweep.json" in capsys.readouterr().err
    (tmp_path / "hp").mkdir()
    clash = fake_sweep(tmp_path / "hp", ["ppo-paper-seed0-n_steps=32", "ppo-paper-seed0-n_steps=64", "ppo-paper-seed1"])
    with pytest.raises(SystemExit):
        ship_sweep.main([str(clash), "--into", str(tmp_path / "models")])
    err = capsys.readouterr().err
    assert (
        "would ship under the same name (ppo-paper-seed0: ppo-paper-seed0-n_steps=32, ppo-paper-seed0-n_steps=64)"
        in err
    )
    assert ship_sweep.model_names(fake_sweep(tmp_path, ["dqn-random-seed4-n_steps=5"])) == {
        "dqn-random-seed4-n_steps=5": "dqn-random-seed4"  # one value of a hyperparameter: no clash
    }
    assert not (tmp_path / "models").exists()


@pytest.mark.slow
def test_a_two_seed_sweep_shipped_and_compared_across_seeds(
    tmp_path: Path, coarse_registry: dict, capsys
) -> None:  # type: ignore[no-untyped-def]
    """``scripts.sweep`` (2 seeds, 2000 steps each), ``scripts.ship_sweep --into``, then
    ``scripts.compare --policies ppo repush-best --agent-models`` (repush-best on the coarse grids)."""

    sweep = tmp_path / "sweep"
    command = [sys.executable, "-m", "scripts.sweep", "--out", str(sweep), "--algos", "ppo", "--scenarios", "paper"]
    command += ["--seeds", "0", "1", "--total-timesteps", "2000", "--eval-freq", "1000", "--n-eval-episodes", "2"]
    command += ["--checkpoint-freq", "1000", "--protocols", "paper-small", "--workers", "1", "--no-progress"]
    subprocess.run(command, check=True, capture_output=True, text=True)
    (sweep / "ppo-paper-seed1" / "eval.json").rename(sweep / "eval.json.aside")  # an unfinished trial is left out
    models = tmp_path / "models"
    assert ship_sweep.main([str(sweep), "--into", str(models)]) == 0
    assert sorted(p.name for p in models.iterdir()) == ["ppo-paper-seed0.json", "ppo-paper-seed0.zip"]
    assert "not finished, not shipped: ppo-paper-seed1" in capsys.readouterr().out
    (sweep / "eval.json.aside").rename(sweep / "ppo-paper-seed1" / "eval.json")
    assert ship_sweep.main([str(sweep), "--into", str(models)]) == 0
    assert pushenv_agents.available_seeds("ppo", "paper", models) == [0, 1]
    card = load_json(models / "ppo-paper-seed1.json")
    assert card["name"] == "ppo-paper-seed1" and card["config"]["seed"] == 1
    assert card["command"].startswith("pushenv-sweep --out ") and "--seeds 0 1" in card["command"]

    out = tmp_path / "results"
    argv = ["--protocols", "paper-small", "--policies", "ppo", "repush-best", "--agent-models", str(models)]
    assert compare.main([*argv, "--out", str(out), "--workers", "1", "--no-progress"]) == 0
    doc = load_json(out / "paper-small.json")
    assert [s["policy"] for s in doc["summary"]] == ["ppo@0", "ppo@1", "repush-best"]
    assert set(doc["runs"]) == {"ppo@0", "ppo@1", "repush-best"} and len(doc["runs"]["ppo@1"]) == 5
    agg = doc["aggregates"]["ppo"]
    rates = [s["success_rate"] for s in doc["summary"][:2]]
    assert agg["seeds"] == [0, 1] and agg["success_rate"]["per_seed"] == rates
    for estimator in ("mean", "iqm"):
        interval = agg["success_rate"][estimator]
        assert interval["estimate"] == pytest.approx(sum(rates) / 2)
        assert min(rates) - 1e-12 <= interval["low"] <= interval["estimate"] <= interval["high"] <= max(rates) + 1e-12
    poi = agg["probability_of_improvement"]
    assert poi["reference"] == "repush-best" and 0.0 <= poi["low"] <= poi["estimate"] <= poi["high"] <= 1.0
    assert set(doc["mcnemar"]) == {"repush-best"}
    table = (out / "paper-small.md").read_text()
    assert "| ppo (2 seeds) | 2 x 5 | " in table and " *across seeds* | " in table
    assert "| ppo@0 |" not in table
    assert "Across training seeds (95 % stratified-bootstrap intervals over seeds, 5000 resamples):" in table
    per_seed = ", ".join(f"{100 * r:.1f} %" for r in rates)
    assert f"| ppo | 0, 1 | {per_seed} | " in table and "P(better than `repush-best`) [95 % CI]" in table
    printed = capsys.readouterr().out
    assert "| ppo (2 seeds) |" in printed
    assert (out / "paper-small_success.png").read_bytes()[:4] == b"\x89PNG"
    assert (out / "learning_curves_paper.png").is_file()  # the cards of --agent-models, across seeds
