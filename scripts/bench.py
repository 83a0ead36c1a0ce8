"""pushenv's speed against its peers, every ratio measured in this one run.

    python -m scripts.bench [--quick] [--scenario random] [--num-envs 256] [--scaling] [--skip-ppo] [--skip-dp]
                            [--skip-eval]

(a) single env steps/s against CartPole-v1, both through ``gym.make`` (``scripts.bench_env``),
    and ``render()`` frames/s in ``rgb_array`` mode against CartPole-v1's;
(b) vector env-steps/s at N = 256: ``gym.make_vec("pushenv/Push-v0")`` (the native
    ``PushVectorEnv``) against CartPole-v1's native vector env and against Gymnasium's
    ``SyncVectorEnv`` of our single env;
(c) SB3 PPO training steps/s (``learn()`` wall time, rollouts and updates) on the native vector env
    through ``pushenv.sb3_vec`` against ``DummyVecEnv`` of single envs: same n_envs, same PPO
    config, ``torch.set_num_threads(1)``;
(d) the DP solve against the scipy.sparse baseline (``scripts.bench_dp.run_benchmark``);
(e) evaluation episodes/s of ``repush-best`` and ``ppo@0`` on ``random`` (250 episodes): the lockstep
    runner against one episode at a time (``scripts.bench_eval``).

Every env measurement steps pre-drawn uniform random actions (the same for the compared envs)
and keeps the best of ``--repeats`` interleaved runs. A table prints each ratio beside its target.
"""

from __future__ import annotations

import argparse
import platform
import subprocess
import time
from collections.abc import Callable
from typing import Any, NamedTuple

import gymnasium as gym
import numpy as np

import pushenv
from pushenv_agents.config import RECIPE_N_ENVS, PPOConfig

from .bench_env import steps_per_second
from .cli import interruptible, positive_int


class Row(NamedTuple):
    measure: str
    ours: str
    baseline: str
    ratio: float | None
    target: float | None


def vector_steps_per_second(env: Any, actions: np.ndarray, seed: int = 0) -> float:
    """Env-steps/s of a Gymnasium vector env (autoreset inside) over ``actions`` (steps, N)."""
    env.reset(seed=seed)
    step = env.step
    start = time.perf_counter()
    for a in actions:
        step(a)
    return actions.size / (time.perf_counter() - start)


def best_of(repeats: int, *measures: Callable[[], float]) -> list[float]:
    """The best value of each measurement over ``repeats`` interleaved runs."""
    best = [0.0] * len(measures)
    for _ in range(repeats):
        for k, measure in enumerate(measures):
            best[k] = max(best[k], measure())
    return best


def bench_single(args: argparse.Namespace) -> list[Row]:
    rng = np.random.default_rng(0)
    ours_actions = [int(a) for a in rng.integers(0, pushenv.N_MOTIONS, args.steps)]
    pole_actions = [int(a) for a in rng.integers(0, 2, args.steps)]
    ours, pole = gym.make(pushenv.ENV_ID, scenario=args.scenario), gym.make("CartPole-v1")
    a, b = best_of(
        args.repeats, lambda: steps_per_second(ours, ours_actions), lambda: steps_per_second(pole, pole_actions)
    )
    return [Row("(a) single env steps/s vs CartPole-v1", f"{a:,.0f}", f"{b:,.0f}", a / b, 1.0)]


def render_fps(args: argparse.Namespace) -> list[Row]:
    """``render()`` frames/s in rgb_array mode against CartPole-v1's, on states of random-action episodes."""

    def measure(env: Any, n_actions: int, frames: int) -> float:
        rng = np.random.default_rng(2)
        env.reset(seed=0)
        spent = 0.0
        for _ in range(frames):
            _, _, terminated, truncated, _ = env.step(int(rng.integers(0, n_actions)))
            if terminated or truncated:
                env.reset()
            start = time.perf_counter()
            env.render()
            spent += time.perf_counter() - start
        return frames / spent

    frames = 500 if args.quick else 3_000
    ours = gym.make(pushenv.ENV_ID, scenario=args.scenario, render_mode="rgb_array")
    pole = gym.make("CartPole-v1", render_mode="rgb_array")
    a, b = best_of(args.repeats, lambda: measure(ours, pushenv.N_MOTIONS, frames), lambda: measure(pole, 2, frames))
    return [Row("(a) rgb_array render() frames/s vs CartPole-v1", f"{a:,.0f}", f"{b:,.0f}", a / b, 1.0)]


def bench_vector(args: argparse.Namespace) -> list[Row]:
    n, steps = args.num_envs, args.vector_steps
    rng = np.random.default_rng(1)
    ours_actions = rng.integers(0, pushenv.N_MOTIONS, (steps, n))
    pole_actions = rng.integers(0, 2, (steps, n))
    ours = gym.make_vec(pushenv.ENV_ID, num_envs=n, vectorization_mode="vector_entry_point", scenario=args.scenario)
    pole = gym.make_vec("CartPole-v1", num_envs=n, vectorization_mode="vector_entry_point")
    sync = gym.make_vec(pushenv.ENV_ID, num_envs=n, vectorization_mode="sync", scenario=args.scenario)
    sync_actions = ours_actions[: max(steps // 10, 20)]  # ~20x slower: fewer steps for the same time
    a, b, c = best_of(
        args.repeats,
        lambda: vector_steps_per_second(ours, ours_actions),
        lambda: vector_steps_per_second(pole, pole_actions),
        lambda: vector_steps_per_second(sync, sync_actions),
    )
    return [
        Row(f"(b) vector env-steps/s, N={n}, vs CartPole native", f"{a:,.0f}", f"{b:,.0f}", a / b, 1.0),
        Row(f"(b) vector env-steps/s, N={n}, vs SyncVectorEnv", f"{a:,.0f}", f"{c:,.0f}", a / c, 20.0),
    ]


class PPOSetting(NamedTuple):
    """One PPO configuration, run identically on both vector envs."""

    label: str
    n_envs: int
    n_steps: int
    batch_size: int
    n_epochs: int


PPO_SETTINGS = (
    # The agents' training recipe (agents/config.py: 64 envs x 32 steps, minibatch 512, 10 epochs).
    PPOSetting("agents' config", RECIPE_N_ENVS["ppo"], PPOConfig.n_steps, PPOConfig.batch_size, PPOConfig.n_epochs),
    # Many envs, as a vector env is used for: the N of (b), 16 steps each, 4 epochs.
    PPOSetting("many envs", 256, 16, 1024, 4),
)


def print_scaling(args: argparse.Namespace) -> None:
    """Native vector env against SyncVectorEnv of our single env over N (where the native one pays)."""
    print(f"\nvector env-steps/s by N ({args.scenario}): native PushVectorEnv, SyncVectorEnv, ratio")
    for n in (1, 4, 8, 16, 64, 256):
        actions = np.random.default_rng(1).integers(0, pushenv.N_MOTIONS, (max(50, 20 * args.vector_steps // n), n))
        ours = gym.make_vec(pushenv.ENV_ID, num_envs=n, vectorization_mode="vector_entry_point", scenario=args.scenario)
        sync = gym.make_vec(pushenv.ENV_ID, num_envs=n, vectorization_mode="sync", scenario=args.scenario)
        fewer = actions[: max(20, len(actions) // 5)]  # Sync is slower: fewer steps, similar time
        a, b = best_of(
            args.repeats,
            lambda env=ours, acts=actions: vector_steps_per_second(env, acts),  # type: ignore[misc]
            lambda env=sync, acts=fewer: vector_steps_per_second(env, acts),  # type: ignore[misc]
        )
        print(f"  N={n:<4d} {a:12,.0f} {b:12,.0f} {a / b:8.2f}")
    from pushenv.sb3_vec import PushSB3VecEnv

    n = args.num_envs
    actions = np.random.default_rng(1).integers(0, pushenv.N_MOTIONS, (args.vector_steps, n))
    lean, full = PushSB3VecEnv(n, scenario=args.scenario), PushSB3VecEnv(n, full_infos=True, scenario=args.scenario)
    a, b = best_of(
        args.repeats, lambda: sb3_steps_per_second(lean, actions), lambda: sb3_steps_per_second(full, actions)
    )
    print(f"SB3 adapter env-steps/s at N={n}: {a:,.0f} (default), {b:,.0f} (full_infos=True)")


def sb3_steps_per_second(env: Any, actions: np.ndarray) -> float:
    """Env-steps/s of an SB3 VecEnv over ``actions`` (steps, N)."""
    env.seed(0)
    env.reset()
    start = time.perf_counter()
    for a in actions:
        env.step(a)
    return actions.size / (time.perf_counter() - start)


def bench_ppo(args: argparse.Namespace) -> list[Row]:
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.logger import Logger

    from pushenv.sb3_vec import make_sb3_vec_env

    torch.set_num_threads(1)
    kwargs = {"scenario": args.scenario}
    rows = []
    for setting in PPO_SETTINGS:
        n = setting.n_envs
        total = args.ppo_rollouts * n * setting.n_steps

        def train(make_env: Callable[[], Any], setting: PPOSetting = setting, total: int = total) -> float:
            env = make_env()
            model = PPO(
                "MlpPolicy",
                env,
                n_steps=setting.n_steps,
                batch_size=setting.batch_size,
                n_epochs=setting.n_epochs,
                seed=0,
                device="cpu",
            )
            model.set_logger(Logger(folder=None, output_formats=[]))  # else SB3 makes an empty temp folder per call
            start = time.perf_counter()
            model.learn(total_timesteps=total)
            rate = model.num_timesteps / (time.perf_counter() - start)
            env.close()
            return rate

        def ours(n: int = n) -> Any:
            return make_sb3_vec_env(n, seed=0, **kwargs)

        def dummy(n: int = n) -> Any:
            return make_vec_env(pushenv.ENV_ID, n_envs=n, seed=0, env_kwargs=kwargs)

        a, b = best_of(args.ppo_repeats, lambda: train(ours), lambda: train(dummy))
        label = f"(c) PPO steps/s, {setting.label} ({n} envs), vs DummyVecEnv"
        rows.append(Row(label, f"{a:,.0f}", f"{b:,.0f}", a / b, 1.5))
    return rows


EVAL_POLICIES = ("repush-best", "ppo@0")  # the best planner and an agent (its first training seed)


def bench_evaluation(args: argparse.Namespace) -> list[Row]:
    """(e) Evaluation episodes/s on ``random``: the lockstep runner against one episode at a time
    (``scripts.bench_eval``), the same policy, in this process."""
    from .bench_eval import bench_rows
    from .policies import agents_installed

    policies = [p for p in EVAL_POLICIES if "@" not in p or agents_installed()]
    episodes = 50 if args.quick else 250
    rows = []
    for label, together, alone in bench_rows(policies, "random", episodes, args.ppo_repeats):
        rows.append(Row(f"(e) evaluation episodes/s, {label}, lockstep vs one at a time", f"{together:,.1f}",
                        f"{alone:,.1f}", together / alone, None))  # fmt: skip
    return rows


def bench_dp(args: argparse.Namespace) -> list[Row]:
    """(d) Value iteration on Table 1's push MDP against the scipy.sparse baseline, per scheme."""
    from .bench_dp import run_benchmark  # scipy (the dev extra) and the planners' full MDP builds

    result = run_benchmark(total=False)
    return [
        Row(
            f"(d) DP solve, {r['scheme']} successors, vs scipy.sparse",
            f"{r['solve_s']:.2f} s",
            f"{r['baseline_solve_s']:.2f} s",
            r["speedup"],
            None,
        )
        for r in result["schemes"]
    ]


def machine() -> str:
    try:
        lscpu = subprocess.run(["lscpu"], capture_output=True, text=True, check=False).stdout
        model = next((line.split(":", 1)[1].strip() for line in lscpu.splitlines() if "Model name" in line), "?")
    except OSError:
        model = platform.processor() or "?"
    import os

    return f"{os.cpu_count()} CPUs, {model}, Python {platform.python_version()}, numpy {np.__version__}"


def print_table(rows: list[Row]) -> None:
    width = max(len(r.measure) for r in rows)
    print(f"\n{'measure':<{width}}  {'ours':>12}  {'baseline':>12}  {'ratio':>7}  {'target':>8}  met")
    for r in rows:
        ratio = "n/a" if r.ratio is None else f"{r.ratio:.2f}"
        target = "-" if r.target is None else f">= {r.target:g}"
        met = "-" if r.ratio is None or r.target is None else ("yes" if r.ratio >= r.target else "NO")
        print(f"{r.measure:<{width}}  {r.ours:>12}  {r.baseline:>12}  {ratio:>7}  {target:>8}  {met}")


@interruptible("nothing written (the figures are printed at the end)")
def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="short runs (about a minute), noisier ratios")
    parser.add_argument("--scenario", default="random", choices=sorted(pushenv.SCENARIOS))
    parser.add_argument("--num-envs", type=positive_int, default=256, help="N of the vector benchmarks")
    parser.add_argument("--repeats", type=positive_int, default=3, help="interleaved repeats; the best is kept")
    parser.add_argument("--scaling", action="store_true", help="also print native vs Sync over N = 1 ... 256")
    parser.add_argument("--skip-ppo", action="store_true")
    parser.add_argument("--skip-dp", action="store_true")
    parser.add_argument("--skip-eval", action="store_true", help="no evaluation rows (e)")
    args = parser.parse_args(argv)
    args.steps = 20_000 if args.quick else 100_000
    args.vector_steps = 200 if args.quick else 1_000
    args.ppo_rollouts = 1 if args.quick else 4  # PPO updates per run (n_envs x n_steps steps each)
    args.ppo_repeats = 1 if args.quick else 2
    print(f"machine: {machine()}; scenario {args.scenario!r}")
    rows = bench_single(args) + render_fps(args) + bench_vector(args)
    if not args.skip_eval:
        rows += bench_evaluation(args)
    if not args.skip_ppo:
        rows += bench_ppo(args)
    if not args.skip_dp:
        rows += bench_dp(args)
    print_table(rows)
    if args.scaling:
        print_scaling(args)


if __name__ == "__main__":
    raise SystemExit(main())
