"""Figures drawn again only when what they show changes (``pushenv.evaluation.figures.memo_png``)."""

from __future__ import annotations

import matplotlib
import numpy as np
import pytest

from pushenv.cache import content_digest
from pushenv.evaluation import figures


@pytest.fixture(autouse=True)
def own_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("PUSHENV_FIGURE_CACHE", str(tmp_path / "cache"))
    return tmp_path / "cache"


def counting_draw(calls: list[int], payload: bytes = b"\x89PNG fake"):
    def draw() -> bytes:
        calls.append(1)
        return payload

    return draw


def test_same_inputs_are_drawn_once_and_new_inputs_again():
    calls: list[int] = []
    data = {"x": np.arange(5.0), "title": "t"}
    first = figures.memo_png("test", data, counting_draw(calls))
    again = figures.memo_png("test", {"title": "t", "x": np.arange(5.0)}, counting_draw(calls))
    assert first == again == b"\x89PNG fake" and len(calls) == 1
    figures.memo_png("test", {"x": np.arange(5.0) + 1e-12, "title": "t"}, counting_draw(calls))
    figures.memo_png("test", {"x": np.arange(5.0), "title": "u"}, counting_draw(calls))
    figures.memo_png("test", {"x": np.arange(5, dtype=np.float32), "title": "t"}, counting_draw(calls))
    assert len(calls) == 4


def test_a_style_change_draws_again():
    calls: list[int] = []
    figures.memo_png("test", {"x": 1}, counting_draw(calls))
    with matplotlib.rc_context({"lines.linewidth": 7.0}):
        figures.memo_png("test", {"x": 1}, counting_draw(calls))
    assert len(calls) == 2


def test_a_corrupt_stored_figure_is_drawn_again(own_cache):
    calls: list[int] = []
    figures.memo_png("test", {"x": 2}, counting_draw(calls))
    (stored,) = own_cache.glob("figure-test-*.npz")
    stored.write_bytes(stored.read_bytes()[:40])
    assert figures.memo_png("test", {"x": 2}, counting_draw(calls)) == b"\x89PNG fake"
    assert len(calls) == 2


def trajectory(n: int = 30) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(0)
    return {
        "robot": rng.uniform(20, 230, (n, 3)),
        "object": rng.uniform(20, 230, (n, 2)),
        "goal": np.array([200.0, 150.0]),
        "mode": np.array(["approach"] * 10 + ["push"] * (n - 10)),
    }


def test_a_trajectory_figure_comes_back_byte_for_byte_without_drawing(monkeypatch):
    drawn = figures.trajectory_png(trajectory(), "ppo on random, episode 3: success")
    assert drawn.startswith(b"\x89PNG")
    monkeypatch.setattr(figures, "_trajectory", lambda *a, **k: pytest.fail("drawn again"))
    assert figures.trajectory_png(trajectory(), "ppo on random, episode 3: success") == drawn


def test_a_file_figure_hit_writes_the_same_png_to_its_new_path(tmp_path, monkeypatch):
    paths = np.cumsum(np.ones((5, 4, 2)), axis=0)
    first = figures.particles_figure(None, paths, (150.0, 150.0), tmp_path / "a.png", "particles")
    monkeypatch.setattr(figures.plt, "subplots", lambda *a, **k: pytest.fail("drawn again"))
    second = figures.particles_figure(None, paths, (150.0, 150.0), tmp_path / "b.png", "particles")
    assert second == tmp_path / "b.png" and second.read_bytes() == first.read_bytes()


def test_content_digest_tells_values_and_types_apart():
    assert content_digest({"a": [1, "x"], "b": np.zeros(2)}) == content_digest({"b": np.zeros(2), "a": [1, "x"]})
    assert content_digest(1) != content_digest(1.0)
    assert content_digest(1) != content_digest(True)
    assert content_digest(1.0) != content_digest(True)
    assert content_digest([b"Pseq 1bytes Q", b"R"]) != content_digest([b"P", [b"Qbytes R"]])
    assert content_digest(["ab", "c"]) != content_digest(["a", "bc"])
    assert content_digest(np.zeros((2, 3))) != content_digest(np.zeros((3, 2)))
    with pytest.raises(TypeError, match="cannot digest object"):
        content_digest(object())


def test_an_edit_of_the_drawing_code_draws_again(tmp_path):
    from pushenv.evaluation.figures import _source_digest

    module = tmp_path / "my_plots.py"
    module.write_text("LINE_WIDTH = 1\n")
    calls: list[int] = []
    figures.memo_png("test", {"x": 3}, counting_draw(calls), code=[module])
    figures.memo_png("test", {"x": 3}, counting_draw(calls), code=[module])
    module.write_text("LINE_WIDTH = 2\n")
    _source_digest.cache_clear()  # a process reads each source once; a new process sees the edit
    figures.memo_png("test", {"x": 3}, counting_draw(calls), code=[module])
    assert len(calls) == 2


def test_figures_tell_the_kinds_of_policy_apart_by_their_labels():
    """Colours and line styles follow the kind of policy: a re-push rule's planners by their
    suffix (any fixed threshold, keyword arguments dropped), an agent's seeds, one seed or a model
    file as an agent, anything else (a plugin's ``mine-best``) as another; a rule's variants share
    their colour in the noise sweep, and each agent gets its own marker."""
    from pushenv.evaluation.figures import AGENT, BEST, OBJECT_FRAME, OTHER, PAPER, _sweep_style, policy_kind

    assert policy_kind("fixed-7.5-best") == (BEST, "fixed-7.5")
    assert policy_kind("fixed-7.5") == (PAPER, "fixed-7.5")
    assert policy_kind("repush-object-frame") == (OBJECT_FRAME, "repush")
    assert policy_kind("repush-best(particles=81)") == (BEST, "repush")
    for agent in ("ppo@3", "runs/my_ppo.zip"):
        assert policy_kind(agent) == (AGENT, None)
    assert policy_kind("ppo (5 seeds)", aggregate=True) == (AGENT, None)
    for other in ("mine-best", "approach-push", "straight", "my_agents:make"):
        assert policy_kind(other) == (OTHER, None)
    colours: dict[str, str] = {}
    agents: list[str] = []
    paper, best = (_sweep_style(label, False, colours, agents) for label in ("fixed-7.5", "fixed-7.5-best"))
    assert paper["color"] == best["color"] and (paper["linestyle"], best["linestyle"]) == ("--", "-")
    assert _sweep_style("repush-best", False, colours, agents)["color"] == "tab:blue"
    first, second = (_sweep_style(label, True, colours, agents) for label in ("ppo", "dqn"))
    assert first["marker"] != second["marker"] and agents == ["ppo", "dqn"]


def test_the_success_bars_are_grouped_by_kind_with_a_gap_between_kinds():
    """``bar_positions``: the families in ``BAR_FAMILIES``' order, the table's order within one,
    and a gap wherever the family changes."""
    from pushenv.evaluation.figures import BAR_GROUP_GAP, bar_positions

    families = ["others", "agents", "others", "the paper's planners", "planners, best settings"]
    order, x = bar_positions(families)
    assert order == [4, 3, 1, 0, 2]  # best, paper, agents, then the two others in their order
    gap = 1.0 + BAR_GROUP_GAP
    assert np.allclose(x, [0.0, gap, 2 * gap, 3 * gap, 3 * gap + 1.0])
    assert bar_positions([]) == ([], pytest.approx(np.zeros(0)))
