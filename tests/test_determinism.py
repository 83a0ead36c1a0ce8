"""Determinism: the same seed gives the same episode in a new process, in a ``spawn`` subprocess and
in the vector env, whatever ran before and whatever the global random generators hold.

An episode is fingerprinted by ``scripts.soak.episode_digest`` (SHA-256 of every observation,
reward, flag and info value of a seeded random-motion run, episodes continuing through resets).
Same-process reruns after other episodes and the vector env's agreement with single envs are in
tests/test_env.py and tests/test_vector.py; this file adds the process boundary.
"""

import json
import multiprocessing
import os
import random
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import pushenv
from scripts.soak import episode_digest

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = sorted(pushenv.SCENARIOS)
SEED = 2024
VECTOR_ENVS = 4

# (scenario, seed, n_steps, vector_envs): every scenario single and vector.
CASES = [(s, SEED, 300, 0) for s in SCENARIOS] + [(s, SEED, 150, VECTOR_ENVS) for s in SCENARIOS]


def digests(cases) -> list[str]:
    return [episode_digest(*case) for case in cases]


def _digest_case(case) -> str:  # top-level so that a spawned worker can unpickle it
    return episode_digest(*case)


@pytest.fixture(scope="module")
def here() -> list[str]:
    return digests(CASES)


def test_the_digest_tells_episodes_apart(here):
    assert len(set(here)) == len(here)
    assert episode_digest("random", SEED + 1) != episode_digest("random", SEED)
    assert episode_digest("noisy", SEED, 300) != episode_digest("noisy", SEED, 299)


@pytest.mark.parametrize("hash_seed", ["0", "12345"])
def test_same_seed_same_episode_in_a_new_process(here, hash_seed):
    """A fresh interpreter (with a different PYTHONHASHSEED) reproduces every episode bit for bit."""
    code = (
        "import json, sys\n"
        "from scripts.soak import episode_digest\n"
        f"print(json.dumps([episode_digest(*case) for case in {CASES!r}]))\n"
    )
    env = {
        **os.environ,
        "PYTHONHASHSEED": hash_seed,
        "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]),
    }
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout.strip().splitlines()[-1]) == here


def test_same_seed_same_episode_in_a_spawned_subprocess(here):
    ctx = multiprocessing.get_context("spawn")
    with ctx.Pool(1) as pool:
        assert pool.map(_digest_case, CASES) == here


def test_episodes_ignore_the_global_random_generators(here):
    """Only the env's own generator is used: reseeding or draining numpy's and Python's global
    generators changes nothing."""
    saved = np.random.get_state(), random.getstate()  # noqa: NPY002 - the legacy global generator on purpose
    try:
        np.random.seed(99)  # noqa: NPY002
        random.seed(99)
        np.random.random(1000)  # noqa: NPY002
        random.random()
        assert digests(CASES) == here
    finally:
        np.random.set_state(saved[0])  # noqa: NPY002
        random.setstate(saved[1])


# -- planners: deterministic given the observation ----------------------------------------------

PLANNER_NAMES = ("approach", "push", "approach-push")


def small_planner_kwargs(scenario: str, cache_dir: str) -> dict:
    """Coarse grids (a few seconds to solve) in a private cache: determinism, not quality."""
    from pushenv_planners.grid import table1_push_grid
    from pushenv_planners.mdp import approach_grid, goal_push_grid

    push_grid = (table1_push_grid if scenario == "paper" else goal_push_grid)(
        xy_divisions=14, theta_divisions=12, phi_divisions=7
    )
    return {
        "push_grid": push_grid,
        "approach_grid": approach_grid(extent=120.0, xy_divisions=25, theta_divisions=12),
        "cache_dir": Path(cache_dir),
        "progress": False,
    }


def planner_observations(scenario: str, n: int = 24) -> np.ndarray:
    """Observations along random-motion episodes (approach, push and repush states)."""
    import gymnasium as gym

    env = gym.make(pushenv.ENV_ID, scenario=scenario)
    rng = np.random.default_rng(5)
    out = []
    obs, _ = env.reset(seed=77)
    while len(out) < n:
        out.append(obs)
        obs, _, term, trunc, _ = env.step(int(rng.integers(pushenv.N_MOTIONS)))
        if term or trunc:
            obs, _ = env.reset()
    return np.stack(out)


def planner_actions(scenario: str, cache_dir: str) -> dict[str, list[int]]:
    """Top-level (for a spawned worker): every planner's actions on ``planner_observations``."""

    obs = planner_observations(scenario)
    actions = {}
    for name in PLANNER_NAMES:
        policy = pushenv.policies.make(name, scenario, **small_planner_kwargs(scenario, cache_dir))
        a, _ = policy.predict(obs, state=None, episode_start=np.ones(len(obs), dtype=bool))
        actions[name] = np.asarray(a).tolist()
    return actions


@pytest.fixture(scope="module")
def planner_cache(tmp_path_factory) -> str:
    return str(tmp_path_factory.mktemp("planner-cache"))


@pytest.mark.parametrize("scenario", ["paper", "random"])
def test_planners_are_deterministic_given_the_observation(scenario, planner_cache):
    """Twice on the same batch: the same actions; each row alone: its action in the batch (no
    dependence on the other rows); a permuted batch: the permuted actions."""

    obs = planner_observations(scenario)
    start = np.ones(len(obs), dtype=bool)
    for name in PLANNER_NAMES:
        policy = pushenv.policies.make(name, scenario, **small_planner_kwargs(scenario, planner_cache))
        first, _ = policy.predict(obs, state=None, episode_start=start)
        second, _ = policy.predict(obs.copy(), state=None, episode_start=start)
        assert np.array_equal(first, second), name
        assert first.dtype == np.int64 and first.shape == (len(obs),)
        assert ((first >= 0) & (first < pushenv.N_MOTIONS)).all()
        alone = [int(policy.predict(o, state=None, episode_start=np.ones(1, dtype=bool))[0]) for o in obs]
        assert alone == first.tolist(), name
        order = np.random.default_rng(1).permutation(len(obs))
        permuted, _ = policy.predict(obs[order], state=None, episode_start=start)
        assert np.array_equal(permuted, first[order]), name


def test_planners_loaded_from_the_disk_cache_in_a_spawned_process_act_the_same(planner_cache):
    """The parent solves (and caches) the tables; a spawned worker loads them from disk: the same
    actions, so the cache round trip and a new process change nothing."""
    here = {scenario: planner_actions(scenario, planner_cache) for scenario in ("paper", "random")}
    ctx = multiprocessing.get_context("spawn")
    with ctx.Pool(1) as pool:
        there = pool.starmap(planner_actions, [("paper", planner_cache), ("random", planner_cache)])
    assert there == [here["paper"], here["random"]]


# -- shipped agents: deterministic predict, whatever the process or the batch ---------------------


def agent_actions(name: str, scenario: str, threads: int) -> list[int]:
    """Top-level (for a spawned worker): a shipped agent's deterministic actions, with ``threads``
    torch threads, on ``planner_observations``."""
    import torch

    import pushenv_agents

    torch.set_num_threads(threads)
    obs = planner_observations(scenario, n=200)
    actions, _ = pushenv_agents.load_agent(name, scenario).predict(obs, deterministic=True)
    return np.asarray(actions).tolist()


def test_shipped_ppo_acts_the_same_batched_alone_and_in_a_spawned_process():
    import pushenv_agents

    scenarios = ("paper", "random")
    here = [agent_actions("ppo", scenario, threads=1) for scenario in scenarios]
    for scenario, actions in zip(scenarios, here):
        policy = pushenv_agents.load_agent("ppo", scenario)
        obs = planner_observations(scenario, n=200)
        assert [int(policy.predict(o, deterministic=True)[0]) for o in obs[:40]] == actions[:40], scenario
    ctx = multiprocessing.get_context("spawn")
    with ctx.Pool(1) as pool:  # another process, with two torch threads
        assert pool.starmap(agent_actions, [("ppo", s, 2) for s in scenarios]) == here


# -- the stateful re-push family: deterministic given the observations and episode starts ----------

REPUSH_NAMES = ("repush", "fixed-10", "push-only")


def repush_rollout(name: str, scenario: str, cache_dir: str, num_envs: int = 4, steps: int = 60) -> list[list[int]]:
    """Top-level (for a spawned worker): actions (steps, num_envs) of a re-push policy driving the
    vector env from reset(seed=31), its ``state`` carried and reset by ``episode_start``."""
    import gymnasium as gym

    from pushenv_planners.grid import table1_push_grid
    from pushenv_planners.mdp import approach_grid, goal_push_grid
    from pushenv_planners.repush import make_repush_policy

    push_grid = table1_push_grid if scenario == "paper" else goal_push_grid
    # The paper-frame rows take their approach grid from the push grid (Table 1), on which the
    # snapped 10 mm / 10 deg motions must still leave their node (16.7 mm, 15 deg).
    coarse = {
        "push_grid": push_grid(xy_divisions=16, theta_divisions=24, phi_divisions=7),
        "cache_dir": Path(cache_dir),
        "progress": False,
    }
    if name.endswith("-best") or name.endswith("-object-frame"):
        coarse["approach_grid"] = approach_grid(xy_divisions=25, theta_divisions=12)
    policy = make_repush_policy(name, scenario, **coarse)
    venv = gym.make_vec(pushenv.ENV_ID, num_envs=num_envs, scenario=scenario)
    obs, _ = venv.reset(seed=31)
    state, start, actions = None, np.ones(num_envs, dtype=bool), []
    for _ in range(steps):
        a, state = policy.predict(obs, state=state, episode_start=start, deterministic=True)
        actions.append(np.asarray(a).tolist())
        obs, _, term, trunc, _ = venv.step(np.asarray(a, dtype=np.int64))
        start = term | trunc
    venv.close()
    return actions


def test_repush_policies_are_deterministic_and_their_rows_independent(planner_cache):
    """The same rollout twice gives the same actions; sub-env 0 driven alone gets the actions it got
    as row 0 of the batch (its per-row state does not leak between rows); a spawned process that
    loads the eq. 9 tables from the disk cache gives the same actions."""
    cases = [(name, "paper") for name in REPUSH_NAMES] + [("repush", "random")]
    here = [repush_rollout(name, scenario, planner_cache) for name, scenario in cases]
    for (name, scenario), batch in zip(cases, here):
        assert len({a for row in batch for a in row}) >= 3, "the rollout exercises several motions"
        assert repush_rollout(name, scenario, planner_cache) == batch, name
        alone = repush_rollout(name, scenario, planner_cache, num_envs=1, steps=25)
        assert [row[0] for row in alone] == [row[0] for row in batch[:25]], name
    ctx = multiprocessing.get_context("spawn")
    with ctx.Pool(1) as pool:
        assert pool.starmap(repush_rollout, [(n, s, planner_cache) for n, s in cases]) == here
