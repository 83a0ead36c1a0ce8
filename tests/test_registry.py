"""The policy registry (``pushenv.policies``) on its own, as Gymnasium's env registry is tested:
register, re-register, make with keyword overrides, families, unknown ids with close matches,
``module:attr`` factories, and the discovery of plugins through the entry-point group."""

from __future__ import annotations

import importlib.metadata
import sys
import textwrap
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from conftest import kwargs_for

import pushenv  # noqa: F401  (registers the envs)
from pushenv import policies
from pushenv.observation import OBS_SIZE


class Echo(policies.BasePolicy):
    """A test policy: always ``action``; remembers what it was built with."""

    def __init__(self, scenario: str, action: int = 6, **extra: object) -> None:
        self.scenario, self.action, self.extra = scenario, action, extra

    def _predict(self, decoded, observation, state, episode_start, deterministic):  # type: ignore[no-untyped-def]
        return np.full(decoded.robot_x.shape[0], self.action), state


def parse_even(text: str) -> int:
    value = int(text)
    if value % 2:
        raise ValueError(f"{text} is odd")
    return value


@pytest.fixture
def fresh(monkeypatch: pytest.MonkeyPatch) -> dict[str, policies.PolicySpec]:
    """The registry as it is, restored after the test (what a test registers goes away)."""
    policies.ids()  # plugins loaded first, so that they are part of what is restored
    monkeypatch.setattr(policies, "registry", dict(policies.registry))
    return policies.registry


def _observation() -> np.ndarray:
    obs, _ = gym.make("pushenv/PushPaper-v0").reset(seed=0)
    return obs


def test_register_then_make_with_keyword_overrides(fresh: dict) -> None:
    policies.register("test-echo", f"{__name__}:Echo", action=3, description="a test")
    spec = policies.spec("test-echo")
    assert spec.id == "test-echo" and spec.kwargs == {"action": 3} and spec.entry_point == f"{__name__}:Echo"
    policy = policies.make("test-echo", "random")
    assert isinstance(policy, Echo) and policy.scenario == "random" and policy.action == 3
    assert policies.make("test-echo", "paper", action=5).action == 5  # make's keywords override the spec's
    assert "test-echo" in policies.ids()
    # a callable works as an entry point too
    policies.register("test-echo-callable", Echo, action=1)
    assert policies.make("test-echo-callable").action == 1


def test_re_registering_warns_and_replaces(fresh: dict) -> None:
    policies.register("test-echo", Echo, action=1)
    with pytest.warns(UserWarning, match="'test-echo' is registered already; overriding it"):
        policies.register("test-echo", Echo, action=2)
    assert policies.make("test-echo").action == 2


def test_a_family_is_one_registration(fresh: dict) -> None:
    policies.register("echo-<action>", Echo, params={"action": f"{__name__}:parse_even"}, extra_kw="x")
    assert "echo-<action>" not in policies.ids()  # a family is not listed, its members are named
    spec = policies.spec("echo-4")
    assert spec.id == "echo-4" and spec.family == "echo-<action>" and spec.kwargs == {"extra_kw": "x", "action": 4}
    assert policies.make("echo-8").action == 8
    with pytest.raises(ValueError, match=r"policy 'echo-3': not a valid name of the form echo-<action> \(3 is odd\)"):
        policies.spec("echo-3")
    with pytest.raises(ValueError, match="is a family of policies"):
        fresh["echo-<action>"].make("paper")


def test_unknown_ids_get_close_matches_and_the_listing(fresh: dict) -> None:
    with pytest.raises(ValueError, match=r"unknown policy 'repush-bets'. Did you mean 'repush-best'") as info:
        policies.make("repush-bets")
    assert "fixed-<deg>" in str(info.value) and "module:attr" in str(info.value)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"id": "", "entry_point": Echo}, "non-empty string"),
        ({"id": "a b", "entry_point": Echo}, "without spaces"),
        ({"id": "echo-<n>", "entry_point": Echo}, r"placeholders \['n'\] and params \[\] differ"),
        ({"id": "echo", "entry_point": Echo, "context": ("gpu",)}, r"unknown context \['gpu'\]"),
    ],
)
def test_bad_registrations_are_refused(fresh: dict, kwargs: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        policies.register(**kwargs)


@pytest.mark.parametrize(
    ("entry_point", "message"),
    [
        ("no_such_module_xyz:make", "cannot import 'no_such_module_xyz'"),
        (f"{__name__}:nothing_here", "has no attribute 'nothing_here'"),
        (f"{__name__}:OBS_SIZE", "is not callable"),
        ("no-colon", "must be 'module:attr'"),
    ],
)
def test_bad_entry_points_are_named(fresh: dict, entry_point: str, message: str) -> None:
    policies.register("test-bad", entry_point)
    with pytest.raises(ValueError, match=message):
        policies.make("test-bad")


def test_module_attr_is_a_factory_of_ones_own(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    (tmp_path / "my_policies.py").write_text(
        textwrap.dedent(
            """
            from pushenv.policies import StraightPolicy

            def make(scenario, speed=1):
                policy = StraightPolicy()
                policy.built_for = (scenario, speed)
                return policy
            """
        )
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    policy = policies.make("my_policies:make", "noisy", speed=2)
    assert policy.built_for == ("noisy", 2)
    assert policies.spec("my_policies:make").entry_point == "my_policies:make"


def test_a_broken_factory_of_ones_own_is_named_not_a_traceback(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A factory that takes no scenario, one that refuses a keyword, one that returns no policy:
    each a ValueError naming the id; so is an error raised inside a factory, its own chained."""
    (tmp_path / "broken_policies.py").write_text(
        textwrap.dedent(
            """
            import functools

            from pushenv.policies import StraightPolicy

            def no_scenario():
                return None

            def fixed(scenario):
                return object()

            def inside(scenario):
                return len(5)

            def need_hidden(scenario, hidden):
                return StraightPolicy()

            def quiet(factory):
                @functools.wraps(factory)
                def wrapper(scenario, *args, verbose=False, **kwargs):
                    return factory(scenario, *args, **kwargs)
                return wrapper

            wrapped = quiet(need_hidden)
            """
        )
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    with pytest.raises(ValueError, match=r"'broken_policies:no_scenario': its factory cannot be called as factory"):
        policies.make("broken_policies:no_scenario", "paper")
    with pytest.raises(ValueError, match=r"'broken_policies:fixed': bad keyword arguments \['speed'\]"):
        policies.make("broken_policies:fixed", "paper", speed=2)
    with pytest.raises(ValueError, match=r"its factory returned a object, which has no predict"):
        policies.make("broken_policies:fixed", "paper")
    with pytest.raises(ValueError, match=r"'broken_policies:inside': its factory raised TypeError: .* has no len") as e:
        policies.make("broken_policies:inside", "paper")
    assert isinstance(e.value.__cause__, TypeError)  # in Python, the factory's own traceback is chained
    assert isinstance(policies.make("broken_policies:need_hidden", "paper", hidden=3), policies.StraightPolicy)
    with pytest.raises(ValueError, match=r"needs more arguments .*'hidden'.*broken_policies:need_hidden:name=value"):
        policies.make("broken_policies:need_hidden", "paper")
    wrapped = policies.make("broken_policies:wrapped", "paper", hidden=3, verbose=True)  # the wrapper's own keyword
    assert isinstance(wrapped, policies.StraightPolicy)


def test_plugins_join_through_the_entry_point_group(fresh: dict, monkeypatch: pytest.MonkeyPatch) -> None:
    """A package that declares a ``pushenv.policies`` entry point has its ids registered on the
    first lookup, like the planners' and the agents' (which this project declares itself)."""
    installed = {ep.name: ep.value for ep in importlib.metadata.entry_points(group=policies.ENTRY_POINT_GROUP)}
    assert installed == {
        "planners": "pushenv_planners.registration:register_policies",
        "agents": "pushenv_agents.registration:register_policies",
    }
    module = type(sys)("test_plugin_pkg")
    module.register = lambda: policies.register("plugin-echo", Echo, action=7)  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "test_plugin_pkg", module)
    plugin = importlib.metadata.EntryPoint("echo", "test_plugin_pkg:register", policies.ENTRY_POINT_GROUP)
    broken = importlib.metadata.EntryPoint("broken", "no_such_plugin_xyz:register", policies.ENTRY_POINT_GROUP)
    monkeypatch.setattr(policies.importlib.metadata, "entry_points", lambda group: [plugin, broken])
    monkeypatch.setattr(policies, "_plugins_loaded", False)
    with pytest.warns(UserWarning, match="policy plugin 'broken'"):
        assert policies.make("plugin-echo").action == 7


def test_pprint_registry_lists_ids_and_families(capsys: pytest.CaptureFixture[str]) -> None:
    policies.pprint_registry()
    out = capsys.readouterr().out
    for shown in ("straight", "repush-best", "fixed-<deg>-best", "<agent>@<seed>", "<file>.zip", "ppo"):
        assert f"\n{shown} " in f"\n{out}"


# -- the base class: every registered policy, single and batched -----------------------------------

AGENTS = ("ppo", "dqn@1")


def _every_id() -> list[str]:
    planners = [i for i in policies.ids() if str(policies.spec(i).entry_point).startswith("pushenv_planners.")]
    return ["straight", *planners, "fixed-7.5-best", *AGENTS]


@pytest.mark.parametrize("name", _every_id())
def test_every_policy_is_a_base_policy_with_sb3_shapes(name: str, coarse: dict) -> None:
    if name in AGENTS:
        pytest.importorskip("stable_baselines3")
    kwargs = kwargs_for(name, coarse) if str(policies.spec(name).entry_point).startswith("pushenv_planners.") else {}
    policy = policies.make(name, "paper", **kwargs)
    assert isinstance(policy, policies.BasePolicy) and policy.batched
    obs = _observation()
    single, _ = policy.predict(obs)
    assert isinstance(single, np.ndarray) and single.shape == () and single.dtype == np.int64
    batch = np.stack([obs, obs, obs])
    actions, _ = policy.predict(batch)
    assert actions.shape == (3,) and actions.dtype == np.int64 and (actions == single).all()
    empty, _ = policy.predict(np.empty((0, OBS_SIZE), dtype=obs.dtype))
    assert empty.shape == (0,)
    with pytest.raises(ValueError, match="observation must have shape"):
        policy.predict(obs[:5])
