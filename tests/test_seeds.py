"""An agent's training seeds as one aggregate (``pushenv.evaluation.seeds``, ``report``): hand-computed
cases, the document's ``aggregates`` section and the tables' across-seed rows."""

from __future__ import annotations

import pytest

from pushenv.evaluation import report, seeds
from pushenv.evaluation.policies import PolicyRequest
from pushenv.evaluation.protocols import get_protocol
from pushenv.evaluation.runner import EpisodeResult, PolicyRun

FAIL = -100.0  # a failed episode's return in these hand-made runs


def fake_run(label: str, outcomes: list[int | None]) -> PolicyRun:
    """A run of ``label``: per episode the steps of a success, or None for leaving the workspace
    after 10 steps (return: -10 + FAIL)."""
    results = []
    for i, steps in enumerate(outcomes):
        success = steps is not None
        n = steps if steps is not None else 10
        results.append(
            EpisodeResult(
                policy=label,
                index=i,
                seed=100 + i,
                label=f"e{i}",
                success=success,
                failure=not success,
                truncated=False,
                steps=n,
                n_repush=1,
                episode_return=-float(n) + (0.0 if success else FAIL),
                bound=n if success else 10,
            )
        )
    return PolicyRun(PolicyRequest(label), results, 1.0)


def aggregate(rates_steps: dict[int, list[int | None]], reference: list[int | None] | None = None) -> dict:
    runs = {f"ppo@{k}": fake_run(f"ppo@{k}", outcomes) for k, outcomes in rates_steps.items()}
    if reference is not None:
        runs["repush-best"] = fake_run("repush-best", reference)
    return report.seed_aggregates(runs, ["ppo"])["ppo"]


def test_two_seeds_with_known_rates_give_their_mean_iqm_and_interval():
    agg = aggregate({0: [10, 10, 10, None, None], 1: [12] * 5})  # 60 % and 100 %
    rate = agg["success_rate"]
    assert rate["per_seed"] == [0.6, 1.0]
    assert rate["mean"]["estimate"] == pytest.approx(0.8)
    assert rate["iqm"]["estimate"] == pytest.approx(0.8)  # two seeds: nothing to trim
    # resampling 2 seeds: {0.6, 0.6}, {0.6, 1.0}, {1.0, 1.0}: the 2.5 and 97.5 % points are the two rates
    for estimator in ("mean", "iqm"):
        assert (rate[estimator]["low"], rate[estimator]["high"]) == pytest.approx((0.6, 1.0))
    assert agg["seeds"] == [0, 1] and agg["runs"] == ["ppo@0", "ppo@1"] and agg["label"] == "ppo (2 seeds)"
    assert agg["episodes"] == 5
    assert agg["mean_steps_success"] == {"per_seed": [10.0, 12.0], "mean": pytest.approx(11.0)}
    assert agg["successes"]["mean"] == pytest.approx(4.0) and agg["failures"]["per_seed"] == [2, 0]
    assert agg["probability_of_improvement"] is None  # repush-best did not run


def test_the_iqm_trims_an_outlying_seed_the_mean_does_not():
    outcomes = {k: [10] * successes + [None] * (5 - successes) for k, successes in enumerate([1, 3, 4, 5])}
    rate = aggregate(outcomes)["success_rate"]  # 20, 60, 80, 100 %
    assert rate["mean"]["estimate"] == pytest.approx(0.65)
    assert rate["iqm"]["estimate"] == pytest.approx(0.7)  # the middle two: 60 and 80 %
    assert rate["mean"]["low"] < 0.65 < rate["mean"]["high"]


def test_probability_of_improvement_of_identical_and_of_dominating_runs():
    same = [10, 20, None, 15, None]
    poi = aggregate({0: same, 1: same}, reference=same)["probability_of_improvement"]
    assert poi["reference"] == "repush-best" and poi["score"] == "episode return"
    assert (poi["estimate"], poi["low"], poi["high"]) == pytest.approx((0.5, 0.5, 0.5))
    better = aggregate({0: [5, 5, 5, 5, 5], 1: [6, 6, 6, 6, 6]}, reference=[9, 9, None, 9, None])
    assert better["probability_of_improvement"]["estimate"] == 1.0
    assert better["probability_of_improvement"]["low"] == 1.0
    worse = aggregate({0: [None] * 5, 1: [None] * 5}, reference=[9] * 5)
    assert worse["probability_of_improvement"]["estimate"] == 0.0
    # one seed ties the reference everywhere, the other beats it: (0.5 + 1) / 2
    mixed = aggregate({0: [9] * 5, 1: [5] * 5}, reference=[9] * 5)["probability_of_improvement"]
    assert mixed["estimate"] == pytest.approx(0.75) and mixed["low"] <= 0.75 <= mixed["high"]


def test_the_probability_of_improvement_interval_holds_the_seeds_spread():
    """One seed beats the reference on every episode, the other loses every one: the estimate is
    0.5 and, resampling whole seeds, the interval spans both (per episode it would be narrow)."""
    n = 200
    agg = aggregate({0: [5] * n, 1: [None] * n}, reference=[9] * n)["probability_of_improvement"]
    assert agg["per_seed"] == [1.0, 0.0] and agg["estimate"] == pytest.approx(0.5)
    assert (agg["low"], agg["high"]) == (0.0, 1.0)


def test_seed_labels_and_groups():
    assert seeds.seed_label("ppo", 3) == "ppo@3"
    assert seeds.split_seed_label("ppo@3") == ("ppo", 3)
    assert seeds.split_seed_label("my-agent@0") == ("my-agent", 0)
    for label in ("ppo", "ppo@", "ppo@03", "ppo@-1", "ppo@x", "@3"):
        assert seeds.split_seed_label(label) is None, label
    labels = ["straight", "ppo@2", "ppo@0", "dqn@1", "repush-best"]
    assert seeds.seed_groups(labels, ["ppo", "dqn"]) == {"ppo": [(0, "ppo@0"), (2, "ppo@2")]}  # dqn: one seed
    assert seeds.seed_groups(labels, []) == {}
    with pytest.raises(ValueError, match="seed must be an integer >= 0, got -1"):
        seeds.seed_label("ppo", -1)
    with pytest.raises(ValueError, match="without '@'"):
        seeds.seed_label("ppo@1", 2)


def test_mismatched_seed_records_are_refused_by_name():
    one = report.summarize(fake_run("ppo@0", [10, 10]))
    with pytest.raises(ValueError, match="ppo: need one summary and one list of returns per seed"):
        seeds.aggregate_seeds("ppo", [0, 1], [one.as_dict()], [[1.0, 2.0]])
    with pytest.raises(ValueError, match=r"ppo: a seed is repeated: \[0, 0\]"):
        seeds.aggregate_seeds("ppo", [0, 0], [one.as_dict()] * 2, [[1.0, 2.0]] * 2)
    with pytest.raises(ValueError, match="ppo: the seeds did not run the same episodes"):
        seeds.aggregate_seeds("ppo", [0, 1], [one.as_dict()] * 2, [[1.0, 2.0], [1.0]])


def seed_document(with_reference: bool = True) -> dict:
    runs = {
        "straight": fake_run("straight", [None, 10, None, None, None]),
        "ppo@0": fake_run("ppo@0", [10, 10, 10, None, None]),
        "ppo@1": fake_run("ppo@1", [12, 12, 12, 12, 12]),
        "dqn@4": fake_run("dqn@4", [20, 20, 20, 20, None]),  # one seed: an ordinary row
    }
    if with_reference:
        runs["repush-best"] = fake_run("repush-best", [11, 11, 11, 11, 11])
    return report.results_document(get_protocol("paper-small"), runs, 1.0, 1, aggregate=["ppo", "dqn"])


def test_the_document_keeps_every_seed_and_adds_the_aggregate():
    doc = seed_document()
    assert [s["policy"] for s in doc["summary"]] == ["straight", "ppo@0", "ppo@1", "dqn@4", "repush-best"]
    assert set(doc["runs"]) == {"straight", "ppo@0", "ppo@1", "dqn@4", "repush-best"}
    assert list(doc["aggregates"]) == ["ppo"]
    agg = doc["aggregates"]["ppo"]
    assert agg["success_rate"]["per_seed"] == [0.6, 1.0]
    poi = agg["probability_of_improvement"]
    # seed 0 beats 11 steps on 3 episodes and fails 2; seed 1 loses all 5 by a step: 3 / 10
    assert poi["estimate"] == pytest.approx(0.3) and poi["low"] <= 0.3 <= poi["high"]
    assert set(doc["mcnemar"]) == {"straight", "dqn@4", "repush-best"}  # seed runs of an aggregate left out
    assert "aggregates" in doc["notes"]
    plain = report.results_document(get_protocol("paper-small"), {"straight": fake_run("straight", [10])}, 1.0, 1)
    assert "aggregates" not in plain and "aggregates" not in plain["notes"]


def test_the_markdown_shows_the_agent_as_one_row_and_a_table_across_seeds():
    table = report.markdown_table(seed_document())
    lines = table.splitlines()
    main = [line for line in lines if line.startswith("| ")][:5]
    assert [line.split(" | ")[0] for line in main] == [
        "| policy",
        "| straight",
        "| ppo (2 seeds)",
        "| dqn@4",
        "| repush-best",
    ]
    assert main[2] == (
        "| ppo (2 seeds) | 2 x 5 | 4.0 | 80.0 % [60.0, 100.0] *across seeds* | 11.0 | 1.000 | 11.0 | 1.00 | 1.0 | 0.0 |"
    )
    assert "| ppo@0 |" not in table and "| ppo@1 |" not in table
    assert "Across training seeds (95 % stratified-bootstrap intervals over seeds, 5000 resamples):" in lines
    across = lines.index(
        "| agent | seeds | success rate per seed | mean [95 % CI] | IQM [95 % CI] | "
        "mean steps, successes | P(better than `repush-best`) [95 % CI] |"
    )
    row = lines[across + 2]
    assert row.startswith(
        "| ppo | 0, 1 | 60.0 %, 100.0 % | 80.0 % [60.0, 100.0] | 80.0 % [60.0, 100.0] | 11.0 | 0.30 [0.00, 0.60] |"
    )  # seed 0's 3/5 and seed 1's 0/5, resampled as whole seeds
    matrix = lines.index("| | straight | dqn@4 | repush-best |")  # the McNemar matrix: single runs only
    assert matrix > across
    no_reference = report.markdown_table(seed_document(with_reference=False))
    assert "| ppo | 0, 1 | 60.0 %, 100.0 % | 80.0 % [60.0, 100.0] | 80.0 % [60.0, 100.0] | 11.0 | - |" in no_reference


def test_the_noise_sweep_table_has_one_row_per_agent(tmp_path):
    from pushenv.evaluation import figures

    docs = []
    for name in ("noisy-small", "noisy-3x-small"):
        runs = {f"ppo@{k}": fake_run(f"ppo@{k}", [10] * (k + 3) + [None] * (2 - k)) for k in (0, 1)}
        runs["straight"] = fake_run("straight", [None] * 5)
        docs.append(report.results_document(get_protocol(name), runs, 1.0, 1, aggregate=["ppo"]))
    table = report.noise_sweep_table(docs)
    assert (
        "| ppo (2 seeds) | mean 70.0 % [60.0, 80.0] *across seeds* | mean 70.0 % [60.0, 80.0] *across seeds* |" in table
    )
    assert "ppo@0" not in table and "| straight | 0/5, 0.0 % [0.0, 43.4] |" in table
    assert "the mean of the k training seeds' success rates" in table
    assert figures.noise_sweep_figure(docs, tmp_path / "sweep.png").read_bytes()[:4] == b"\x89PNG"
    assert figures.success_figure(docs[0], tmp_path / "bars.png").read_bytes()[:4] == b"\x89PNG"
    assert report.rate_interval(report.table_rows(docs[0])[0]) == pytest.approx((0.7, 0.6, 0.8))
