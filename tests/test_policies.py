"""The project's policy registry (``scripts.policies``): names from every layer, checked
before work, built with the protocol's noise; every policy reads observations the same way."""

from __future__ import annotations

from dataclasses import replace

import gymnasium as gym
import numpy as np
import pytest
from conftest import kwargs_for

import pushenv
import pushenv.policies
from pushenv.evaluation.policies import PolicyRequest, RegistryBuilder
from pushenv.evaluation.protocols import scaled_noise
from scripts import policies
from scripts.policies import build_policy, check_policy_names


def test_the_protocols_noise_reaches_the_noise_aware_planners(monkeypatch):
    """build_policy hands a sweep's noise to the re-push planners only (they push particles under it)."""
    seen = []
    pushenv.policies.ids()  # the plugins are loaded
    for key, spec in list(pushenv.policies.registry.items()):
        if isinstance(spec.entry_point, str) and spec.entry_point.startswith("pushenv_planners."):
            spy = lambda scenario, _id=key, **kw: seen.append((_id, kw)) or pushenv.policies.StraightPolicy()  # noqa: E731
            monkeypatch.setitem(pushenv.policies.registry, key, replace(spec, entry_point=spy, kwargs={}))
    loud = scaled_noise(3)
    build_policy(PolicyRequest("repush-best"), "noisy", loud)
    build_policy(PolicyRequest("approach-push"), "noisy", loud)
    build_policy(PolicyRequest("fixed-10-best"), "noisy")
    build_policy(PolicyRequest("fixed-7.5-best"), "noisy", loud)  # a name of the fixed-<deg> family
    RegistryBuilder(progress=False)(PolicyRequest("approach-push"), "random")
    assert seen == [
        ("repush-best", {"noise": loud}),
        ("approach-push", {}),
        ("fixed-10-best", {}),
        ("fixed-<deg>-best", {"deg": 7.5, "noise": loud}),
        ("approach-push", {"progress": False}),
    ]


def test_policy_names_are_checked_before_work():
    check_policy_names(["straight", "repush-best", "fixed-12.5", "ppo"], ("paper", "random"))
    with pytest.raises(ValueError, match="unknown policy 'bogus'"):
        check_policy_names(["straight", "bogus"])
    with pytest.raises(ValueError, match="model file '/nonexistent/model.zip' not found"):
        check_policy_names(["/nonexistent/model.zip"])


def test_agents_without_their_libraries_are_named_with_the_extra(monkeypatch):
    import pushenv_agents.registration

    monkeypatch.setattr(pushenv_agents.registration, "installed", lambda: False)
    chosen = [r.name for r in policies.default_policies(("paper",))[0]]
    assert "straight" in chosen and "repush-best" in chosen and "ppo" not in chosen
    with pytest.raises(ValueError, match=r"'ppo': the agents need stable-baselines3 and torch \(pip install"):
        check_policy_names(["ppo"])
    with pytest.raises(ValueError, match=r"pushenv\[rl\]"):
        build_policy(PolicyRequest("dqn"), "random")


def test_project_policies_pickle_by_reference():
    import pickle

    build = RegistryBuilder(progress=False)
    assert pickle.loads(pickle.dumps(build)) == build


def _observations(n: int) -> np.ndarray:
    env = gym.make(pushenv.ENV_ID, scenario="random")
    obs = [env.reset(seed=seed)[0] for seed in range(max(n, 1))]
    return np.array(obs[:n]).reshape(n, pushenv.observation.OBS_SIZE)


@pytest.fixture(scope="module")
def every_kind_of_policy(coarse):
    """A built-in, planners of each family (coarse grids) and a shipped agent."""
    built = {"straight": build_policy(PolicyRequest("straight"), "paper")}
    for name in ("approach-push", "repush-best", "fixed-10", "push-only-best"):
        built[name] = build_policy(PolicyRequest(name, tuple(kwargs_for(name, coarse).items())), "paper")
    for name in ("ppo", "dqn"):
        built[name] = build_policy(PolicyRequest(name), "paper")
    return built


@pytest.mark.parametrize("bad", ["nan", "inf", "shape", "mode"])
def test_every_policy_refuses_a_bad_observation_the_same_way(every_kind_of_policy, bad):
    obs = _observations(3)
    if bad == "nan":
        obs[1, 0] = np.nan
        expected = r"non-finite values \(NaN or inf\) in row\(s\) \[1\]"
    elif bad == "inf":
        obs[2, 4] = np.inf
        expected = r"non-finite values \(NaN or inf\) in row\(s\) \[2\]"
    elif bad == "shape":
        obs = obs[:, :9]
        expected = r"observation must have shape \(10,\) or \(N, 10\), got \(3, 9\)"
    else:
        obs[0, 7:] = (1.0, 1.0, 0.0)
        expected = r"mode columns are not one-hot in row\(s\) \[0\]"
    for name, policy in every_kind_of_policy.items():
        with pytest.raises(ValueError, match=expected):
            policy.predict(obs, deterministic=True)
        assert name


@pytest.mark.parametrize("n", [0, 1, 5])
def test_every_policy_gives_one_action_per_observation(every_kind_of_policy, n):
    obs = _observations(n)
    for name, policy in every_kind_of_policy.items():
        actions, _ = policy.predict(obs, deterministic=True)
        assert actions.shape == (n,) and actions.dtype == np.int64, (name, actions.shape, actions.dtype)
        assert ((0 <= actions) & (actions < pushenv.N_MOTIONS)).all(), name


def test_every_policy_gives_one_action_for_one_unbatched_observation(every_kind_of_policy):
    obs = _observations(1)[0]
    for name, policy in every_kind_of_policy.items():
        action, _ = policy.predict(obs, deterministic=True)
        assert np.shape(action) == () and 0 <= int(action) < pushenv.N_MOTIONS, (name, np.shape(action))


def test_a_core_install_compares_the_planners_and_names_the_skipped_agents_in_one_line():
    """Without stable-baselines3 (a core install), the default comparison leaves the agents out."""
    import subprocess
    import sys

    code = (
        "import sys; sys.modules['stable_baselines3'] = None\n"
        "from scripts import compare\n"
        "args = compare.build_parser().parse_args(['--protocols', 'paper-small', '--out', 'unused'])\n"
        "protocols, specs, notes = compare.resolve(args)\n"
        "print([s.name for s in specs]); print(notes)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    names, notes = out.splitlines()
    assert "'ppo'" not in names and "'dqn'" not in names and "'bc'" not in names
    assert "'repush-best'" in names and "'straight'" in names
    assert notes == (
        "['ppo, dqn, bc skipped: the agents need stable-baselines3 and torch (pip install \"pushenv[rl]\")']"
    )
