"""``pushenv-demos``: a policy's episodes as a Minari dataset that Minari reads back and that replays
in the env to the same outcomes; bad input refused; an interrupted or killed write leaves no
dataset that looks complete."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from pushenv.io import TEMPORARY_MARK
from scripts import demos

minari = pytest.importorskip("minari")


@pytest.fixture
def root(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """An empty Minari datasets root, also ``MINARI_DATASETS_PATH`` (so Minari's own calls see it)."""
    folder = tmp_path / "datasets"
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(folder))
    return folder


def test_three_episodes_written_reloaded_by_minari_and_replayed(root: Path, coarse_registry: dict, capsys) -> None:  # type: ignore[no-untyped-def]
    argv = ["--policy", "repush-best", "--scenario", "paper", "--episodes", "3", "--first-seed", "7", "--no-progress"]
    assert demos.main(argv) == 0
    assert "pushenv/paper/repush-best-v0: 3 episodes" in capsys.readouterr().out
    assert "pushenv/paper/repush-best-v0" in minari.list_local_datasets()
    dataset = minari.load_dataset("pushenv/paper/repush-best-v0")
    assert dataset.total_episodes == 3 and dataset.spec.env_spec.id == "pushenv/Push-v0"
    assert dataset.spec.env_spec.kwargs == {"scenario": "paper"}
    assert dataset.storage.metadata["algorithm_name"] == "repush-best" and dataset.observation_space.shape == (10,)
    seeds = [m["seed"] for m in dataset.storage.get_episode_metadata(range(3))]
    assert seeds == [7, 8, 9]
    env = dataset.recover_environment()
    outcomes = []
    for seed, episode in zip(seeds, dataset.iterate_episodes()):
        n = len(episode.actions)
        assert episode.observations.shape == (n + 1, 10) and episode.observations.dtype == np.float32
        assert all(len(episode.infos[k]) == n + 1 for k in demos.INFO_KEYS)
        np.testing.assert_array_equal(episode.infos["mode"], episode.observations[:, 7:].argmax(axis=1))  # one-hot
        obs, _ = env.reset(seed=seed)
        np.testing.assert_array_equal(obs, episode.observations[0])
        for t, action in enumerate(episode.actions):
            obs, reward, terminated, truncated, info = env.step(int(action))
            np.testing.assert_array_equal(obs, episode.observations[t + 1])
            assert reward == episode.rewards[t]
            assert (terminated, truncated) == (episode.terminations[t], episode.truncations[t])
            assert info["is_success"] == episode.infos["is_success"][t + 1]
            assert np.array_equal(info["robot"], episode.infos["robot"][t + 1])
        assert terminated or truncated
        outcomes.append(bool(info["is_success"]))
    assert outcomes == [bool(e.infos["is_success"][-1]) for e in dataset.iterate_episodes()]
    assert len({e.observations[0].tobytes() for e in dataset.iterate_episodes()}) == 3  # three starts


def test_bad_input_is_refused_before_any_episode(root: Path, capsys: pytest.CaptureFixture[str]) -> None:
    base = ["--scenario", "random", "--no-progress"]
    assert demos.main(["--policy", "nope", "--episodes", "2", *base]) == 2
    assert "unknown policy 'nope'" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exit_:
        demos.main(["--policy", "straight", "--episodes", "0", *base])
    assert exit_.value.code == 2 and "--episodes: must be an integer >= 1, got 0" in capsys.readouterr().err
    assert demos.main(["--policy", "straight", "--episodes", "2", "--dataset-id", "bad id", *base]) == 2
    assert "--dataset-id 'bad id': Malformed dataset ID" in capsys.readouterr().err
    assert demos.main(["--policy", "straight", "--episodes", "2", "--dataset-id", "bad_id", *base]) == 2
    assert "--dataset-id 'bad_id': no version; a dataset id has the form [namespace/]name-vN" in capsys.readouterr().err
    assert demos.main(["--policy", "ppo", "--episodes", "2", *base]) == 2
    assert "--policy 'ppo' names every training seed; give one, e.g. ppo@0" in capsys.readouterr().err
    assert demos.main(["--policy", "straight", "--episodes", "2", "--noise-levels", "2", *base]) == 2
    assert "scenario 'random' has no noise to scale" in capsys.readouterr().err
    assert demos.main(["--policy", "straight", "--episodes", "2", *base]) == 0
    capsys.readouterr()
    assert demos.main(["--policy", "straight", "--episodes", "5", *base]) == 2
    assert "dataset 'pushenv/random/straight-v0' exists already" in capsys.readouterr().err
    assert minari.load_dataset("pushenv/random/straight-v0").total_episodes == 2  # left as it was


def test_an_interrupted_write_leaves_nothing(root: Path, monkeypatch: pytest.MonkeyPatch, capsys) -> None:  # type: ignore[no-untyped-def]
    """Ctrl-C while Minari writes the episodes: exit 130, one line, no dataset, no temporary folder."""
    from minari.dataset._storages.hdf5_storage import HDF5Storage

    write = HDF5Storage.update_episodes

    def interrupted(self, episodes):  # type: ignore[no-untyped-def]
        write(self, list(episodes)[:1])  # one episode on disk, then Ctrl-C
        raise KeyboardInterrupt

    monkeypatch.setattr(HDF5Storage, "update_episodes", interrupted)
    assert demos.main(["--policy", "straight", "--scenario", "random", "--episodes", "3", "--no-progress"]) == 130
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"interrupted: {demos.KEPT}"]
    assert minari.list_local_datasets() == {} and not (root / "pushenv" / "random" / "straight-v0").exists()
    assert [p for p in root.rglob("*") if TEMPORARY_MARK in p.name] == []


KILLED = """
import os, signal, sys
from minari.dataset._storages.hdf5_storage import HDF5Storage
from scripts import demos
write = HDF5Storage.update_episodes
def killed(self, episodes):
    write(self, list(episodes)[:2])  # two of three episodes on disk, then the process dies
    os.kill(os.getpid(), signal.SIGKILL)
HDF5Storage.update_episodes = killed
demos.main(["--policy", "straight", "--scenario", "random", "--episodes", "3", "--no-progress"])
"""


def test_a_killed_write_does_not_look_like_a_dataset(root: Path) -> None:
    """SIGKILL mid-write (no clean-up runs): what is left is a hidden temporary folder, which Minari
    neither lists nor loads under the id; the same command then writes the whole dataset."""
    done = subprocess.run([sys.executable, "-c", KILLED], env=os.environ.copy(), capture_output=True, cwd=os.getcwd())
    assert done.returncode == -signal.SIGKILL
    left = [p for p in root.iterdir() if p.name != "pushenv"]
    assert len(left) == 1 and left[0].name.startswith(f".straight-v0{TEMPORARY_MARK}")  # hidden: Minari skips it
    assert minari.list_local_datasets() == {}
    with pytest.raises(Exception, match="straight-v0"):
        minari.load_dataset("pushenv/random/straight-v0")
    assert demos.main(["--policy", "straight", "--scenario", "random", "--episodes", "3", "--no-progress"]) == 0
    assert minari.load_dataset("pushenv/random/straight-v0").total_episodes == 3


def test_noise_levels_cycle_per_episode(root: Path) -> None:
    episodes = demos.collect("straight", "noisy", 3, first_seed=0, noise_levels=[1, 3], progress=False)
    assert [e.infos["noise_scale"][0] for e in episodes] == [1.0, 3.0, 1.0]
    env = gym.make(demos.ENV_ID, **demos.env_kwargs("noisy", demos.level_noise("noisy", 3)))
    base = gym.make(demos.ENV_ID, scenario="noisy").unwrapped.world.noise
    assert env.unwrapped.world.noise.wheel_slip_std == pytest.approx(3 * base.wheel_slip_std)


def test_a_relative_root_is_written_and_read_back(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    argv = ["--policy", "straight", "--scenario", "paper", "--episodes", "2", "--root", "rel", "--no-progress"]
    assert demos.main(argv) == 0
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "rel"))
    assert minari.load_dataset("pushenv/paper/straight-v0").total_episodes == 2


class Counting:
    """A recurrent policy: its state counts the steps of the episode (reset where episode_start),
    and its action is that count (mod 20); SB3's ``predict`` contract."""

    def predict(self, obs, state=None, episode_start=None, deterministic=False):  # type: ignore[no-untyped-def]
        count = 0 if state is None or bool(np.asarray(episode_start).all()) else state
        return np.asarray(count % 20), count + 1


def test_a_recurrent_policy_gets_its_state_back_each_step_and_a_fresh_one_each_episode() -> None:
    """The re-push planners keep their plan in ``state``: the demonstrations and the unseen-seeds
    check hand it back at every step, as the project's evaluator does."""
    from scripts import unseen

    env = gym.make(demos.ENV_ID, scenario="random")
    for seed in (0, 1):
        episode = demos.run_episode(env, Counting(), seed)
        np.testing.assert_array_equal(episode.actions, np.arange(len(episode.actions)) % 20)
    outcome = unseen.play(Counting(), env, [0, 1], progress=False, label="counting")
    assert outcome["steps"] == [len(demos.run_episode(env, Counting(), s).actions) for s in (0, 1)]


def test_the_unseen_check_names_who_left_the_workspace_and_in_which_mode() -> None:
    """A failure is told by who is outside the workspace at the last step, and the mode then;
    a success or a step-limit cut has none."""
    from pushenv.params import PhysicsParams
    from scripts import unseen

    inside, outside, params = (10.0, 20.0, 0.0), (-1.0, 20.0, 0.0), PhysicsParams()  # a 250 mm workspace
    assert unseen.left_workspace({"robot": outside, "object": (5.0, 5.0)}, params) == "robot"
    assert unseen.left_workspace({"robot": inside, "object": (5.0, 251.0)}, params) == "object"
    assert unseen.left_workspace({"robot": outside, "object": (260.0, 5.0)}, params) == "both"

    class Forward:
        """Drives straight on (action 6, 10 mm forward) until it leaves the workspace."""

        def predict(self, obs, state=None, episode_start=None, deterministic=False):  # type: ignore[no-untyped-def]
            return np.asarray(6), state

    env = gym.make(demos.ENV_ID, scenario="random")
    outcome = unseen.play(Forward(), env, list(range(20)), progress=False, label="forward")
    for success, cut, kind in zip(outcome["success"], outcome["truncated"], outcome["failures"], strict=True):
        assert (kind is None) == (success or cut)
        assert kind is None or kind.split(" in ")[0] in {"robot", "object", "both"}
    assert outcome["failures"].count("robot in approach") >= 10  # a robot driving off mostly misses the object


def test_the_unseen_check_tells_a_loop_from_a_drift_at_the_step_limit() -> None:
    """A motion and its inverse (10 mm forward, 10 mm back) return to the state up to float
    rounding: a loop of period 2, whatever the last bits; a turn in place that never comes back
    within the limit is no loop; an episode that ended otherwise has no period."""
    from pushenv.motions import STRAIGHT
    from scripts import unseen

    back = 2 + 9 + 4  # straight back (pushenv.motions: 2 turns, 9 forward arcs, then the backward ones)

    class Rocking:
        """Forward and back in turn: the robot rocks in place, as DQN's greedy loops do."""

        def __init__(self, actions: tuple[int, ...]) -> None:
            self.actions, self.t = actions, 0

        def predict(self, obs, state=None, episode_start=None, deterministic=False):  # type: ignore[no-untyped-def]
            self.t = 0 if episode_start is not None and episode_start.any() else self.t + 1
            return np.asarray(self.actions[self.t % len(self.actions)]), state

    env = gym.make(demos.ENV_ID, scenario="random", max_episode_steps=30)
    rocking = unseen.play(Rocking((STRAIGHT, back)), env, list(range(10)), progress=False, label="rocking")
    cut = [c for c, t in zip(rocking["cycle"], rocking["truncated"], strict=True) if t]
    assert len(cut) >= 5 and set(cut) == {2}, rocking
    assert all(c is None for c, t in zip(rocking["cycle"], rocking["truncated"], strict=True) if not t)
    turning = unseen.play(Rocking((0,)), env, [0], progress=False, label="turning")  # 10 deg, 30 times
    assert turning["truncated"] == [True] and turning["cycle"] == [None]  # 36 turns make a full circle

    rows = {"robot": np.zeros((5, 3)), "object": np.ones((5, 2)), "mode": np.zeros(5, dtype=np.int64)}
    rows["robot"][1::2, 0] = 10.0
    rows["robot"][-1, 0] += 3e-14  # float rounding around the loop
    assert unseen.cycle_period(rows) == 2
    rows["robot"][-1, 0] += 0.01  # a drift of 0.01 mm a loop: no loop
    assert unseen.cycle_period(rows) is None


def test_the_unseen_check_tells_starts_with_the_object_near_a_wall() -> None:
    """Near a wall is a centre closer to one than the contact distance (40 mm): from the wall's
    side no robot pose can touch it. ``play`` marks the starts by it, and each failure by where
    the object is at its last step."""
    from pushenv.params import PhysicsParams
    from scripts import unseen

    params = PhysicsParams()  # 250 mm workspace, 40 mm contact distance
    assert unseen.wall_clearance((30.0, 120.0), params) == 30.0
    assert unseen.wall_clearance((120.0, 215.0), params) == 35.0
    assert unseen.wall_clearance((-2.0, 120.0), params) == -2.0
    assert unseen.near_wall((39.9, 120.0), params) and unseen.near_wall((120.0, 211.0), params)
    assert not unseen.near_wall((40.0, 120.0), params) and not unseen.near_wall((125.0, 125.0), params)

    class Forward:
        def predict(self, obs, state=None, episode_start=None, deterministic=False):  # type: ignore[no-untyped-def]
            return np.asarray(6), state

    class Shove(gym.Wrapper):  # type: ignore[type-arg]
        """Odd seeds start with the object just ahead of a robot that faces the wall at x = 250 mm:
        driving on pushes the object out (it leaves first); it starts 39, 40 or 41 mm from that wall."""

        def reset(self, *, seed=None, options=None):  # type: ignore[no-untyped-def]
            if seed is not None and seed % 2:
                y = 60.0 + seed % 100
                options = {"robot": (150.0, y, 0.0), "object": (211.0 - seed % 3, y), "goal": (60.0, 200.0)}
            return self.env.reset(seed=seed, options=options)

    env = Shove(gym.make(demos.ENV_ID, scenario="random"))
    seeds = list(range(30_000, 30_060))
    outcome = unseen.play(Forward(), env, seeds, progress=False, label="forward")
    ends = []
    for seed in seeds:  # the same episodes again, to read each one's first and last info
        _, first = env.reset(seed=seed)
        term = trunc = False
        while not (term or trunc):
            _, _, term, trunc, info = env.step(6)
        ends.append((first["object"], info["object"], term and not info["is_success"]))
    assert outcome["near_wall"] == [unseen.near_wall(start, params) for start, _, _ in ends]
    assert outcome["near_wall_at_failure"] == [failed and unseen.near_wall(end, params) for _, end, failed in ends]
    assert outcome["failures"][1::2] == ["object in push"] * 30  # the shoved object leaves first
    assert all(outcome["near_wall_at_failure"][1::2])
    assert outcome["near_wall"][1::2].count(True) == 10  # the object at x = 211 mm (39 mm from the wall), not 210, 209
    assert outcome["failures"][::2].count("robot in approach") >= 20  # a robot driving off mostly misses the object


def test_the_unseen_check_draws_where_the_misses_ended(tmp_path: Path) -> None:
    """``--figure`` writes a PNG of where each policy's misses ended, ``--json`` each episode's last
    object position [mm]."""
    from pushenv.io import load_json
    from scripts import unseen

    figure, record = tmp_path / "misses.png", tmp_path / "unseen.json"
    argv = ["straight", "--scenario", "random", "--episodes", "6", "--no-progress"]
    assert unseen.main([*argv, "--figure", str(figure), "--json", str(record)]) == 0
    assert figure.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    run = load_json(record)["runs"]["straight"]
    assert run["mean_steps_of_successes"] is None  # straight ahead never succeeds here: no NaN in the JSON
    env = gym.make(demos.ENV_ID, scenario="random")
    seeds = range(unseen.FIRST_UNSEEN, unseen.FIRST_UNSEEN + 6)
    for seed, end in zip(seeds, run["episodes"]["last_object"], strict=True):
        env.reset(seed=seed)
        term = trunc = False
        while not (term or trunc):
            _, _, term, trunc, info = env.step(6)
        assert end == list(info["object"])


def test_more_bad_input_is_refused_before_any_episode(root: Path, tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    """A root that is a file, an id without a version, seeds past HDF5's int64: refused by name."""
    base = ["--policy", "straight", "--scenario", "random", "--episodes", "2", "--no-progress"]
    a_file = tmp_path / "a-file"
    a_file.write_text("x")
    with pytest.raises(SystemExit) as exit_:
        demos.main([*base, "--root", str(a_file)])
    assert exit_.value.code == 2 and "--root" in capsys.readouterr().err
    assert demos.main([*base, "--dataset-id", "pushenv/random/straight"]) == 2
    assert "--dataset-id 'pushenv/random/straight'" in capsys.readouterr().err
    assert demos.main([*base, "--first-seed", str(2**63 - 1)]) == 2
    assert "--first-seed" in capsys.readouterr().err
    assert minari.list_local_datasets() == {}


class _FloatAction:
    """Returns a float action: a policy with a continuous head, not one of the 20 motions."""

    def predict(self, obs, state=None, episode_start=None, deterministic=False):  # type: ignore[no-untyped-def]
        return np.asarray(6.7), state


def test_a_float_action_is_refused_not_truncated() -> None:
    from scripts import unseen

    env = gym.make(demos.ENV_ID, scenario="random")
    with pytest.raises(ValueError, match="returned array\\(6.7\\)"):
        demos.run_episode(env, _FloatAction(), 0)
    with pytest.raises(ValueError, match="policy 'float' returned"):
        unseen.play(_FloatAction(), env, [0], progress=False, label="float")


def test_the_unseen_rates_add_up_exactly() -> None:
    """Success, step-limit cut and failure are counted, not derived: no -0.0 % failure rate."""
    from scripts import unseen

    outcome = {"success": [True, True, False, False], "truncated": [False, False, True, False], "steps": [3, 5, 9, 2],
               "failures": [None, None, None, "robot in approach"]}  # fmt: skip
    rates = unseen.summary(outcome)
    assert rates == {"success_rate": 0.5, "step_limit_rate": 0.25, "failure_rate": 0.25, "mean_steps_of_successes": 4.0}
    all_won = {"success": [True] * 3, "truncated": [False] * 3, "steps": [1, 2, 3], "failures": [None] * 3}
    everything = unseen.summary(all_won)
    assert str(everything["failure_rate"]) == "0.0"


@pytest.mark.parametrize(
    ("label", "expected"),
    [
        ("ppo@3", "pushenv/random/ppo_3-v0"),
        ("repush-best", "pushenv/random/repush-best-v0"),
        ("/tmp/a.b/run/my_ppo.zip", "pushenv/random/my_ppo-v0"),
        ("my_agents:make(hidden=4, weights=my_net.pt)", "pushenv/random/my_agents-make-hidden-4-weights-my_net_pt-v0"),
    ],
)
def test_a_default_dataset_id_reads_as_the_policy_and_minari_takes_it(label: str, expected: str) -> None:
    """A model file by its stem, not its whole path; a factory by module, attribute and keywords."""
    assert demos.default_dataset_id(label, "random") == expected
    assert demos.valid_dataset_id(expected) == expected
