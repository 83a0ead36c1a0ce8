"""A short soak (the code path of ``python -m scripts.soak``): every invariant count must be zero.

The full run (one million steps each for the single and the vector env) is the script; this is
20 000 steps of each, plus a check that the checker itself catches each kind of violation.
"""

import math

import numpy as np
import pytest

from pushenv.io import load_json
from scripts import soak, soak_checks

SHORT = 20_000


def assert_clean(report: soak_checks.SoakReport) -> None:
    assert report.steps >= SHORT
    assert report.total_violations == 0, report.summary()
    assert report.coverage["contact_steps"] > 0 and report.coverage["repush_entries"] > 0, report.summary()


def test_short_soak_of_the_single_env_counts_no_violation():
    assert_clean(soak.soak_single(SHORT, seed=1, progress=False))


def test_short_soak_of_the_vector_env_counts_no_violation():
    assert_clean(soak.soak_vector(SHORT, num_envs=32, seed=1, progress=False))


class DropFinalObs:
    """A SAME_STEP vector env whose step forgets ``final_obs``: the soak must notice."""

    def __init__(self, env):
        self.env, self.num_envs, self.autoreset_mode = env, env.num_envs, env.autoreset_mode

    def reset(self, **kwargs):
        return self.env.reset(**kwargs)

    def step(self, actions):
        obs, reward, term, trunc, info = self.env.step(actions)
        info.pop("final_obs", None)
        return obs, reward, term, trunc, info


def test_the_vector_soak_checks_same_step_final_observations():
    env = soak.make_vector_env(8, "random", "SameStep")
    rng, kinds = np.random.default_rng(0), np.zeros(8, dtype=np.int64)
    clean = soak_checks.SoakReport("clean")
    soak._vector_chunk(env, 0, 300, rng, kinds, clean)
    assert clean.total_violations == 0 and clean.coverage["failures"] > 0, clean.summary()
    broken = soak_checks.SoakReport("broken")
    soak._vector_chunk(DropFinalObs(env), 0, 300, np.random.default_rng(0), kinds, broken)
    assert broken.violations["info_keys_missing"] > 0, broken.summary()


@pytest.fixture(scope="module")
def clean_rows() -> np.ndarray:
    """Transition rows of one real episode (reset row first), free of violations."""
    import gymnasium as gym

    import pushenv

    report = soak_checks.SoakReport("rows")
    env = gym.make(pushenv.ENV_ID, scenario="paper")
    rows, _, _ = soak._single_episode(env, 3, [6] * 5 + [15] * 3 + [6] * 5, report)
    soak_checks.check_rows(rows, report)
    assert report.total_violations == 0 and len(rows) == 14, report.summary()
    return rows


def _set(rows: np.ndarray, column: int, value: float, row: int = 3) -> np.ndarray:
    bad = rows.copy()
    bad[row, column] = value
    return bad


@pytest.mark.parametrize(
    "mutate, kind",
    [
        (lambda r: _set(r, soak_checks.INFO_POSE.start + 2, math.pi), "theta_not_wrapped"),
        (lambda r: _set(r, soak_checks.OBS.start + 0, math.nan), "non_finite"),
        (lambda r: _set(r, soak_checks.OBS.start + 0, 400.0), "outside_observation_space"),
        (
            lambda r: _set(
                _set(r, soak_checks.INFO_POSE.start + 3, r[3, soak_checks.INFO_POSE.start] + 10.0),
                soak_checks.INFO_POSE.start + 4,
                r[3, soak_checks.INFO_POSE.start + 1],
            ),
            "interpenetration",
        ),
        (
            lambda r: _set(r, soak_checks.OBS.start + 0, r[3, soak_checks.OBS.start] + 1e-3),
            "info_disagrees_with_observation",
        ),
        (lambda r: _set(r, soak_checks.OBS.start + 9, 1.0), "mode_not_one_hot"),
        (lambda r: _set(r, soak_checks.INFO_OK, 0.0), "info_keys_missing"),
        (
            lambda r: _set(r, soak_checks.INFO_POSE.start, r[3, soak_checks.INFO_POSE.start] + 1e-3),
            "info_disagrees_with_observation",
        ),
        (lambda r: _set(r, soak_checks.INFO_CONTACT, 1.0 - r[3, soak_checks.INFO_CONTACT]), "contact_inconsistent"),
        (lambda r: _set(r, soak_checks.INFO_SUCCESS, 1.0), "is_success_inconsistent"),
        (lambda r: _set(r, soak_checks.TERM, 1.0), "termination_inconsistent"),
        (lambda r: _set(r, soak_checks.TRUNC, 1.0), "truncation_inconsistent"),
        (lambda r: _set(r, soak_checks.REWARD, -2.0), "reward_unexpected"),
        (lambda r: _set(r, soak_checks.INFO_REPUSH, 5.0), "repush_count_inconsistent"),
        (lambda r: _set(r, soak_checks.OBS.start + 5, 199.0), "goal_moved"),
        (lambda r: _set(r, soak_checks.REWARD, -1.0, row=0), "reset_state_inconsistent"),
    ],
)
def test_the_checker_counts_each_kind_of_violation(clean_rows, mutate, kind):
    report = soak_checks.SoakReport("mutated")
    soak_checks.check_rows(mutate(clean_rows), report)
    assert report.violations[kind] >= 1, report.summary()


def test_the_checker_sees_forbidden_mode_changes(clean_rows):
    """push/repush -> approach is forbidden by Fig. 5; push flags without contact are inconsistent."""
    report = soak_checks.SoakReport("mutated")
    bad = clean_rows.copy()
    i = next(i for i in range(1, len(bad)) if bad[i, soak_checks.PREV_OBS.start + 8] == 1.0)  # previous mode: push
    bad[i, soak_checks.OBS.start + 7 : soak_checks.OBS.stop] = (1.0, 0.0, 0.0)
    bad[i, soak_checks.INFO_MODE] = 0.0
    soak_checks.check_rows(bad, report)
    assert report.violations["mode_transition_forbidden"] >= 1, report.summary()


def test_soak_cli_prints_every_count_and_exits_non_zero_exactly_on_violations(capsys, tmp_path):
    argv = ["--steps", "2000", "--vector-steps", "2000", "--num-envs", "8", "--no-progress"]
    status = soak.main([*argv, "--json", str(tmp_path / "soak.json")])
    out = capsys.readouterr().out
    for kind in soak_checks.VIOLATIONS:
        assert kind in out
    assert "steps/s" in out
    total = int(out.rsplit("total violations:", 1)[1])
    assert status == (1 if total else 0)
    record = load_json(tmp_path / "soak.json")
    assert record["total"] == total and all(r["steps"] >= 2000 for r in record["reports"])
    assert set(record["reports"][0]["violations"]) == set(soak_checks.VIOLATIONS)


@pytest.mark.parametrize("num_envs", [str(soak.MAX_NUM_ENVS + 1), "1000000000000"])
def test_a_vector_env_past_what_fits_memory_is_refused_by_the_flag(capsys, num_envs):
    """Refused while parsing: not a MemoryError after the single-env soak."""
    with pytest.raises(SystemExit) as exit_:
        soak.main(["--steps", "1", "--vector-steps", "1", "--num-envs", num_envs, "--no-progress"])
    assert exit_.value.code == 2
    captured = capsys.readouterr()
    assert f"argument --num-envs: must be at most {soak.MAX_NUM_ENVS}" in captured.err and captured.out == ""
    assert soak.num_envs_count(str(soak.MAX_NUM_ENVS)) == soak.MAX_NUM_ENVS


def test_the_flags_say_what_the_soak_does_with_zero_steps(capsys):
    """``--vector-steps 0`` skips the vector env; the single env is always soaked (``--steps`` >= 1)."""
    with pytest.raises(SystemExit) as exit_:
        soak.main(["--steps", "0", "--vector-steps", "0"])
    assert exit_.value.code == 2 and "argument --steps: must be an integer >= 1" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        soak.main(["--help"])
    shown = " ".join(capsys.readouterr().out.split())
    assert "single-env steps (at least; >= 1)" in shown and "vector sub-env steps (0: skip)" in shown
    assert f"sub-envs of the vector env (1..{soak.MAX_NUM_ENVS})" in shown
    assert soak.main(["--steps", "10", "--vector-steps", "0", "--no-progress"]) == 0
    assert capsys.readouterr().out.count("steps/s") == 1  # one report: the single env's


def test_the_checker_takes_a_last_observation_clipped_to_the_space() -> None:
    """A failure far past the slack (a 1000 mm axle turning in place under slip 1.0): the
    observation is the info's state rounded and clipped, which the checker accepts as documented,
    where the same row unclipped would lie outside the space."""
    import gymnasium as gym

    import pushenv
    from scripts.soak_checks import SoakReport, check_rows, transition_row

    env = gym.make(pushenv.ENV_ID, params=pushenv.PhysicsParams(axle_length=1000.0), wheel_slip_std=1.0)
    for seed in range(20, 60):  # until a failure ends past the slack
        prev, info = env.reset(seed=seed, options={"robot": (125.0, 125.0, 0.0)})
        rows, repush, beyond = [], 0.0, False
        for elapsed in range(1, 60):
            obs, reward, term, trunc, info = env.step(0)
            rows.append(transition_row(prev, obs, float(reward), term, trunc, elapsed, False, info, repush))
            beyond = min(info["robot"][:2]) < -100.0 or max(info["robot"][:2]) > 350.0
            prev, repush = obs, float(info["n_repush"])
            if term or trunc:
                break
        if beyond:
            break
    assert term and beyond, seed  # the episode failed past the slack
    report = SoakReport("clipped")
    check_rows(np.asarray(rows), report)
    assert report.violations["info_disagrees_with_observation"] == 0
    assert report.violations["outside_observation_space"] == 0
