"""Success rates of the agents on the paper protocol and on seeded random/noisy episodes.

``python -m agents.report`` prints the table of docs/agents.md: each agent (shipped name or model
path) through ``load_agent``'s raw-observation predictor on the raw env, deterministic actions.

- ``paper``: the 21 episodes of Table 2, ``reset(seed=i, options=paper_start(radians(i - 10)))``;
- ``random`` and ``noisy``: ``reset(seed=s)`` for s = 10_000.. and 20_000.. (the first episodes
  of the evaluation protocols in pushenv/evaluation/protocols.py; no training env uses them).

Success is counted with its Wilson 95 % interval; steps are averaged over successful episodes.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
from tqdm import tqdm

import pushenv
from pushenv.io import atomic_write_json

SEED_BASE = {"random": 10_000, "noisy": 20_000}


@dataclass(frozen=True)
class Outcome:
    agent: str
    protocol: str
    episodes: int
    successes: int
    failures: int  # left the workspace
    mean_success_steps: float  # NaN when nothing succeeded

    @property
    def wilson(self) -> tuple[float, float]:
        return wilson_interval(self.successes, self.episodes)


def wilson_interval(successes: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion (95 % by default)."""
    if n <= 0:
        raise ValueError(f"n must be positive, got {n}")
    p = successes / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)


def episodes(protocol: str, n: int) -> list[tuple[int, dict[str, Any] | None]]:
    """(seed, reset options) of ``protocol``'s episodes."""
    if protocol == "paper":
        return [(i, pushenv.paper_start(math.radians(d))) for i, d in enumerate(range(-10, 11))]
    if protocol in SEED_BASE:
        return [(SEED_BASE[protocol] + i, None) for i in range(n)]
    raise ValueError(f"unknown protocol {protocol!r}; choose paper, random or noisy")


def run(agent: str, protocol: str, n: int = 200) -> Outcome:
    """Run ``agent`` (as ``load_agent`` takes it) on ``protocol``; deterministic actions."""
    from agents import load_agent

    policy = load_agent(agent, scenario=protocol)
    env = gym.make(pushenv.ENV_ID, scenario=protocol)
    successes = failures = 0
    success_steps = []
    for seed, options in tqdm(episodes(protocol, n), desc=f"{agent} on {protocol}", leave=False):
        obs, info = env.reset(seed=seed, options=options)
        steps, done = 0, False
        while not done:
            action, _ = policy.predict(obs, deterministic=True)
            obs, _, terminated, truncated, info = env.step(int(action))
            steps += 1
            done = terminated or truncated
        if info["is_success"]:
            successes += 1
            success_steps.append(steps)
        elif terminated:
            failures += 1
    mean_steps = sum(success_steps) / len(success_steps) if success_steps else math.nan
    return Outcome(agent, protocol, len(episodes(protocol, n)), successes, failures, mean_steps)


def markdown(outcomes: Sequence[Outcome]) -> str:
    lines = [
        "| agent | protocol | success | rate [95 % Wilson] | left workspace | mean steps (successes) |",
        "|---|---|---|---|---|---|",
    ]
    for o in outcomes:
        lo, hi = o.wilson
        steps = "-" if math.isnan(o.mean_success_steps) else f"{o.mean_success_steps:.1f}"
        lines.append(
            f"| {o.agent} | {o.protocol} | {o.successes}/{o.episodes} | "
            f"{100 * o.successes / o.episodes:.1f} % [{100 * lo:.1f}, {100 * hi:.1f}] | {o.failures} | {steps} |"
        )
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m agents.report", description=__doc__.split("\n")[0])
    parser.add_argument("--agents", nargs="+", default=["ppo", "dqn"], help="shipped names or model paths")
    parser.add_argument("--protocols", nargs="+", default=["paper", "random", "noisy"])
    parser.add_argument("--episodes", type=int, default=200, help="episodes of random and noisy")
    parser.add_argument("--json", default=None, help="also write the outcomes to this JSON file")
    args = parser.parse_args(argv)
    outcomes = [run(a, p, args.episodes) for a in args.agents for p in args.protocols]
    print(markdown(outcomes))
    if args.json:
        atomic_write_json(
            args.json,
            [
                {**o.__dict__, "mean_success_steps": None if math.isnan(o.mean_success_steps) else o.mean_success_steps}
                for o in outcomes
            ],
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
