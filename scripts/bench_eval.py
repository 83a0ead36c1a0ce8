"""The evaluator's speed, lockstep against one episode at a time, and the check that nothing moved.

    python -m scripts.bench_eval                               # episodes/s, lockstep vs one at a time
    python -m scripts.bench_eval --policies repush-best ppo@0 --episodes 200
    python -m scripts.bench_eval --check                       # every default policy vs a plain Gymnasium loop

Speed: ``run_episodes`` on the first ``--episodes`` episodes of ``--protocol`` in this process,
in lockstep (chunks of ``runner.CHUNK`` episodes, each one batch) and one episode at a time
(``lockstep=False``: ``gym.make``'s env, the policy on one observation per step), the same
policy objects, best of ``--repeats`` interleaved runs; the ratio is measured in this one run.

``--check``: for every default policy of the comparison (the agents' every shipped seed), the
lockstep runner's per-episode records (success, failure, truncation, steps, re-pushes, return,
bound) on the first ``--check-episodes`` episodes of ``random`` and ``noisy`` against a plain
Gymnasium loop written here (``gym.make``, ``reset(seed=...)``, ``predict`` on the single
observation until the episode ends). Exit code 1 if any episode differs.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np

import pushenv
from pushenv.evaluation.policies import RegistryBuilder, parse_policy
from pushenv.evaluation.protocols import Episode, get_protocol, protocol_names
from pushenv.evaluation.runner import CHUNK, get_policy, one_thread_per_worker, run_episodes

from .cli import positive_int
from .policies import default_policies, expand_agents

CHECK_PROTOCOLS = ("random", "noisy")


def episodes_per_second(policy: Any, label: str, protocol: Any, n: int, lockstep: bool) -> float:
    """Episodes/s of ``run_episodes`` on the protocol's first ``n`` episodes."""
    episodes = list(enumerate(protocol.episodes))[:n]
    start = time.perf_counter()
    for k in range(0, len(episodes), CHUNK):
        run_episodes(policy, label, protocol.scenario, episodes[k : k + CHUNK], noise=protocol.noise, lockstep=lockstep)
    return len(episodes) / (time.perf_counter() - start)


def bench_rows(
    policies: Sequence[str], protocol_name: str, episodes: int, repeats: int
) -> list[tuple[str, float, float]]:
    """(policy label, lockstep episodes/s, one-at-a-time episodes/s) per policy, best of ``repeats``."""
    one_thread_per_worker()
    protocol = get_protocol(protocol_name)
    build = RegistryBuilder(progress=False)
    rows = []
    for text in policies:
        spec = parse_policy(text)
        policy = get_policy(spec, protocol.scenario, protocol.noise, build)
        run_episodes(policy, spec.label, protocol.scenario, [(0, protocol.episodes[0])], noise=protocol.noise)  # warm
        best = [0.0, 0.0]
        for _ in range(repeats):
            for k, lockstep in enumerate((True, False)):
                best[k] = max(best[k], episodes_per_second(policy, spec.label, protocol, episodes, lockstep))
        rows.append((spec.label, best[0], best[1]))
    return rows


def plain_loop(policy: Any, scenario: str, episode: Episode, noise: Any) -> dict[str, Any]:
    """One episode as a user would run it: ``gym.make``, ``reset(seed, options)``, ``predict`` on
    each (10,) observation until it ends; the runner's record fields."""
    kwargs = (
        {}
        if noise is None
        else {"wheel_slip_std": noise.wheel_slip_std, "push_deflection_std": noise.push_deflection_std}
    )
    env = gym.make(pushenv.ENV_ID, scenario=scenario, **kwargs)
    obs, info = env.reset(seed=episode.seed, options=dict(episode.options) if episode.options else None)
    half = 0.5 * env.unwrapped.params.goal_size  # type: ignore[attr-defined]
    dx = max(abs(info["object"][0] - info["goal"][0]) - half, 0.0)
    dy = max(abs(info["object"][1] - info["goal"][1]) - half, 0.0)
    bound = math.ceil(math.hypot(dx, dy) / pushenv.motions.STEP_LENGTH - 1e-9)
    state, start, total, steps = None, True, 0.0, 0
    terminated = truncated = False
    while not (terminated or truncated):
        action, state = policy.predict(obs, state=state, episode_start=np.array([start]), deterministic=True)
        obs, reward, terminated, truncated, info = env.step(int(np.asarray(action).reshape(())))
        start, total, steps = False, total + float(reward), steps + 1
    success = bool(info["is_success"])
    return {
        "success": success,
        "failure": bool(terminated) and not success,
        "truncated": bool(truncated) and not terminated,
        "steps": steps,
        "n_repush": int(info["n_repush"]),
        "episode_return": total,
        "bound": bound,
    }


def check(n: int) -> int:
    """The number of episodes on which the lockstep runner and the plain loop differ (printed)."""
    one_thread_per_worker()
    build = RegistryBuilder(progress=False)
    differing = 0
    for name in CHECK_PROTOCOLS:
        protocol = get_protocol(name, n)
        specs, _ = expand_agents(default_policies((protocol.scenario,))[0], protocol.scenario)
        episodes = list(enumerate(protocol.episodes))
        for spec in specs:
            policy = get_policy(spec, protocol.scenario, protocol.noise, build)
            start = time.perf_counter()
            results = run_episodes(policy, spec.label, protocol.scenario, episodes, noise=protocol.noise)
            lockstep_s = time.perf_counter() - start
            start = time.perf_counter()
            plain = [plain_loop(policy, protocol.scenario, e, protocol.noise) for e in protocol.episodes]
            plain_s = time.perf_counter() - start
            bad = [r.index for r, p in zip(results, plain) if {k: getattr(r, k) for k in p} != p]
            differing += len(bad)
            verdict = "equal" if not bad else f"DIFFER at episodes {bad}"
            times = f"lockstep {lockstep_s:.2f} s, plain loop {plain_s:.2f} s"
            print(f"{name:6s} {spec.label:16s} {n} episodes: {verdict} ({times})")
    return differing


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--policies", nargs="+", default=["repush-best", "approach-push"], metavar="NAME")
    parser.add_argument("--protocol", default="random", choices=protocol_names())
    parser.add_argument("--episodes", type=positive_int, default=250, help="episodes per measurement")
    parser.add_argument("--repeats", type=positive_int, default=2, help="interleaved repeats; the best is kept")
    parser.add_argument("--check", action="store_true", help="lockstep against a plain Gymnasium loop, every policy")
    parser.add_argument("--check-episodes", type=positive_int, default=40, metavar="N")
    args = parser.parse_args(argv)
    if args.check:
        differing = check(args.check_episodes)
        print(f"{differing} episode(s) differ")
        return 1 if differing else 0
    print(f"{args.protocol}, first {args.episodes} episodes: episodes/s lockstep, one at a time, ratio")
    for label, together, alone in bench_rows(args.policies, args.protocol, args.episodes, args.repeats):
        print(f"  {label:16s} {together:10,.1f} {alone:10,.1f} {together / alone:8.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
