"""Record one policy on one protocol episode into an animated GIF, drawn by the env's renderer.

    python -m scripts.record --policy repush-best --protocol noisy --episode 3 --out episode.gif
    python -m scripts.record --policy straight --protocol paper --episode 10 --out s.gif --scale 0.5 --every 2

The episode is the one the comparison runs: the same env (the protocol's scenario and noise),
the same ``reset(seed, options)``, the same batched ``predict(..., deterministic=True)``. Every
option is checked before any work; a bad one is an argparse error naming the flag (exit 2).
The GIF merges identical consecutive frames (a robot at rest) into one longer frame.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import pushenv
from pushenv.evaluation.policies import PolicyRequest, parse_policy
from pushenv.evaluation.protocols import Protocol, get_protocol, protocol_names
from pushenv.io import atomic_path
from pushenv.render import BACKGROUND, GOAL, HEADING, MODE_COLOURS, OBJECT, OUTSIDE

from .cli import interruptible, output_file
from .launch import working_folder_first
from .policies import build_policy, check_policy_names

DEFAULT_FPS = 10.0  # the env's metadata["render_fps"]
FPS_RANGE = (0.01, 100.0)  # [frames/s]: a GIF stores a frame's duration in 1/100 s, as a 16-bit count
PALETTE = (BACKGROUND, OUTSIDE, GOAL, OBJECT, HEADING, *MODE_COLOURS.values())  # every colour the renderer uses


@dataclass
class Recording:
    """The frames of one episode and how it ended."""

    frames: list[np.ndarray]  # uint8 (H, W, 3), the kept ones
    steps: int  # env steps taken
    success: bool
    n_repush: int
    seed: int


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="pushenv-record",
        description="Record a policy on one protocol episode into an animated GIF.",
        epilog=f"Protocols: {', '.join(protocol_names())}. "
        "A policy is a name, optionally with keyword arguments: name:key=value,key=value.",
    )
    parser.add_argument("--policy", required=True, help="policy name (as in pushenv-compare) or agent model path")
    parser.add_argument("--protocol", required=True, help="evaluation protocol, e.g. paper, random, noisy")
    parser.add_argument(
        "--episode", type=int, required=True, metavar="K", help="episode index in the protocol (0-based)"
    )
    parser.add_argument("--out", type=Path, required=True, help="GIF file to write (atomically)")
    parser.add_argument("--fps", type=float, default=DEFAULT_FPS, help="GIF frames per second (default: %(default)g)")
    parser.add_argument("--max-steps", type=int, default=None, help="stop after this many steps (default: episode end)")
    parser.add_argument("--every", type=int, default=1, metavar="N", help="keep every N-th frame (and the last)")
    parser.add_argument("--scale", type=float, default=1.0, help="resize factor of the frames (default: 1)")
    return parser


def check_args(parser: argparse.ArgumentParser, args: argparse.Namespace) -> tuple[PolicyRequest, Protocol]:
    """The policy spec and protocol; ``parser.error`` (exit 2) names the first bad flag."""
    try:
        protocol = get_protocol(args.protocol)
    except ValueError as exc:
        parser.error(f"argument --protocol: {exc}")
    try:
        spec = parse_policy(args.policy)
        check_policy_names([spec.name], (protocol.scenario,))
    except ValueError as exc:
        parser.error(f"argument --policy: {exc}")
    if not 0 <= args.episode < len(protocol):
        parser.error(
            f"argument --episode: {args.episode} is out of range; {args.protocol!r} has episodes 0..{len(protocol) - 1}"
        )
    if not (math.isfinite(args.fps) and FPS_RANGE[0] <= args.fps <= FPS_RANGE[1]):
        parser.error(f"argument --fps: must be in [{FPS_RANGE[0]:g}, {FPS_RANGE[1]:g}] frames/s, got {args.fps}")
    if args.max_steps is not None and args.max_steps < 1:
        parser.error(f"argument --max-steps: must be >= 1, got {args.max_steps}")
    if args.every < 1:
        parser.error(f"argument --every: must be >= 1, got {args.every}")
    if not (math.isfinite(args.scale) and 0.05 <= args.scale <= 4):
        parser.error(f"argument --scale: must be in [0.05, 4], got {args.scale}")
    problem = out_problem(args.out)
    if problem:
        parser.error(f"argument --out: {problem}")
    return spec, protocol


def out_problem(out: Path) -> str | None:
    """Why ``out`` cannot be written as a GIF, or None."""
    if out.suffix.lower() != ".gif":
        return f"{out} must end in .gif"
    try:
        output_file(str(out))  # a probe file written (and removed) where the GIF will go: /proc, read-only, ...
    except argparse.ArgumentTypeError as exc:
        return str(exc)
    return None


def record(policy: Any, protocol: Protocol, index: int, max_steps: int | None = None, every: int = 1) -> Recording:
    """Run episode ``index`` of ``protocol`` with ``policy``, keeping every ``every``-th frame and the last."""
    episode = protocol.episodes[index]
    noise_kwargs = {} if protocol.noise is None else asdict(protocol.noise)  # as the comparison's runner
    env = gym.make(pushenv.ENV_ID, scenario=protocol.scenario, render_mode="rgb_array", **noise_kwargs)
    obs, info = env.reset(seed=episode.seed, options=dict(episode.options) if episode.options else None)
    frames = [np.asarray(env.render())]
    state: Any = None
    episode_start = np.ones(1, dtype=bool)
    steps, done = 0, False
    while not done and (max_steps is None or steps < max_steps):
        actions, state = policy.predict(obs[None, :], state=state, episode_start=episode_start, deterministic=True)
        episode_start[:] = False
        obs, _, terminated, truncated, info = env.step(int(np.asarray(actions).reshape(-1)[0]))
        steps += 1
        done = bool(terminated or truncated)
        if steps % every == 0 or done or steps == max_steps:
            frames.append(np.asarray(env.render()))
    env.close()
    return Recording(frames, steps, bool(info["is_success"]), int(info["n_repush"]), episode.seed)


def write_gif(frames: list[np.ndarray], out: Path, fps: float = DEFAULT_FPS, scale: float = 1.0) -> tuple[int, int]:
    """Write ``frames`` to ``out`` as a looping GIF at ``fps`` frames/s; return its (width, height) [px]."""
    from PIL import Image

    palette = Image.new("P", (1, 1))
    palette.putpalette([c for colour in PALETTE for c in colour])
    height, width = frames[0].shape[:2]
    size = (max(1, round(width * scale)), max(1, round(height * scale)))
    images = []
    for frame in frames:
        image = Image.fromarray(frame)
        if size != (width, height):
            image = image.resize(size, Image.Resampling.NEAREST)  # no blended colours: the palette stays exact
        images.append(image.quantize(palette=palette, dither=Image.Dither.NONE))
    with atomic_path(out) as tmp:
        images[0].save(
            tmp, format="GIF", save_all=True, append_images=images[1:], duration=1000.0 / fps, loop=0, optimize=False
        )
    return size


@interruptible("no GIF written (it is written whole at the end)")
def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    working_folder_first()  # a module:attr policy may live in the working folder, as for the other commands
    spec, protocol = check_args(parser, args)
    try:
        policy = build_policy(spec, protocol.scenario, protocol.noise)
    except ValueError as exc:  # bad keyword arguments, a corrupt model
        parser.error(f"argument --policy: {exc}")
    rec = record(policy, protocol, args.episode, args.max_steps, args.every)
    width, height = write_gif(rec.frames, args.out, args.fps, args.scale)
    outcome = "success" if rec.success else "no success"
    print(
        f"wrote {args.out}: {len(rec.frames)} frames {width}x{height}, {args.out.stat().st_size / 1e3:,.0f} kB; "
        f"{spec.label} on {protocol.name} episode {args.episode} (seed {rec.seed}): "
        f"{outcome} after {rec.steps} steps, {rec.n_repush} re-push(es)"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
