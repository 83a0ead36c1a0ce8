"""Fixed thresholds by name, the paired permutation test, and ``python -m scripts.threshold_sweep`` end to end."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

import pushenv.policies
import pushenv_planners
from pushenv.evaluation import figures
from pushenv.evaluation.policies import PolicyRequest
from pushenv.evaluation.stats import paired_permutation_test
from pushenv.io import load_json
from pushenv_planners.repush import FixedThreshold, fixed_threshold, fixed_threshold_name, is_repush_policy_name
from scripts import threshold_sweep
from scripts.policies import build_policy, check_policy_names


def test_any_fixed_threshold_is_a_policy_name():
    assert is_repush_policy_name("fixed-7.5-best") and is_repush_policy_name("fixed-3")
    for bad in ("fixed-0", "fixed-90.5-best", "fixed--5", "fixed-x", "fixed-10-better", "fixed-1e1"):
        assert not is_repush_policy_name(bad), bad
    for other_spelling in ("fixed-07", "fixed-10.0-best", "fixed-7.50", "fixed-\u0661\u0660"):  # one name per threshold
        assert not is_repush_policy_name(other_spelling), other_spelling
    assert fixed_threshold("fixed-7.5-best") == pytest.approx(math.radians(7.5))
    assert fixed_threshold_name(math.radians(7.5)) == "fixed-7.5-best"
    assert fixed_threshold_name(math.radians(10), "paper") == "fixed-10"
    assert fixed_threshold_name(math.radians(10), "object-frame") == "fixed-10-object-frame"
    assert fixed_threshold("fixed-10-object-frame") == pytest.approx(math.radians(10))
    with pytest.raises(ValueError, match=r"unknown planner variant 'fast'; known: \['paper', 'object-frame', 'best'\]"):
        fixed_threshold_name(math.radians(10), "fast")
    with pytest.raises(TypeError, match="variant is a name"):
        fixed_threshold_name(math.radians(10), False)  # type: ignore[arg-type]
    assert fixed_threshold_name(math.radians(12.3456789)) == "fixed-12.3457-best"  # 6 digits
    with pytest.raises(ValueError, match=r"\[0.0001, 90\] deg, got 120 deg"):
        fixed_threshold_name(math.radians(120))
    with pytest.raises(ValueError, match=r"got 1e-05 deg"):
        fixed_threshold_name(math.radians(1e-5))
    check_policy_names(["fixed-7.5-best", "fixed-3"])
    # Bad names of the family are named as such (not taken for model files by their dot).
    for bad in ("fixed-0-best", "fixed-95.5", "fixed-7.5-worst", "fixed-07"):
        with pytest.raises(ValueError, match=rf"'{bad}': not a valid name of the form fixed-<deg>"):
            check_policy_names([bad])
    with pytest.raises(ValueError, match=r"policy 'fixed-95.5': not a valid name of the form fixed-<deg>"):
        build_policy(PolicyRequest("fixed-95.5"), "paper")
    with pytest.raises(ValueError, match=r"'fixed-95': not a valid name of the form fixed-<deg> .*0.0001 <= deg <= 90"):
        pushenv.policies.make("fixed-95")
    assert pushenv.policies.spec("fixed-2.5").kwargs["deg"] == 2.5
    with pytest.raises(ValueError, match="'fixed-2.5-worst': not a valid name of the form fixed-<deg>"):
        pushenv.policies.spec("fixed-2.5-worst")


def test_a_fixed_threshold_by_name_builds_that_threshold():
    made = []

    def make_planner(kind, scenario, **kwargs):
        made.append((kind, kwargs["scheme"]))
        return object()

    policy = pushenv_planners.repush.make_repush_policy("fixed-7.5-best", "noisy", make_planner)
    assert isinstance(policy.rule, FixedThreshold) and policy.rule.phi_a == pytest.approx(math.radians(7.5))
    assert made == [("approach", "interp"), ("push", "interp")]  # the -best planners
    policy = pushenv_planners.repush.make_repush_policy("fixed-12.5", "paper", make_planner)
    assert policy.rule.phi_a == pytest.approx(math.radians(12.5)) and made[-1] == ("push", "snap")


def test_paired_permutation_test_by_hand():
    # Differences (1, 2, 3): of the 8 equally likely sign patterns, only +++ and --- reach |mean| = 2.
    difference, p = paired_permutation_test([1.0, 2.0, 3.0], [0.0, 0.0, 0.0])
    assert difference == pytest.approx(2.0) and p == 0.25  # few pairs: every sign pattern, exact
    assert paired_permutation_test([1.0, 2.0, 3.0, 0.0], [0.0] * 4) == (pytest.approx(1.5), 0.25)  # ties drop out
    assert paired_permutation_test(np.ones(10), np.zeros(10))[1] == 2 / 1024
    # Many pairs: sampled sign flips, p = (1 + hits) / (1 + resamples) >= its floor.
    _, p_sampled = paired_permutation_test(np.ones(40), np.zeros(40), resamples=999)
    assert p_sampled == pytest.approx(1 / 1000)
    # Sampling agrees with enumeration where both can run (14 pairs: 16384 patterns).
    d = np.arange(1.0, 15.0) * np.where(np.arange(14) % 3 == 0, -1.0, 1.0)
    exact = paired_permutation_test(d, np.zeros(14))[1]
    sampled = paired_permutation_test(d, np.zeros(14), resamples=2**14 - 1)[1]
    assert exact == paired_permutation_test(d, np.zeros(14), resamples=2**14)[1]
    assert sampled == pytest.approx(exact, abs=0.02)
    # Many one-step gains do not outweigh one failure's cost: the mean decides, not the count.
    a = np.r_[np.full(30, -20.0), -420.0]
    b = np.r_[np.full(30, -21.0), -21.0]
    difference, p = paired_permutation_test(a, b)
    assert difference == pytest.approx((30 * 1 - 399) / 31) and p > 0.5
    assert paired_permutation_test([1.0, 2.0], [1.0, 2.0]) == (0.0, 1.0)
    assert paired_permutation_test(a, b) == paired_permutation_test(a, b)  # seeded
    with pytest.raises(ValueError, match="same length, got 3 and 2"):
        paired_permutation_test([1.0, 2.0, 3.0], [1.0, 2.0])
    with pytest.raises(ValueError, match="finite"):
        paired_permutation_test([1.0, math.nan], [1.0, 2.0])


@pytest.fixture
def coarse_repush(coarse_registry):
    """Every planner id builds on coarse grids (the sweep's names stay as they are)."""
    return coarse_registry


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
    assert doc["phi_a"] == {
        "fixed-10-best": pytest.approx(math.radians(10)),
        "fixed-20-best": pytest.approx(math.radians(20)),
    }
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


def test_threshold_sweep_tests_other_policies_against_the_reference(coarse_repush, tmp_path, capsys):
    """``--policies``: any id (here the baseline) runs on the same seeds and is tested against eq. 9."""
    out = tmp_path / "sweep"
    common = ["--protocols", "paper-small", "--thresholds", "20", "--workers", "1", "--no-progress"]
    assert threshold_sweep.main([*common, "--policies", "straight", "--out", str(out)]) == 0
    doc = load_json(out / "paper-small.json")
    assert [s["policy"] for s in doc["summary"]] == ["fixed-20-best", "push-only-best", "repush-best", "straight"]
    assert doc["versus"]["straight"]["only"] == sum(
        r["success"] and not q["success"] for r, q in zip(doc["runs"]["straight"], doc["runs"]["repush-best"])
    )
    assert "| straight | - |" in (out / "thresholds.md").read_text()
    assert threshold_sweep.main([*common, "--policies", "bogus", "--out", str(tmp_path / "o")]) == 2
    assert "unknown policy 'bogus'" in capsys.readouterr().err
    assert threshold_sweep.main([*common, "--policies", "repush-best", "--out", str(tmp_path / "o")]) == 2
    assert "repeats a policy" in capsys.readouterr().err


def test_each_variant_sweeps_its_own_planner_ids():
    for variant, suffix in (("best", "-best"), ("paper", ""), ("object-frame", "-object-frame")):
        specs, fixed, never, reference = threshold_sweep.sweep_policies([math.radians(10), math.radians(2.5)], variant)
        assert list(fixed) == [f"fixed-2.5{suffix}", f"fixed-10{suffix}"]
        assert (never, reference) == (f"push-only{suffix}", f"repush{suffix}")
        assert [s.label for s in specs] == [*fixed, never, reference]
        check_policy_names([s.label for s in specs])  # every id is a registered policy


def test_threshold_sweep_rejects_bad_input_before_any_work(tmp_path, capsys):
    assert threshold_sweep.main(["--protocols", "nope", "--out", str(tmp_path)]) == 2
    assert "unknown protocol(s) ['nope']" in capsys.readouterr().err
    assert threshold_sweep.main(["--thresholds", "0", "--out", str(tmp_path)]) == 2
    assert "--thresholds: a fixed threshold must be in [0.0001, 90] deg, got 0 deg" in capsys.readouterr().err
    assert threshold_sweep.main(["--thresholds", "7.5", "7.5000001", "--out", str(tmp_path)]) == 2
    assert "names fixed-7.5-best a second time" in capsys.readouterr().err
    assert threshold_sweep.main(["--protocols", "noisy", "noisy", "--out", str(tmp_path)]) == 2
    assert "--protocols repeats a protocol" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exit_:
        threshold_sweep.main(["--workers", "0", "--out", str(tmp_path)])
    assert exit_.value.code == 2 and "argument --workers: must be an integer >= 1, got 0" in capsys.readouterr().err
    assert not any(tmp_path.iterdir())


def test_a_bad_model_file_is_refused_before_the_output_folder_is_touched(tmp_path, capsys):
    bad = tmp_path / "broken.zip"
    bad.write_bytes(b"not a zip")
    out = tmp_path / "out"
    argv = ["--protocols", "paper-small", "--thresholds", "20", "--policies", str(bad), "--out", str(out)]
    assert threshold_sweep.main([*argv, "--workers", "1", "--no-progress"]) == 2
    assert "broken.zip" in capsys.readouterr().err
    assert not out.exists()  # no manifest of a failed run


def test_an_agent_id_runs_each_training_seed_reported_across_them(coarse_repush, tmp_path, capsys):
    pytest.importorskip("stable_baselines3")
    import pushenv_agents

    seeds = pushenv.policies.variants("ppo", "paper")
    assert seeds is not None and len(seeds) >= 2
    out = tmp_path / "sweep"
    argv = ["--protocols", "paper-small", "--thresholds", "20", "--policies", "ppo", "--out", str(out)]
    assert threshold_sweep.main([*argv, "--workers", "1", "--no-progress"]) == 0
    doc = load_json(out / "paper-small.json")
    assert [s["policy"] for s in doc["summary"]][3:] == seeds  # every seed, after the sweep's own
    assert set(seeds) <= set(doc["versus"])
    assert set(doc["aggregates"]["ppo"]["runs"]) == set(seeds)
    assert pushenv_agents.shipped_model_path("ppo", "paper", 0).exists()


def test_threshold_sweep_help_runs_as_a_module():
    result = subprocess.run([sys.executable, "-m", "scripts.threshold_sweep", "--help"], capture_output=True, text=True)
    assert result.returncode == 0 and "--thresholds" in result.stdout and "--variant" in result.stdout


def _sweep_document(protocol, rows, never="never-rule"):
    """A minimal threshold-sweep document: rows (label, phi_a [rad] or None, success rate, mean return)."""
    summary = [
        {
            "policy": label,
            "success_rate": rate,
            "wilson_low": rate - 0.05,
            "wilson_high": min(1.0, rate + 0.05),
            "mean_return": ret,
        }
        for label, _, rate, ret in rows
    ]
    phi_a = {label: phi for label, phi, _, _ in rows if phi is not None and label != never}
    return {"protocol": protocol, "summary": summary, "phi_a": phi_a, "never": never, "reference": "ref"}


def test_threshold_sweep_figure_edge_cases(tmp_path):
    rows = [("f5", math.radians(5), 0.9, -40.0), ("f10", math.radians(10), 0.95, -35.0), ("ref", None, 0.96, -34.0)]
    one = _sweep_document("only", rows, never=None)  # one protocol, no push-only
    path = figures.threshold_sweep_figure([one], tmp_path / "one.png")
    assert path.read_bytes()[:4] == b"\x89PNG"
    with_never = _sweep_document("two", [*rows, ("never-rule", None, 0.5, -200.0)])
    assert figures.threshold_sweep_figure([one, with_never], tmp_path / "two.png").exists()
    no_reference = _sweep_document("bad", rows[:2], never=None)
    with pytest.raises(ValueError, match="reference 'ref' not in"):
        figures.threshold_sweep_figure([no_reference], tmp_path / "bad.png")
    with pytest.raises(ValueError, match="at least one protocol"):
        figures.threshold_sweep_figure([], tmp_path / "none.png")
    assert not (tmp_path / "bad.png").exists()


def test_the_fixed_family_states_the_range_its_names_take():
    from pushenv_planners.repush import MAX_FIXED_DEG, MIN_FIXED_DEG

    described = pushenv.policies.registry["fixed-<deg>"].description
    assert f"{MIN_FIXED_DEG:g} <= deg <= {MAX_FIXED_DEG:g}" in described
    assert is_repush_policy_name(f"fixed-{MIN_FIXED_DEG:g}") and not is_repush_policy_name("fixed-0.00009")
