"""scripts.holdout: held-out training-side episodes, never the protocols' seeds."""

from __future__ import annotations

import json

import pytest

from pushenv.evaluation.protocols import EVAL_SEED_FLOOR
from pushenv.scenarios import SCENARIOS
from scripts.holdout import holdout_protocol, main


def test_holdout_protocol_is_the_block_of_seeds_asked_for() -> None:
    protocol = holdout_protocol("random", 5, 8000)
    assert [e.seed for e in protocol.episodes] == [8000, 8001, 8002, 8003, 8004]
    assert protocol.scenario == "random" and protocol.noise is None


def test_holdout_noise_scale_multiplies_the_scenario_noise() -> None:
    base = SCENARIOS["noisy"].noise
    noise = holdout_protocol("noisy", 2, 0, noise_scale=3.0).world_noise
    assert noise.wheel_slip_std == pytest.approx(3 * base.wheel_slip_std)
    assert noise.push_deflection_std == pytest.approx(3 * base.push_deflection_std)


def test_holdout_refuses_the_protocols_seeds_and_noise_without_noise() -> None:
    holdout_protocol("random", 2, EVAL_SEED_FLOOR - 2)  # the last seed below the floor is allowed
    with pytest.raises(ValueError, match=f"reaches seed {EVAL_SEED_FLOOR}.*below {EVAL_SEED_FLOOR}"):
        holdout_protocol("random", 2, EVAL_SEED_FLOOR - 1)
    with pytest.raises(ValueError, match="'random' has no noise"):
        holdout_protocol("random", 2, 0, noise_scale=2.0)


def test_holdout_command_prints_the_table_and_writes_the_record(tmp_path, capsys) -> None:
    out = tmp_path / "holdout.json"
    code = main(["straight", "--scenario", "random", "--episodes", "3", "--workers", "1", "--no-progress",
                 "--json", str(out)])  # fmt: skip
    assert code == 0
    assert "| straight | 3 |" in capsys.readouterr().out
    record = json.loads(out.read_text())
    assert [e["seed"] for e in record["runs"]["straight"]] == [8000, 8001, 8002]


def test_holdout_command_bad_input_is_exit_2_naming_it(capsys) -> None:
    assert main(["straight", "--scenario", "random", "--first-seed", "9999", "--episodes", "2"]) == 2
    assert "below 10000" in capsys.readouterr().err
    assert main(["no-such-policy", "--scenario", "random", "--episodes", "2"]) == 2
    assert "no-such-policy" in capsys.readouterr().err


def test_holdout_refuses_a_repeated_policy_naming_it(tmp_path, capsys) -> None:
    out = tmp_path / "holdout.json"
    assert main(["straight", "straight", "--scenario", "random", "--episodes", "2", "--json", str(out)]) == 2
    err = capsys.readouterr().err
    assert "repeats a policy: ['straight']" in err
    assert not out.exists()  # refused before any episode ran


def test_holdout_runs_an_agent_name_on_every_shipped_seed(tmp_path, monkeypatch, capsys) -> None:
    pytest.importorskip("stable_baselines3")
    import pushenv_agents

    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path / "data"))  # the shipped models only
    seeds = pushenv_agents.available_seeds("ppo", "random")
    assert len(seeds) >= 2
    out = tmp_path / "holdout.json"
    code = main(["ppo", "--scenario", "random", "--episodes", "1", "--workers", "1", "--no-progress",
                 "--json", str(out)])  # fmt: skip
    assert code == 0
    table = capsys.readouterr().out
    record = json.loads(out.read_text())
    assert list(record["runs"]) == [f"ppo@{k}" for k in seeds]
    assert f"| ppo ({len(seeds)} seeds) | {len(seeds)} x 1 |" in table
    assert set(record["aggregates"]["ppo"]["runs"]) == set(record["runs"])
    assert main(["ppo", "ppo@0", "--scenario", "random", "--episodes", "1"]) == 2
    assert "repeats a policy once the agents' seeds are listed: ['ppo@0']" in capsys.readouterr().err


def test_a_results_file_over_a_policys_model_file_is_refused(tmp_path, capsys) -> None:
    """``--json my.zip`` of a command that evaluates ``my.zip`` would replace the model by its results."""
    pytest.importorskip("stable_baselines3")
    import shutil

    import pushenv_agents
    from scripts import unseen

    model = tmp_path / "m.zip"
    shutil.copyfile(pushenv_agents.shipped_model_path("ppo", "paper", 0), model)
    before = model.read_bytes()
    argv = [str(model), "--scenario", "paper", "--episodes", "2", "--no-progress"]
    assert main([*argv, "--workers", "1", "--json", str(model)]) == 2
    assert "--json" in capsys.readouterr().err
    assert unseen.main([*argv, "--json", str(tmp_path / "." / "m.zip")]) == 2
    assert "is the model file of policy" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exit_:  # a .zip is no figure's name: refused while parsing
        unseen.main([*argv, "--figure", str(model)])
    assert exit_.value.code == 2 and "argument --figure" in capsys.readouterr().err
    assert model.read_bytes() == before


def test_an_agent_seeds_model_file_is_protected_and_a_planners_name_is_no_file(tmp_path, monkeypatch, capsys) -> None:
    """``ppo@7`` and ``ppo`` name model files in the model folders: a results file there is refused;
    a planner names none, so ``--json repush-best`` is an ordinary file name."""
    pytest.importorskip("stable_baselines3")
    import shutil

    import pushenv_agents

    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path / "data"))
    mine = pushenv_agents.user_models_dir() / "ppo-random-seed7.zip"
    mine.parent.mkdir(parents=True)
    shutil.copyfile(pushenv_agents.shipped_model_path("ppo", "random", 0), mine)
    before = mine.read_bytes()
    for name in ("ppo@7", "ppo"):
        argv = [name, "--scenario", "random", "--episodes", "2", "--workers", "1", "--no-progress"]
        assert main([*argv, "--json", str(mine)]) == 2
        assert "is the model file of policy 'ppo@7'" in capsys.readouterr().err
    assert mine.read_bytes() == before
    monkeypatch.chdir(tmp_path)
    argv = ["repush-best", "--scenario", "paper", "--episodes", "2", "--workers", "1", "--no-progress"]
    assert main([*argv, "--json", "repush-best"]) == 0
    assert json.loads((tmp_path / "repush-best").read_text())["episodes"] == 2
