"""Single-env throughput of pushenv against CartPole-v1, measured in the same run.

    python -m scripts.bench_env [--steps 100000] [--repeats 3] [--scenario random]

Both envs are built with ``gym.make`` (so both carry the same wrappers) and stepped with the same
pre-drawn random actions, resetting on episode end; the best of ``--repeats`` interleaved runs
is kept for each, and the ratio pushenv / CartPole is printed. Target: >= 0.5.
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np

import pushenv

from .cli import interruptible, positive_int


def steps_per_second(env: gym.Env, actions: list[int], seed: int = 0) -> float:
    env.reset(seed=seed)
    step, reset = env.step, env.reset
    start = time.perf_counter()
    for a in actions:
        _, _, terminated, truncated, _ = step(a)
        if terminated or truncated:
            reset()
    return len(actions) / (time.perf_counter() - start)


@interruptible("nothing written (the figures are printed at the end)")
def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=positive_int, default=100_000, help="steps per measurement")
    parser.add_argument("--repeats", type=positive_int, default=3, help="interleaved repeats; the best is kept")
    parser.add_argument("--scenario", default="random", choices=sorted(pushenv.SCENARIOS))
    args = parser.parse_args(argv)
    rng = np.random.default_rng(0)
    push_actions = [int(a) for a in rng.integers(0, pushenv.N_MOTIONS, args.steps)]
    pole_actions = [int(a) for a in rng.integers(0, 2, args.steps)]
    ours, pole = gym.make(pushenv.ENV_ID, scenario=args.scenario), gym.make("CartPole-v1")
    best_ours = best_pole = 0.0
    for _ in range(args.repeats):
        best_ours = max(best_ours, steps_per_second(ours, push_actions))
        best_pole = max(best_pole, steps_per_second(pole, pole_actions))
    print(f"pushenv ({args.scenario}) : {best_ours:10.0f} steps/s")
    print(f"CartPole-v1      : {best_pole:10.0f} steps/s")
    print(f"ratio            : {best_ours / best_pole:10.2f}  (target >= 0.5)")


if __name__ == "__main__":
    raise SystemExit(main())
