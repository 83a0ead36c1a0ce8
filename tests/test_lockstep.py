"""The lockstep runner gives, episode for episode, what each episode gives alone on ``gym.make``'s env."""

from __future__ import annotations

import sys

import gymnasium as gym
import numpy as np
import pytest

import pushenv
from pushenv.evaluation import PolicyRequest, evaluate, get_protocol, runner
from pushenv.evaluation.policies import RegistryBuilder
from pushenv.evaluation.runner import chunk_size, is_batched, run_episodes
from pushenv.observation import INDEX

SMALL = ("paper-small", "random-small", "noisy-small")


def records(results):
    return [r.as_dict() for r in results]


def both(policy, protocol_name, record=(), n=None):
    """(lockstep records, one-at-a-time records) of the protocol's first ``n`` episodes."""
    protocol = get_protocol(protocol_name)
    episodes = list(enumerate(protocol.episodes))[:n]
    kwargs = {"record": record, "noise": protocol.noise}
    together = run_episodes(policy, "p", protocol.scenario, episodes, **kwargs)
    alone = run_episodes(policy, "p", protocol.scenario, episodes, lockstep=False, **kwargs)
    return records(together), records(alone)


class RowPolicy:
    """A user's policy, not batched: one (10,) observation per call, its own state per episode
    (the steps taken, which its actions depend on)."""

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        assert np.shape(observation) == (10,) and np.shape(episode_start) == (1,)
        count = 0 if state is None or episode_start[0] else state
        action = int(abs(observation[0] * 7.3 + observation[3] * 3.1 + count)) % 20
        return np.int64(action), count + 1


class GoalKeeper:
    """A batched stateful policy whose state rows must follow their episodes: a row holds its
    episode's goal (fixed through an episode, different between episodes) and its step count."""

    batched = True

    def __init__(self):
        self.batches = []

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        obs = np.asarray(observation)
        goal = obs[:, [INDEX["goal_x"], INDEX["goal_y"]]]
        if state is None:
            state = np.zeros((len(obs), 3))
        state = state.copy()
        start = np.asarray(episode_start, dtype=bool)
        state[start, :2], state[start, 2] = goal[start], 0
        assert np.array_equal(state[:, :2], goal), "a state row went to another episode"
        self.batches.append(len(obs))
        actions = (np.floor(np.abs(obs[:, 0] * 7.3 + obs[:, 3] * 3.1)) + state[:, 2]).astype(np.int64) % 20
        state[:, 2] += 1
        return actions, state


def coarse_planners(scenario, cache_dir):
    """Coarse grids (a few seconds to solve) in the test's cache: identity, not quality."""
    from pushenv_planners.grid import table1_push_grid
    from pushenv_planners.mdp import approach_grid, goal_push_grid

    push_grid = (table1_push_grid if scenario == "paper" else goal_push_grid)(
        xy_divisions=14, theta_divisions=12, phi_divisions=7
    )
    grid = approach_grid(extent=120.0, xy_divisions=25, theta_divisions=12)
    return {"push_grid": push_grid, "approach_grid": grid, "cache_dir": cache_dir, "progress": False}


@pytest.mark.parametrize("name", SMALL)
def test_a_planner_gives_the_same_episodes_in_lockstep(name, tmp_path_factory):

    scenario = get_protocol(name).scenario
    cache = tmp_path_factory.getbasetemp() / "lockstep-planners"
    policy = pushenv.policies.make("repush-best", scenario, **coarse_planners(scenario, cache))
    assert is_batched(policy)
    together, alone = both(policy, name, record=[0, 3])
    assert together == alone
    assert together[3]["trajectory"]["plan_mode"]  # the policy's own modes recorded, as alone


@pytest.mark.parametrize("name", SMALL)
def test_an_agent_gives_the_same_episodes_in_lockstep(name):
    pytest.importorskip("stable_baselines3")
    from pushenv_agents import load_agent

    policy = load_agent("ppo", get_protocol(name).scenario, seed=0)
    assert is_batched(policy)
    together, alone = both(policy, name, record=[1])
    assert together == alone


@pytest.mark.parametrize("name", SMALL)
def test_a_per_row_policy_gives_the_same_episodes_in_lockstep(name):
    assert not is_batched(RowPolicy())
    together, alone = both(RowPolicy(), name, record=[2])
    assert together == alone


def test_a_plain_gymnasium_loop_gives_the_same_episodes():
    protocol = get_protocol("noisy-small")
    results = run_episodes(RowPolicy(), "row", protocol.scenario, list(enumerate(protocol.episodes))[:10])
    for episode, result in zip(protocol.episodes, results):
        env = gym.make(pushenv.ENV_ID, scenario=protocol.scenario)
        obs, info = env.reset(seed=episode.seed)
        policy, state, start, total, steps, done = RowPolicy(), None, True, 0.0, 0, False
        while not done:
            action, state = policy.predict(obs, state, np.array([start]))
            obs, reward, terminated, truncated, info = env.step(int(action))
            start, total, steps, done = False, total + reward, steps + 1, terminated or truncated
        assert (steps, total, info["is_success"], info["n_repush"]) == (
            result.steps,
            result.episode_return,
            result.success,
            result.n_repush,
        )


def test_a_policy_sees_the_envs_float32_observations_from_the_first_step():
    """Lockstep or alone, every observation handed to ``predict`` is the env's float32, the first
    (from the resets) too: a torch policy of float32 weights takes it as it is."""
    seen: set[tuple[str, bool]] = set()

    class Recording:
        def predict(self, observation, state=None, episode_start=None, deterministic=False):  # type: ignore[no-untyped-def]
            observation = np.asarray(observation)
            seen.add((observation.dtype.name, bool(np.any(episode_start))))
            n = len(observation) if observation.ndim == 2 else None
            return (np.full(n, 6) if n is not None else np.asarray(6)), state

    episodes = list(enumerate(get_protocol("random-small").episodes))[:4]
    run_episodes(Recording(), "recording", "random", episodes)
    run_episodes(Recording(), "recording", "random", episodes, lockstep=False)
    assert seen == {("float32", True), ("float32", False)}


def test_episodes_that_end_at_different_steps_leave_the_batch_with_their_state_rows():
    policy = GoalKeeper()
    together, alone = both(policy, "random-small", n=30)
    assert together == alone
    steps = [r["steps"] for r in together]
    assert len(set(steps)) > 10  # the episodes end at many different steps
    lockstep_batches = policy.batches[: max(steps)]  # the lockstep run came first
    assert lockstep_batches[0] == 30 and lockstep_batches == sorted(lockstep_batches, reverse=True)
    assert lockstep_batches[-1] == steps.count(max(steps))  # only the longest episodes are left at the end


def test_a_chunk_split_across_two_workers_equals_one_chunk(monkeypatch):
    protocol = get_protocol("noisy-small").subset("tiny", tuple(range(12)))
    specs = [PolicyRequest("straight")]
    one = evaluate(protocol, specs, workers=1, progress=False)["straight"].results
    assert len(runner.episode_tasks(protocol, specs, (), runner.DEFAULT_BUILDER, workers=1)) == 1
    monkeypatch.setattr(runner, "CHUNK", 5)
    assert [len(t[4][0][1]) for t in runner.episode_tasks(protocol, specs, (), runner.DEFAULT_BUILDER, workers=2)] == [
        5,
        5,
        2,
    ]
    two = evaluate(protocol, specs, workers=2, progress=False)["straight"].results
    assert records(one) == records(two)


def _best_policy(kind, scenario, tmp_path_factory):
    if kind == "planner":
        cache = tmp_path_factory.getbasetemp() / "lockstep-planners"
        return pushenv.policies.make("repush-best", scenario, **coarse_planners(scenario, cache))
    if kind == "agent":
        pytest.importorskip("stable_baselines3")
        from pushenv_agents import load_agent

        return load_agent("ppo", scenario, seed=0)
    return RowPolicy()


@pytest.mark.parametrize(
    ("kind", "name"), [("planner", "paper-small"), ("agent", "random-small"), ("row", "noisy-small")]
)
def test_the_best_episode_is_recorded_while_the_batch_runs_as_it_runs_alone(kind, name, tmp_path_factory):
    from pushenv.evaluation.figures import trajectory_key

    protocol = get_protocol(name)
    policy = _best_policy(kind, protocol.scenario, tmp_path_factory)
    episodes = list(enumerate(protocol.episodes))[:20]
    kwargs = {"noise": protocol.noise, "record_best": trajectory_key}
    together = run_episodes(policy, "p", protocol.scenario, episodes, record=[4], **kwargs)
    alone = run_episodes(policy, "p", protocol.scenario, episodes, record=[4], lockstep=False, **kwargs)
    assert records(together) == records(alone)
    kept = {r.index for r in together if r.trajectory is not None}
    wins = [r for r in together if r.success]
    best = max(wins, key=lambda r: (r.n_repush, -r.index)).index if wins else 0  # Fig. 10's choice
    assert kept == {4, best}
    (again,) = run_episodes(policy, "p", protocol.scenario, [episodes[best]], record=[best], lockstep=False, **kwargs)
    assert again.as_dict() == together[best].as_dict()  # the same as running that episode again


def test_no_episodes_give_no_results_with_a_best_episode_asked_for():
    from pushenv.evaluation.figures import trajectory_key

    for lockstep in (True, False):
        assert run_episodes(RowPolicy(), "p", "random", [], lockstep=lockstep, record_best=trajectory_key) == []


def test_the_figures_episode_is_the_most_re_pushed_success_else_the_first():
    from pushenv.evaluation.figures import trajectory_key

    def result(index, success, n_repush):
        return runner.EpisodeResult("p", index, index, "", success, not success, False, 9, n_repush, -9.0, 3)

    assert (
        max([result(0, False, 5), result(1, True, 1), result(2, True, 2), result(3, True, 2)], key=trajectory_key).index
        == 2
    )
    assert max([result(0, False, 0), result(1, False, 7), result(2, False, 1)], key=trajectory_key).index == 0
    assert max([result(0, False, 4), result(1, True, 0)], key=trajectory_key).index == 1


def test_the_best_episode_of_chunks_on_two_workers_is_the_one_of_one_chunk(monkeypatch):
    from pushenv.evaluation.figures import trajectory_key

    protocol = get_protocol("noisy-small").subset("tiny", tuple(range(12)))
    specs = [PolicyRequest("straight")]
    one = evaluate(protocol, specs, workers=1, progress=False, record_best=trajectory_key)["straight"]
    monkeypatch.setattr(runner, "CHUNK", 5)
    two = evaluate(protocol, specs, workers=2, progress=False, record_best=trajectory_key)["straight"]
    assert one.best is not None and two.best is not None
    assert one.best.as_dict() == two.best.as_dict() and one.best.trajectory
    assert records(one.results) == records(two.results)
    assert all(r.trajectory is None for r in two.results)  # only ``best`` keeps a trajectory


def test_chunk_sizes_give_each_worker_several_tasks_within_the_bounds():
    assert chunk_size(500, 22, 2) == 500  # many policies: each policy's protocol one batch
    assert chunk_size(5000, 22, 2) == runner.CHUNK  # ... up to the largest batch
    assert chunk_size(500, 1, 2) == 63  # one policy: 8 tasks for 2 workers
    assert chunk_size(10_000, 12, 2) == runner.CHUNK
    assert chunk_size(50, 1, 8) == runner.MIN_CHUNK  # never below MIN_CHUNK episodes ...
    assert chunk_size(5, 1, 8) == 5  # ... unless the protocol is smaller


def test_policies_built_only_in_the_workers_share_the_fewest_tasks_that_keep_the_load_even(monkeypatch):
    assert runner.grouped_bundles(15, 31, 2) == 1  # the comparison's agents beside its planners
    assert runner.grouped_bundles(16, 31, 2) == 2  # more than half the policies: every worker
    assert runner.grouped_bundles(3, 3, 4) == 4 and runner.grouped_bundles(0, 5, 2) == 0
    protocol = get_protocol("noisy-small").subset("tiny", tuple(range(12)))
    monkeypatch.setattr(runner, "CHUNK", 5)
    monkeypatch.setattr(pushenv.policies, "registry", dict(pushenv.policies.registry))
    for name in ("test-a", "test-b"):  # the straight baseline under other names (run-time registrations)
        pushenv.policies.register(name, "pushenv.policies:_straight")
    specs = [PolicyRequest("straight"), PolicyRequest("test-a"), PolicyRequest("test-b")]
    build = RegistryBuilder(progress=False)
    tasks = runner.episode_tasks(protocol, specs, (3,), build, 2, grouped=[specs[2]])
    parts = [[(spec.name, len(episodes), recorded) for spec, episodes, recorded in t[4]] for t in tasks]
    assert parts[0] == [("test-b", 5, (3,)), ("test-b", 5, ()), ("test-b", 2, ())]  # one task, first
    assert parts[1:] == [[(name, n, r)] for name in ("straight", "test-a") for n, r in ((5, (3,)), (5, ()), (2, ()))]
    alone = runner.episode_tasks(protocol, specs, (3,), build, 2)
    assert [len(t[4]) for t in alone] == [1] * 9  # nothing grouped: one chunk a task
    # the same episodes whichever way the tasks are cut: 1 worker, 2 workers with one grouped
    one = evaluate(protocol, specs, workers=1, progress=False, build=build)
    two = evaluate(protocol, specs, workers=2, progress=False, build=build, prebuild=lambda s: s.name != "test-b")
    assert {k: records(v.results) for k, v in one.items()} == {k: records(v.results) for k, v in two.items()}


def test_which_policies_are_batched():
    class Flagged:
        batched = True

    class Truthy:
        batched = 1  # only True itself counts

    assert is_batched(Flagged()) and not is_batched(Truthy()) and not is_batched(object())
    from pushenv.evaluation.policies import StraightPolicy

    assert is_batched(StraightPolicy())
    if "stable_baselines3" in sys.modules:
        from stable_baselines3 import PPO

        model = PPO("MlpPolicy", gym.make(pushenv.ENV_ID), n_steps=64, batch_size=64, device="cpu")
        assert is_batched(model) and is_batched(model.policy)


def test_a_state_without_rows_is_refused_with_the_policys_name():
    class Opaque:
        batched = True

        def predict(self, observation, state=None, episode_start=None, deterministic=True):
            return np.zeros(len(observation), dtype=np.int64), {"memory": 1}

    with pytest.raises(ValueError, match="policy 'opaque' returned a state of type dict"):
        run_episodes(Opaque(), "opaque", "random", list(enumerate(get_protocol("random-small").episodes))[:5])


def test_bad_actions_name_the_policy():
    class Floats:
        batched = True

        def predict(self, observation, state=None, episode_start=None, deterministic=True):
            return np.full(len(observation), 2.5), state

    class OutOfRange:
        batched = True

        def predict(self, observation, state=None, episode_start=None, deterministic=True):
            return np.full(len(observation), 20), state

    episodes = list(enumerate(get_protocol("random-small").episodes))[:3]
    with pytest.raises(ValueError, match="policy 'floats' returned actions of dtype float64"):
        run_episodes(Floats(), "floats", "random", episodes)
    with pytest.raises(ValueError, match=r"policy 'big': actions must be integers in \[0, 20\)"):
        run_episodes(OutOfRange(), "big", "random", episodes)
