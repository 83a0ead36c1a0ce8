"""Fixed thresholds by name, the paired permutation test, and ``python -m scripts.threshold_sweep`` end to end."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

import planners
from planners.repush import FixedThreshold, fixed_threshold_name, is_repush_policy_name
from pushenv.evaluation.policies import check_policy_names
from pushenv.evaluation.stats import paired_permutation_test
from pushenv.io import load_json
from scripts import threshold_sweep


def test_any_fixed_threshold_is_a_policy_name():
    assert is_repush_policy_name("fixed-7.5-best") and is_repush_policy_name("fixed-3")
    for bad in ("fixed-0", "fixed-90.5-best", "fixed--5", "fixed-x", "fixed-10-better", "fixed-1e1"):
        assert not is_repush_policy_name(bad), bad
    assert fixed_threshold_name(math.radians(7.5)) == "fixed-7.5-best"
    assert fixed_threshold_name(math.radians(10), best=False) == "fixed-10"
    with pytest.raises(ValueError, match=r"\(0, 90\] deg, got 120"):
        fixed_threshold_name(math.radians(120))
    check_policy_names(["fixed-7.5-best", "fixed-3"])
    with pytest.raises(ValueError, match=r"'fixed-0-best': unknown policy.*any fixed-<deg>\[-best\]"):
        check_policy_names(["fixed-0-best"])
    with pytest.raises(ValueError, match=r"unknown planner 'fixed-95'.*or fixed-<deg>\[-best\]"):
        planners.make_policy("fixed-95")
    assert planners.is_policy_name("fixed-2.5") and not planners.is_policy_name("fixed-2.5-worst")


def test_a_fixed_threshold_by_name_builds_that_threshold():
    made = []

    def make_planner(kind, scenario, **kwargs):
        made.append((kind, kwargs["scheme"]))
        return object()

    policy = planners.repush.make_repush_policy("fixed-7.5-best", "noisy", make_planner)
    assert isinstance(policy.rule, FixedThreshold) and policy.rule.phi_a == pytest.approx(math.radians(7.5))
    assert made == [("approach", "interp"), ("push", "interp")]  # the -best planners
    policy = planners.repush.make_repush_policy("fixed-12.5", "paper", make_planner)
    assert policy.rule.phi_a == pytest.approx(math.radians(12.5)) and made[-1] == ("push", "snap")


def test_paired_permutation_test_by_hand():
    # Differences (1, 2, 3): of the 8 equally likely sign patterns, only +++ and --- reach |mean| = 2.
    difference, p = paired_permutation_test([1.0, 2.0, 3.0], [0.0, 0.0, 0.0])
    assert difference == pytest.approx(2.0) and p == pytest.approx(0.25, abs=0.01)
    _, p_same_sign = paired_permutation_test(np.ones(10), np.zeros(10))
    assert p_same_sign == pytest.approx(2 / 1024, abs=0.001)
    # Many one-step gains do not outweigh one failure's cost: the mean decides, not the count.
    a = np.r_[np.full(30, -20.0), -420.0]
    b = np.r_[np.full(30, -21.0), -21.0]
    difference, p = paired_permutation_test(a, b)
    assert difference == pytest.approx((30 * 1 - 399) / 31) and p > 0.5
    assert paired_permutation_test([1.0, 2.0], [1.0, 2.0]) == (0.0, 1.0)
    assert paired_permutation_test(a, b) == paired_permutation_test(a, b)  # seeded
    with pytest.raises(ValueError, match="same length|one length"):
        paired_permutation_test([1.0, 2.0], [1.0])
    with pytest.raises(ValueError, match="finite"):
        paired_permutation_test([1.0, math.nan], [1.0, 2.0])


@pytest.fixture
def coarse_repush(monkeypatch, coarse_planners):
    """Every re-push name builds on coarse grids (the sweep's names stay as they are)."""
    make = planners.repush.make_repush_policy

    def coarse(name, scenario="paper", **kwargs):
        return make(name, scenario, **coarse_planners, **kwargs)

    monkeypatch.setattr(planners.repush, "make_repush_policy", coarse)


def test_threshold_sweep_writes_json_table_and_figure(coarse_repush, tmp_path, capsys):
    out = tmp_path / "sweep"
    args = [
        "--protocols",
        "paper-small",
        "--thresholds",
        "20",
        "10",
        "--out",
        str(out),
        "--workers",
        "1",
        "--no-progress",
    ]
    assert threshold_sweep.main(args) == 0
    doc = load_json(out / "paper-small.json")
    labels = ["fixed-10-best", "fixed-20-best", "push-only-best", "repush-best"]
    assert [s["policy"] for s in doc["summary"]] == labels
    assert doc["reference"] == "repush-best" and doc["never"] == "push-only-best"
    assert doc["thresholds_deg"] == {"fixed-10-best": 10.0, "fixed-20-best": 20.0}
    for label in labels:
        v = doc["versus"][label]
        runs, ref = doc["runs"][label], doc["runs"]["repush-best"]
        assert v["only"] == sum(r["success"] and not q["success"] for r, q in zip(runs, ref))
        assert v["return_difference"] == pytest.approx(
            np.mean([r["episode_return"] - q["episode_return"] for r, q in zip(runs, ref)])
        )
        assert 0.0 < v["p_return"] <= 1.0
    assert doc["versus"]["repush-best"] == {
        "only": 0,
        "reference_only": 0,
        "p_success": 1.0,
        "return_difference": 0.0,
        "p_return": 1.0,
    }
    table = (out / "thresholds.md").read_text()
    assert "| fixed-10-best | 10 |" in table and "| push-only-best | never |" in table
    assert "| repush-best | value (eq. 9) |" in table and "against `repush-best`" in table
    assert (out / "thresholds.png").read_bytes()[:4] == b"\x89PNG"
    assert "thresholds.png" in capsys.readouterr().out


def test_threshold_sweep_rejects_bad_input_before_any_work(tmp_path, capsys):
    assert threshold_sweep.main(["--protocols", "nope", "--out", str(tmp_path)]) == 2
    assert "unknown protocol(s) ['nope']" in capsys.readouterr().err
    assert threshold_sweep.main(["--thresholds", "0", "--out", str(tmp_path)]) == 2
    assert "each must be in (0, 90] deg, got 0" in capsys.readouterr().err
    assert threshold_sweep.main(["--workers", "0", "--out", str(tmp_path)]) == 2
    assert "--workers must be >= 1" in capsys.readouterr().err
    assert not any(tmp_path.iterdir())


def test_threshold_sweep_help_runs_as_a_module():
    result = subprocess.run([sys.executable, "-m", "scripts.threshold_sweep", "--help"], capture_output=True, text=True)
    assert result.returncode == 0 and "--thresholds" in result.stdout and "--variant" in result.stdout
