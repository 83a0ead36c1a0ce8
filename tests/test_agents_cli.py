"""The training command refuses bad input with an argparse error before any training work starts.

Each case calls ``pushenv_agents.train.main`` with ``pushenv_agents.train.train`` replaced by a function that
fails the test, so a check that only ran after (or during) training would be caught; one case runs
the real ``python -m scripts.train`` to check the exit code and stderr of the installed entry point.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

import pushenv_agents.train
from pushenv_agents.cli import parse_hyperparameters
from pushenv_agents.train import main

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def no_training(monkeypatch: pytest.MonkeyPatch) -> None:
    def refuse(*args: object, **kwargs: object) -> None:
        raise AssertionError("training started although the command line was bad")

    monkeypatch.setattr(pushenv_agents.train, "train", refuse)


def run_main_expecting_usage_error(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    """main(argv) must exit with code 2 and an argparse message on stderr; return the message."""
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    assert exit_info.value.code == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err.startswith("usage: pushenv-train"), captured.err
    return captured.err


@pytest.mark.parametrize(
    ("hp", "expected"),
    [
        ("learning_rate=abc", ["learning_rate", "'abc'", "a number"]),
        ("n_steps=1.5", ["n_steps", "'1.5'", "an integer"]),  # refused, not truncated to 1
        ("n_steps=lots", ["n_steps", "'lots'", "an integer"]),
        ("net_arch=64,x", ["net_arch", "'64,x'", "comma-separated integers"]),
        ("net_arch=", ["net_arch", "comma-separated integers"]),
        ("no_such_thing=1", ["unknown PPOConfig hyperparameter 'no_such_thing'", "learning_rate"]),
        ("to_sb3_kwargs=1", ["unknown PPOConfig hyperparameter 'to_sb3_kwargs'"]),  # a method, not a field
        ("learning_starts=10", ["'learning_starts' is a DQNConfig hyperparameter"]),
        ("learning_rate", ["'learning_rate'", "expected NAME=VALUE"]),
        ("=3", ["'=3'", "expected NAME=VALUE"]),
        ("learning_rate=2.0", ["PPOConfig.learning_rate", "2.0"]),  # out of range: the config's own check
        ("gamma=nan", ["PPOConfig.gamma", "nan"]),
    ],
)
def test_bad_hyperparameters_are_usage_errors_naming_the_item(
    hp: str, expected: list[str], no_training: None, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    message = run_main_expecting_usage_error(["--hp", hp, "--output-dir", str(tmp_path / "run")], capsys)
    for part in expected:
        assert part in message, (part, message)
    assert not (tmp_path / "run").exists()


def test_good_hyperparameters_are_typed_like_the_fields() -> None:
    overrides = parse_hyperparameters(["learning_rate=1e-3", "n_steps=1e3", "net_arch=32, 16"], "ppo")
    assert overrides == {"learning_rate": 1e-3, "n_steps": 1000, "net_arch": (32, 16)}
    assert type(overrides["n_steps"]) is int
    assert parse_hyperparameters(["learning_starts=0"], "dqn") == {"learning_starts": 0}


@pytest.mark.parametrize("name", ["Bad/Name", "../escape", "PPO", "", "-x", "a b"])
def test_bad_ship_name_is_refused_before_training(
    name: str, no_training: None, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    message = run_main_expecting_usage_error([f"--ship-as={name}", "--output-dir", str(tmp_path / "run")], capsys)
    assert "--ship-as" in message and repr(name) in message


def test_resume_without_a_previous_run_is_an_error_naming_the_directory(
    no_training: None, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    missing = tmp_path / "no-such-run"
    message = run_main_expecting_usage_error(["--resume", "--output-dir", str(missing)], capsys)
    assert repr(str(missing)) in message and "does not exist" in message
    assert not missing.exists()

    empty = tmp_path / "empty"
    empty.mkdir()
    message = run_main_expecting_usage_error(["--resume", "--output-dir", str(empty)], capsys)
    assert repr(str(empty)) in message and "no previous run" in message
    assert list(empty.iterdir()) == []


def test_resume_of_a_damaged_saved_run_names_the_file(
    no_training: None, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run = tmp_path / "run"
    run.mkdir()
    (run / "config.json").write_text('{"algo": "ppo", "total_ti')  # truncated
    message = run_main_expecting_usage_error(["--resume", "--output-dir", str(run)], capsys)
    assert str(run / "config.json") in message and "not valid JSON" in message
    (run / "config.json").write_text(json.dumps({"algo": "ppo", "colour": "red"}))
    message = run_main_expecting_usage_error(["--resume", "--output-dir", str(run)], capsys)
    assert "colour" in message


def _saved_run(run: Path) -> dict[str, object]:
    """A whole config.json as ``train`` writes it, for ``run``."""
    from pushenv_agents.config import TrainConfig, config_to_dict

    return {**config_to_dict(TrainConfig(output_dir=str(run))), "command": "x", "wall_time_s": 1.0}


def _edited(saved: dict[str, object], edit: str) -> dict[str, object]:
    data = json.loads(json.dumps(saved))
    algo_config = data["algo_config"]
    if edit == "missing":
        del data["eval_freq"], data["shaping_weight"], algo_config["learning_rate"]
    elif edit == "unknown":
        data["colour"] = "red"
        algo_config["learning_starts"] = 10  # a DQNConfig field in a PPO run
    elif edit == "algo_config":
        data["algo_config"] = [1, 2]
    elif edit == "net_arch":
        algo_config["net_arch"] = 64
    elif edit == "noise_scales":
        data["noise_scales"] = "1,4"
    return data


@pytest.mark.parametrize(
    ("edit", "expected"),
    [
        ("missing", ["lacks the field(s) ['eval_freq', 'shaping_weight', 'algo_config.learning_rate']"]),
        ("unknown", ["holds the field(s) ['colour', 'algo_config.learning_starts']", "does not have"]),
        ("algo_config", ["algo_config is a list, not an object of hyperparameters"]),
        ("net_arch", ["algo_config.net_arch is a number 64, not a list of layer widths"]),
        ("noise_scales", ["noise_scales is a string '1,4', not null or a list"]),
    ],
)
def test_resume_of_a_saved_run_with_a_missing_unknown_or_mistyped_field_names_it_and_the_file(
    edit: str, expected: list[str], no_training: None, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A field deleted by hand is refused, not filled in with its default, before any training; the
    run's folder is left as it was (not a byte, a file nor the folder's own timestamp changed)."""
    run = tmp_path / "run"
    run.mkdir()
    (run / "config.json").write_text(json.dumps(_edited(_saved_run(run), edit)))
    before = sorted((p.name, p.read_bytes(), p.stat().st_mtime_ns) for p in run.iterdir()), run.stat().st_mtime_ns
    message = run_main_expecting_usage_error(["--resume", "--output-dir", str(run)], capsys)
    assert f"cannot use the saved run {run / 'config.json'}" in message
    for part in expected:
        assert part in message, (part, message)
    after = sorted((p.name, p.read_bytes(), p.stat().st_mtime_ns) for p in run.iterdir()), run.stat().st_mtime_ns
    assert after == before


def test_resume_of_a_whole_saved_run_is_accepted(tmp_path: Path) -> None:
    from pushenv_agents.cli import parse_args
    from pushenv_agents.config import TrainConfig

    run = tmp_path / "run"
    run.mkdir()
    (run / "config.json").write_text(json.dumps(_saved_run(run)))
    config, args = parse_args(["--resume", "--output-dir", str(run)])
    assert args.resume and config == TrainConfig(output_dir=str(run))


def test_resume_of_a_run_saved_before_the_newer_fields_gives_them_what_it_did(tmp_path: Path) -> None:
    """A run saved before ``near_wall_fraction``, ``shaping_target`` and PPO's ``lr_schedule`` and
    ``activation`` existed resumes as it ran: no near-wall starts, the gap to the object, a
    constant rate, tanh layers."""
    from pushenv_agents.cli import parse_args

    run = tmp_path / "run"
    run.mkdir()
    saved = _saved_run(run)
    for name in ("near_wall_fraction", "near_wall_after", "shaping_target"):
        del saved[name]
    for name in ("lr_schedule", "activation"):
        del saved["algo_config"][name]
    (run / "config.json").write_text(json.dumps(saved))
    config, _ = parse_args(["--resume", "--output-dir", str(run)])
    assert (config.near_wall_fraction, config.near_wall_after, config.shaping_target) == (0.0, 0, "object")
    assert (config.algo_config.lr_schedule, config.algo_config.activation) == ("constant", "tanh")  # type: ignore[union-attr]


def test_resume_checks_hyperparameters_against_the_saved_algorithm(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    from pushenv_agents.config import DQNConfig, TrainConfig, config_to_dict

    run = tmp_path / "run"
    run.mkdir()
    saved = TrainConfig(algo="dqn", output_dir=str(run), algo_config=DQNConfig(buffer_size=1_000))
    (run / "config.json").write_text(json.dumps({**config_to_dict(saved), "command": "x"}))
    message = run_main_expecting_usage_error(["--resume", "--output-dir", str(run), "--hp", "n_steps=x"], capsys)
    assert "n_steps" in message
    message = run_main_expecting_usage_error(["--resume", "--output-dir", str(run), "--ship-as", "A/B"], capsys)
    assert "--ship-as" in message

    calls: list[tuple[TrainConfig, bool]] = []
    monkeypatch.setattr(
        pushenv_agents.train, "train", lambda config, resume, **kw: calls.append((config, resume)) or run
    )
    monkeypatch.setattr(pushenv_agents.train, "ship", lambda out, name: out / f"{name}.zip")
    args = ["--resume", "--output-dir", str(run), "--hp", "learning_starts=64", "--total-timesteps", "500"]
    assert main(args) == 0
    [(config, resume)] = calls
    assert resume and config.algo == "dqn" and config.total_timesteps == 500
    assert config.hyper == DQNConfig(buffer_size=1_000)  # the saved configuration, --hp only checked


def test_an_existing_run_or_a_file_as_output_dir_is_refused(
    no_training: None, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run = tmp_path / "run"
    run.mkdir()
    (run / "config.json").write_text("{}")
    message = run_main_expecting_usage_error(["--output-dir", str(run)], capsys)
    assert "already holds a run" in message and "--resume" in message
    a_file = tmp_path / "file"
    a_file.write_text("")
    message = run_main_expecting_usage_error(["--output-dir", str(a_file)], capsys)
    assert "is a file" in message


def test_the_script_exits_2_with_the_message_on_stderr(tmp_path: Path) -> None:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    result = subprocess.run(
        [sys.executable, "-m", "scripts.train", "--hp", "learning_rate=abc", "--output-dir", str(tmp_path / "r")],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 2, result.stderr
    assert "Traceback" not in result.stderr
    assert "--hp learning_rate='abc': expected a number" in result.stderr
    assert result.stdout == ""
    assert not (tmp_path / "r").exists()


def test_failure_cost_flag_sets_the_training_envs_cost(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from pushenv_agents.cli import parse_args

    config, _ = parse_args(["--failure-cost", "1000", "--output-dir", str(tmp_path / "run")])
    assert config.failure_cost == 1000.0
    message = run_main_expecting_usage_error(["--failure-cost", "-5", "--output-dir", str(tmp_path / "bad")], capsys)
    assert "failure_cost" in message and "-5" in message


def test_near_wall_fraction_flag_sets_the_config(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from pushenv_agents.cli import parse_args

    config, _ = parse_args(["--output-dir", str(tmp_path / "a")])
    assert config.near_wall_fraction == 0.0  # the recipe: the scenario's starts
    config, _ = parse_args(["--scenario", "random", "--near-wall-fraction", "0.25", "--output-dir", str(tmp_path)])
    assert (config.near_wall_fraction, config.near_wall_after) == (0.25, 0)
    argv = ["--scenario", "random", "--near-wall-fraction", "0.25", "--near-wall-after", "400000"]
    config, _ = parse_args([*argv, "--output-dir", str(tmp_path / "b")])
    assert (config.near_wall_fraction, config.near_wall_after) == (0.25, 400_000)
    message = run_main_expecting_usage_error(["--near-wall-after", "5", "--output-dir", str(tmp_path / "d")], capsys)
    assert "near_wall_after needs a near_wall_fraction" in message
    for value, scenario in (("2", "random"), ("0.25", "paper")):
        argv = ["--scenario", scenario, "--near-wall-fraction", value, "--output-dir", str(tmp_path / "c")]
        message = run_main_expecting_usage_error(argv, capsys)
        assert "near_wall_fraction" in message and (value in message or "'paper'" in message)


def test_shaping_target_flag_reaches_the_training_envs(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """``--shaping-target prepush`` sets the config, and ``train`` builds the training envs and the
    terminal step limit with it (the envs are caught before any model is built)."""
    from pushenv_agents import train as train_module
    from pushenv_agents import vec_wrappers
    from pushenv_agents.cli import parse_args

    config, _ = parse_args(["--output-dir", str(tmp_path / "a")])
    assert config.shaping_target == "object"  # the recipe
    config, _ = parse_args(["--shaping-target", "prepush", "--output-dir", str(tmp_path / "b")])
    assert config.shaping_target == "prepush"
    seen: dict[str, object] = {}
    real_env, real_limit = train_module.make_native_env, vec_wrappers.TerminalTimeLimit

    def make_native_env(*args: object, **kwargs: object) -> object:
        seen.setdefault("env", kwargs.get("shaping_target", "object"))
        return real_env(*args, **kwargs)  # type: ignore[arg-type]

    class Stop(Exception):
        pass

    def terminal_time_limit(venv: object, *args: object, **kwargs: object) -> object:
        seen["limit"] = real_limit(venv, *args, **kwargs).shaping_prepush  # type: ignore[arg-type]
        raise Stop

    monkeypatch.setattr(train_module, "make_native_env", make_native_env)
    monkeypatch.setattr(vec_wrappers, "TerminalTimeLimit", terminal_time_limit)
    with pytest.raises(Stop):
        train_module.train(config, progress_bar=False)
    assert seen == {"env": "prepush", "limit": 1.0}


def test_bootstrap_time_limit_flag(tmp_path: Path) -> None:
    from pushenv_agents.cli import parse_args

    config, _ = parse_args(["--output-dir", str(tmp_path / "a")])
    assert config.bootstrap_time_limit is False  # the recipe: the 400-step limit is a terminal state
    config, _ = parse_args(["--bootstrap-time-limit", "--failure-cost", "1000", "--output-dir", str(tmp_path / "b")])
    assert config.bootstrap_time_limit is True


def test_a_run_whose_failure_beats_going_on_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Bootstrapped at the env's failure cost, a failure (-401) is worth more than never ending (-1000 at
    gamma 0.999): a usage error naming the invariant, before any training."""
    message = run_main_expecting_usage_error(["--bootstrap-time-limit", "--output-dir", str(tmp_path / "c")], capsys)
    assert "failure_cost" in message and "-401" in message and "-1000" in message and "999" in message
    assert not (tmp_path / "c").exists()


def test_the_evaluation_size_is_the_recipe_s_per_algorithm_unless_given(tmp_path: Path) -> None:
    """PPO and DQN select on 500 evaluation episodes (``RECIPE_EVAL_EPISODES``); a value given
    stays, and a saved run keeps the size it was trained with."""
    from pushenv_agents.cli import parse_args
    from pushenv_agents.config import RECIPE_EVAL_EPISODES, TrainConfig

    assert RECIPE_EVAL_EPISODES == {"ppo": 500, "dqn": 500}
    assert (TrainConfig(algo="ppo").n_eval_episodes, TrainConfig(algo="dqn").n_eval_episodes) == (500, 500)
    assert TrainConfig(algo="ppo", n_eval_episodes=21).eval_episodes == 21
    config, _ = parse_args(["--algo", "dqn", "--output-dir", str(tmp_path / "a")])
    assert config.n_eval_episodes == 500
    config, _ = parse_args(["--n-eval-episodes", "50", "--output-dir", str(tmp_path / "b")])
    assert config.n_eval_episodes == 50
    run = tmp_path / "run"
    run.mkdir()
    (run / "config.json").write_text(json.dumps({**_saved_run(run), "n_eval_episodes": 100}))
    config, _ = parse_args(["--resume", "--output-dir", str(run)])
    assert config.n_eval_episodes == 100  # the run's own, not today's recipe
