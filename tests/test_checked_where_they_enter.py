"""Every value is checked where it enters, against what the work will accept: a flag, a grid file
or a call that the work would refuse later is refused first, naming it, before any work."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import pushenv  # noqa: F401  (registers the envs)
from pushenv_agents.config import MAX_SEED, PPOConfig, TrainConfig
from scripts import record, sweep


def exits_2(main: Any, argv: list[str], capsys: pytest.CaptureFixture[str], message: str) -> None:
    with pytest.raises(SystemExit) as exit_:
        main(argv)
    assert exit_.value.code == 2
    assert message in capsys.readouterr().err


@pytest.mark.parametrize("seed", [str(MAX_SEED + 1), "4294967296", "-1", str(10**30)])
def test_a_training_seed_past_what_numpy_takes_is_refused_by_the_flag(
    seed: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from pushenv_agents.train import main

    exits_2(main, ["--seed", seed, "--output-dir", str(tmp_path / "run")], capsys, "argument --seed")
    exits_2(sweep.main, ["--out", str(tmp_path / "sweep"), "--seeds", "0", seed], capsys, "argument --seeds")
    assert not (tmp_path / "run").exists() and not (tmp_path / "sweep").exists()


def test_train_config_refuses_the_seed_and_network_the_training_would() -> None:
    with pytest.raises(ValueError, match="TrainConfig.seed must be an integer 0..4294967295"):
        TrainConfig(seed=MAX_SEED + 1)
    TrainConfig(seed=MAX_SEED)
    for arch in [(64, True), (0,), (64,) * 9, (5000,), (64, 64.0)]:
        with pytest.raises(ValueError, match="net_arch"):
            PPOConfig(net_arch=arch)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("grid", "message"),
    [
        ({"algos": ["sac"]}, "--algos: 'sac' is not one of"),
        ({"algos": [["ppo"]]}, "--algos"),
        ({"scenarios": ["moon"]}, "--scenarios: 'moon' is not one of"),
        ({"seeds": [4294967296]}, "--seeds: '4294967296' is not an integer"),
        ({"seeds": [True]}, "--seeds: 'True' is not an integer"),
        ({"seeds": [[1]]}, "--seeds"),
        ({"hp": {"net_arch": [[64, True]]}}, "net_arch must be"),
        ({"hp": {"net_arch": [[64, 0]]}}, "net_arch must be"),
        ({"hp": {"gamma": []}}, "--hp gamma: give at least one value"),
        ({"hp": {"gamma": [1, 1.0]}}, "--hp gamma: a value is given twice"),
        ({"hp": {"net_arch": [[64, 64], [64, 64]]}}, "--hp net_arch: a value is given twice"),
    ],
)
def test_a_grid_the_training_would_refuse_is_refused_before_any_trial(
    grid: dict[str, Any], message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "grid.json"
    path.write_text(json.dumps(grid))
    out = tmp_path / "sweep"
    exits_2(sweep.main, ["--out", str(out), "--grid", str(path), "--protocols", "paper-small"], capsys, message)
    assert not out.exists()


def test_a_gif_that_cannot_be_written_is_refused_before_the_episode(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("")
    for out in ("/proc/x.gif", str(blocker / "x.gif")):
        argv = ["--policy", "straight", "--protocol", "paper", "--episode", "1", "--out", out]
        exits_2(record.main, argv, capsys, "argument --out")


@pytest.mark.parametrize(
    "address", ["localhost:" + "9" * 30, "localhost:0", "localhost:65536", "localhost:\u00b2", "\0:6379"]
)
def test_a_ray_address_out_of_range_is_an_argument_error(address: str) -> None:
    pytest.importorskip("ray")
    from scripts.backends import check_ray_address

    with pytest.raises(argparse.ArgumentTypeError):
        check_ray_address(address)


@pytest.mark.parametrize("value", [10**400, -(10**400), [1, 10**400]])
def test_a_reset_option_past_floats_range_is_named_and_changes_nothing(value: Any) -> None:
    env = gym.make("pushenv/Push-v0", scenario="noisy")
    env.reset(seed=3)
    state = env.unwrapped.np_random.bit_generator.state
    option = (value, 100.0, 0.0) if not isinstance(value, list) else value
    with pytest.raises(ValueError, match="reset option 'robot'"):
        env.reset(options={"robot": option})
    assert env.unwrapped.np_random.bit_generator.state == state
    obs, *_ = env.step(0)
    assert np.all(np.isfinite(obs))
