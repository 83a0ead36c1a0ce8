"""Shared test set-up: headless SDL so that render_mode="human" checks need no display."""

import os
import sys
from collections.abc import Iterator

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")
os.environ.setdefault("MPLBACKEND", "Agg")


import pytest  # noqa: E402


@pytest.fixture(autouse=True, scope="session")
def _sb3_logs_under_pytest(tmp_path_factory: pytest.TempPathFactory) -> Iterator[None]:
    """SB3's ``learn()`` without a tensorboard folder makes an empty ``SB3-<time>`` folder in the
    system's temp dir on every call (its ``SB3_LOGDIR`` default); the tests' go under pytest's."""
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("SB3_LOGDIR", str(tmp_path_factory.getbasetemp() / "sb3-logs"))
        yield


def _coarse_planner_kwargs(cache_dir):
    from pushenv_planners.grid import table1_push_grid
    from pushenv_planners.mdp import approach_grid

    return {
        "push_grid": table1_push_grid(xy_divisions=11, theta_divisions=12, phi_divisions=7),
        "approach_grid": approach_grid(xy_divisions=25, theta_divisions=12),
        "cache_dir": cache_dir,
        "progress": False,
    }


@pytest.fixture
def coarse_planners(tmp_path):
    """Planner keyword arguments for small, quick grids, cached in this test's tmp dir."""
    return _coarse_planner_kwargs(tmp_path / "cache")


@pytest.fixture(scope="module")
def coarse(tmp_path_factory):
    """The same coarse grids with one cache for the whole module (its planners built once)."""
    return _coarse_planner_kwargs(tmp_path_factory.mktemp("cache"))


def paper_frame_kwargs(kwargs):
    """``kwargs`` for the paper-frame ids: their approach grid comes from the push grid (Table 1:
    one grid for both modes), so the object-frame ``approach_grid`` is left out."""
    return {k: v for k, v in kwargs.items() if k != "approach_grid"}


def kwargs_for(name, kwargs):
    """``kwargs`` as the policy id ``name`` takes them (``paper_frame_kwargs`` for a paper-frame id)."""
    from pushenv import policies

    return paper_frame_kwargs(kwargs) if policies.spec(name).kwargs.get("approach_frame") == "workspace" else kwargs


def coarse_planner_ids(monkeypatch, kwargs):
    """Every planner id of ``pushenv.policies`` (families too) builds on ``kwargs``' grids: the
    registry is data, so the specs are replaced for the test (monkeypatch undoes it)."""
    from dataclasses import replace

    from pushenv import policies

    policies.ids()  # the plugins are loaded
    for key, spec in list(policies.registry.items()):
        if isinstance(spec.entry_point, str) and spec.entry_point.startswith("pushenv_planners."):
            extra = paper_frame_kwargs(kwargs) if spec.kwargs.get("approach_frame") == "workspace" else kwargs
            monkeypatch.setitem(policies.registry, key, replace(spec, kwargs={**spec.kwargs, **extra}))


@pytest.fixture
def coarse_registry(monkeypatch, coarse_planners):
    """The planners' ids on coarse grids (``coarse_planners``), for this test."""
    coarse_planner_ids(monkeypatch, coarse_planners)
    return coarse_planners


USER_MODULES = ("my_agents",)  # modules the tests write into their own folders, as a user would


@pytest.fixture(autouse=True)
def _forget_user_modules() -> Iterator[None]:
    """Each test imports its own ``my_agents`` (several tests write one, each in its own folder):
    none is left in ``sys.modules`` for the next test of the process to find instead of its own."""
    yield
    for name in USER_MODULES:
        sys.modules.pop(name, None)


@pytest.fixture(autouse=True)
def own_figure_cache(tmp_path_factory: pytest.TempPathFactory, monkeypatch: pytest.MonkeyPatch) -> None:
    """Every test draws its figures (``pushenv.evaluation.figures.memo_png``) into its own cache,
    outside the test's own ``tmp_path`` (which tests read as an output folder): none is a hit of
    an earlier run, and the user's cache gets none of them."""
    monkeypatch.setenv("PUSHENV_FIGURE_CACHE", str(tmp_path_factory.mktemp("figure-cache")))
