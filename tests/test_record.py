"""``python -m scripts.record``: one protocol episode of a policy into a GIF, options checked first."""

import pytest
from PIL import Image, ImageSequence

from pushenv.evaluation.policies import PolicyRequest
from pushenv.evaluation.protocols import get_protocol
from pushenv.evaluation.runner import run_episodes
from scripts import record as rec
from scripts.policies import build_policy


def gif_facts(path):
    """(frames, (width, height), total duration [ms]) of a GIF file."""
    with Image.open(path) as im:
        durations = [frame.info["duration"] for frame in ImageSequence.Iterator(im)]
        return len(durations), im.size, sum(durations)


def test_records_the_episode_frame_by_frame(tmp_path, capsys):
    out = tmp_path / "deep" / "straight.gif"
    args = ["--policy", "straight", "--protocol", "paper-small", "--episode", "2", "--out", str(out)]
    assert rec.main(args) == 0
    printed = capsys.readouterr().out
    assert "success after 13 steps" in printed and "14 frames 540x540" in printed  # phi_0 = 0: dead ahead
    assert gif_facts(out) == (14, (540, 540), 1400)  # the start and every step, at 10 frames/s
    assert sorted(p.name for p in out.parent.iterdir()) == ["straight.gif"]  # no temporary left


def test_every_scale_fps_and_max_steps(tmp_path):
    out = tmp_path / "small.gif"
    base = ["--policy", "straight", "--protocol", "paper-small", "--episode", "2", "--out", str(out)]
    assert rec.main(base + ["--every", "5", "--scale", "0.5", "--fps", "4"]) == 0
    assert gif_facts(out) == (4, (270, 270), 1000)  # frames of steps 0, 5, 10 and the last (13), 250 ms each
    assert rec.main(base + ["--max-steps", "3"]) == 0
    assert gif_facts(out)[0] == 4


def same_as_the_comparison(spec, protocol, index):
    """The recording of episode ``index`` and the runner's result for it, with the same policy."""
    policy = build_policy(spec, protocol.scenario, protocol.noise)
    (expected,) = run_episodes(
        policy, spec.label, protocol.scenario, [(index, protocol.episodes[index])], noise=protocol.noise
    )
    recording = rec.record(build_policy(spec, protocol.scenario, protocol.noise), protocol, index)
    assert (recording.steps, recording.success, recording.n_repush) == (
        expected.steps,
        expected.success,
        expected.n_repush,
    )
    assert len(recording.frames) == expected.steps + 1
    return recording


def test_a_planner_episode_is_the_comparisons(coarse_planners, tmp_path):
    spec = PolicyRequest("approach-push", tuple(coarse_planners.items()))
    recording = same_as_the_comparison(spec, get_protocol("paper-small"), 1)
    out = tmp_path / "planner.gif"
    assert rec.write_gif(recording.frames, out, fps=20) == (540, 540)
    n, size, total = gif_facts(out)  # identical consecutive frames merge, their time adds up
    assert size == (540, 540) and 1 < n <= len(recording.frames) and total == 50 * len(recording.frames)
    slowest = tmp_path / "slowest.gif"
    rec.write_gif(recording.frames[:2], slowest, fps=rec.FPS_RANGE[0])  # the slowest --fps: 100 s a frame
    assert gif_facts(slowest)[2] == 2 * 100_000


def test_the_episode_runs_under_the_protocols_noise():
    spec = PolicyRequest("straight")
    harsh = same_as_the_comparison(spec, get_protocol("noisy-4x-small"), 0)
    mild = same_as_the_comparison(spec, get_protocol("noisy-small"), 0)  # the same start at a quarter of the noise
    assert (harsh.frames[0] == mild.frames[0]).all()
    assert not (harsh.frames[-1] == mild.frames[-1]).all()


@pytest.mark.parametrize(
    "change, flag",
    [
        ({"--policy": "nope"}, "--policy"),
        ({"--policy": "fixed-abc"}, "--policy"),
        ({"--protocol": "nope"}, "--protocol"),
        ({"--episode": "5"}, "--episode"),  # paper-small has episodes 0..4
        ({"--episode": "-1"}, "--episode"),
        ({"--out": "{tmp}/file.txt/x.gif"}, "--out"),  # under a regular file
        ({"--out": "{tmp}"}, "--out"),  # a directory
        ({"--out": "{tmp}/x.png"}, "--out"),
        ({"--fps": "0"}, "--fps"),
        ({"--fps": "nan"}, "--fps"),
        ({"--fps": "0.001"}, "--fps"),  # a frame of 1000 s: more than a GIF's 16-bit 1/100 s count
        ({"--max-steps": "0"}, "--max-steps"),
        ({"--every": "0"}, "--every"),
        ({"--scale": "0"}, "--scale"),
    ],
)
def test_bad_options_name_the_flag_before_any_work(change, flag, tmp_path, capsys, monkeypatch):
    (tmp_path / "file.txt").write_text("")
    options = {"--policy": "straight", "--protocol": "paper-small", "--episode": "0", "--out": "{tmp}/ok.gif"}
    options.update(change)
    argv = [x.replace("{tmp}", str(tmp_path)) for kv in options.items() for x in kv]

    def no_work(*args, **kwargs):
        raise AssertionError("a policy was built before the options were checked")

    monkeypatch.setattr(rec, "build_policy", no_work)
    with pytest.raises(SystemExit) as exc:
        rec.main(argv)
    assert exc.value.code == 2
    assert f"argument {flag}" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file.txt"]


def test_a_policy_of_ones_own_in_the_working_folder(tmp_path, monkeypatch):
    """``--policy my_policies:make`` imports from the working folder, as the other commands do."""
    import sys

    (tmp_path / "my_own_policies.py").write_text(
        "from pushenv.policies import StraightPolicy\n\n\ndef make(scenario):\n    return StraightPolicy()\n"
    )
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sys, "path", [p for p in sys.path if p not in ("", str(tmp_path))])
    argv = ["--policy", "my_own_policies:make", "--protocol", "paper-small", "--episode", "0", "--out", "own.gif"]
    assert rec.main([*argv, "--max-steps", "3"]) == 0
    assert (tmp_path / "own.gif").read_bytes()[:6] == b"GIF89a"
