"""The comparison's wall time against CartPole-v1's, measured in this one run: the ratio itself.

    python -m scripts.bench_compare                       # --protocols random, 3 repeats, median
    python -m scripts.bench_compare --repeats 5 --protocols random noisy
    python -m scripts.bench_compare --compare-args --policies repush-best straight

Each repeat times 200 000 random steps of a plain ``gym.make("CartPole-v1")`` loop (resetting on
episode end) in this process, then runs ``python -m scripts.compare --protocols ... --out
<temporary folder> --no-progress`` as a child process (the wall time from its start to its
exit, as ``/usr/bin/time`` gives it), then CartPole again; the ratio of a repeat is the
comparison's time over CartPole's just before it (the one after shows how the load moved). Prints every repeat with
the load average (``os.getloadavg``) and the median ratio; the target of the comparison on the
``random`` protocol is <= 8 (docs/performance.md). The planners' tables should be cached first
(one comparison run builds them). Self-contained (no project import), so that
``python path/to/bench_compare.py`` also times another checkout's comparison from its folder.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence

CARTPOLE_STEPS = 200_000
TARGET = 8.0  # the comparison on `random` in at most 8 times CartPole's 200 000 steps


def cartpole_seconds(steps: int = CARTPOLE_STEPS) -> float:
    """Wall time [s] of ``steps`` random steps of ``gym.make("CartPole-v1")``, resetting on episode end."""
    import gymnasium as gym
    import numpy as np

    env = gym.make("CartPole-v1")
    env.reset(seed=0)
    actions = np.random.default_rng(0).integers(0, 2, steps).tolist()
    step, reset = env.step, env.reset
    start = time.perf_counter()
    for a in actions:
        _, _, terminated, truncated, _ = step(a)
        if terminated or truncated:
            reset()
    return time.perf_counter() - start


def compare_seconds(protocols: Sequence[str], extra: Sequence[str]) -> float:
    """Wall time [s] of ``python -m scripts.compare`` in a child process (output discarded)."""
    with tempfile.TemporaryDirectory() as out:
        command = [sys.executable, "-m", "scripts.compare", "--protocols", *protocols, "--out", out, "--no-progress"]
        start = time.perf_counter()
        done = subprocess.run([*command, *extra], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, check=False)
        seconds = time.perf_counter() - start
    if done.returncode != 0:
        raise SystemExit(f"{' '.join(command)} failed ({done.returncode}):\n{done.stderr.decode()[-2000:]}")
    return seconds


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--protocols", nargs="+", default=["random"], metavar="NAME")
    parser.add_argument("--repeats", type=int, default=3, help="repeats; the median ratio is reported")
    parser.add_argument("--compare-args", nargs=argparse.REMAINDER, default=[], help="the rest goes to scripts.compare")
    args = parser.parse_args(argv)
    if args.repeats < 1:
        parser.error(f"--repeats must be >= 1, got {args.repeats}")
    ratios = []
    print(f"scripts.compare --protocols {' '.join(args.protocols)} {' '.join(args.compare_args)} in {os.getcwd()}")
    print("repeat  load(1 min)  CartPole 200k before / after [s]  compare [s]  ratio")
    for k in range(args.repeats):
        load = os.getloadavg()[0]
        before = cartpole_seconds()
        wall = compare_seconds(args.protocols, args.compare_args)
        after = cartpole_seconds()
        ratio = wall / before
        ratios.append(ratio)
        print(f"{k + 1:6d}  {load:11.2f}  {before:14.2f} / {after:<14.2f}  {wall:11.1f}  {ratio:5.1f}", flush=True)
    median = statistics.median(ratios)
    met = "yes" if median <= TARGET else "NO"
    print(f"median ratio {median:.1f} (target <= {TARGET:g} on random: {met}); load now {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
