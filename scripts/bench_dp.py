"""Benchmark of the planners' dynamic programming, against a scipy.sparse baseline in the same run.

For each transition scheme ("snap", "interp") it builds the push MDP on Table 1's grid (316,368
states x 20 motions, the paper's absolute frame with the goal at (200, 200) mm), solves it from
scratch with ``pushenv_planners.value_iteration.solve`` and, on the same MDP exported to the (P, R)
convention, with the baseline Jacobi value iteration written on scipy.sparse matrix-vector
products, at the same tolerance. It prints build time, solve time (untraced), sweeps, peak
memory (tracemalloc, in separate traced runs) and the speed ratio, then the total build + solve
time of the approach and push planners for both schemes. When the default solver is the compiled
Gauss-Seidel one (the interpolated scheme), it also times the readable numpy ``"ordered"`` solver
of the same algorithm on the same MDP. ``--rates`` also measures the success
of the planners as policies.

    python -m scripts.bench_dp                 # DP benchmark (a few minutes: the baseline is slow)
    python -m scripts.bench_dp --rates         # plus success rates of approach-push
    python -m scripts.bench_dp --json out.json # also write the numbers (atomically)

``run_benchmark(...) -> dict`` is the same benchmark as a function.
"""

from __future__ import annotations

import argparse
import math
import time
import tracemalloc
from collections.abc import Callable
from typing import Any

import numpy as np

from pushenv import policies
from pushenv_planners.baseline import baseline_value_iteration, to_sparse
from pushenv_planners.mdp import ApproachProblem, PushProblem, build_approach_mdp, build_push_mdp
from pushenv_planners.value_iteration import Solution, solve

from .cli import interruptible, output_file, positive_float, positive_int

SCHEMES = ("snap", "interp")


def _timed(fn: Callable[[], Any]) -> tuple[Any, float]:
    """(result, seconds) of ``fn()``, without tracing (tracemalloc slows many small allocations)."""
    t0 = time.perf_counter()
    result = fn()
    return result, time.perf_counter() - t0


def _baseline_peak(P: Any, R: np.ndarray, tol: float) -> float:
    """Peak traced memory [MB] of the baseline: its first sweeps (memory does not grow after)."""

    def run() -> None:
        try:
            baseline_value_iteration(P, R, tol=tol, max_sweeps=3)
        except RuntimeError:
            pass

    return _measured(run)[2]


def _measured(fn: Callable[[], Any]) -> tuple[Any, float, float]:
    """(result, seconds, peak traced memory [MB]) of ``fn()``."""
    tracemalloc.start()
    tracemalloc.reset_peak()
    t0 = time.perf_counter()
    try:
        result = fn()
    finally:
        seconds = time.perf_counter() - t0
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
    return result, seconds, peak / 1e6


def bench_scheme(scheme: str, tol: float = 1e-3, baseline: bool = True, progress: bool = False) -> dict[str, Any]:
    """Build and solve the Table-1 push MDP with ``scheme``; the scipy baseline on the same MDP."""
    problem = PushProblem()
    built, build_s, build_mb = _measured(lambda: build_push_mdp(problem, scheme, progress=progress))
    mdp = built.mdp
    sol: Solution
    sol, solve_s = _timed(lambda: solve(mdp, tol=tol))
    _, _, solve_mb = _measured(lambda: solve(mdp, tol=tol))  # a second, traced run for the peak
    row: dict[str, Any] = {
        "scheme": scheme,
        "states": mdp.n_states,
        "actions": mdp.n_actions,
        "corners": mdp.n_corners,
        "table_mb": mdp.nbytes() / 1e6,
        "build_s": build_s,
        "build_peak_mb": build_mb,
        "solve_s": solve_s,
        "solve_peak_mb": solve_mb,
        "method": sol.method,
        "sweeps": sol.sweeps,
        "residual": sol.residual,
    }
    if sol.method == "compiled":  # the readable numpy version of the same algorithm, for comparison
        ref, row["numpy_solve_s"] = _timed(lambda: solve(mdp, tol=tol, method="ordered"))
        row["numpy_sweeps"] = ref.sweeps
    if baseline:
        (P, R), export_s, _ = _measured(lambda: to_sparse(mdp))
        (values, _, sweeps, _), base_s = _timed(lambda: baseline_value_iteration(P, R, tol=tol))
        base_mb = _baseline_peak(P, R, tol)
        row.update(
            {
                "baseline_export_s": export_s,
                "baseline_solve_s": base_s,
                "baseline_peak_mb": base_mb,
                "baseline_sweeps": sweeps,
                "max_abs_diff": float(np.max(np.abs(values - sol.values))),
                "speedup": base_s / solve_s,
            }
        )
        if "numpy_solve_s" in row:
            row["numpy_speedup"] = base_s / row["numpy_solve_s"]
    return row


def bench_total(tol: float = 1e-3, progress: bool = False) -> dict[str, Any]:
    """Build + solve time of the approach and push planners (paper scenario), both schemes."""
    out: dict[str, Any] = {}
    total = 0.0
    for scheme in SCHEMES:
        for name, build in (
            ("approach", lambda s=scheme: build_approach_mdp(ApproachProblem(), s, progress=progress)),
            ("push", lambda s=scheme: build_push_mdp(PushProblem(), s, progress=progress)),
        ):
            t0 = time.perf_counter()
            built = build()
            t1 = time.perf_counter()
            sol = solve(built.mdp, tol=tol)
            t2 = time.perf_counter()
            out[f"{name}_{scheme}"] = {
                "build_s": t1 - t0,
                "solve_s": t2 - t1,
                "sweeps": sol.sweeps,
                "states": built.mdp.n_states,
            }
            total += t2 - t0
    out["total_s"] = total
    return out


def run_benchmark(
    schemes: tuple[str, ...] = SCHEMES,
    tol: float = 1e-3,
    baseline: bool = True,
    total: bool = True,
    progress: bool = False,
) -> dict[str, Any]:
    """The whole benchmark as a dict: {"schemes": [rows], "total": {...}} (seconds, MB)."""
    result: dict[str, Any] = {"tol": tol, "schemes": [bench_scheme(s, tol, baseline, progress) for s in schemes]}
    if total:
        result["total"] = bench_total(tol, progress)
    return result


def _run_episodes(policy: Any, scenario: str, starts: list[Any]) -> tuple[int, float]:
    import gymnasium as gym

    env = gym.make("pushenv/Push-v0", scenario=scenario)
    successes, steps = 0, []
    for seed, options in starts:
        obs, info = env.reset(seed=seed, options=options)
        n, done = 0, False
        while not done:
            action, _ = policy.predict(obs)
            obs, _, terminated, truncated, info = env.step(action)
            n += 1
            done = terminated or truncated
        successes += int(info["is_success"])
        steps.append(n)
    return successes, float(np.mean(steps))


def _approach_rate(policy: Any, seeds: int, limit: int = 150) -> tuple[int, int, float]:
    """(reached, shoved, mean steps of the reached) of the approach alone from random starts."""
    import gymnasium as gym

    import pushenv
    from pushenv_planners.policy import state_args

    env = gym.make("pushenv/Push-v0", scenario="random")
    reached = shoved = 0
    steps = []
    for seed in range(seeds):
        obs, info = env.reset(seed=seed)
        start_object = info["object"]
        for t in range(limit):
            if policy.approach.at_target(*state_args(pushenv.observation.decode(obs)))[0]:
                reached += 1
                steps.append(t)
                break
            action, _ = policy.predict(obs)
            obs, _, terminated, _, info = env.step(action)
            if info["object"] != start_object:
                shoved += 1
                break
            if terminated:
                break
    return reached, shoved, float(np.mean(steps)) if steps else float("nan")


def measure_rates(seeds: int = 100) -> list[dict[str, Any]]:
    """Success of approach-push (the paper's snap+cell, and interp+lookahead) on the paper protocol
    (phi_0 = -10..10 deg) and on ``seeds`` seeds of the random scenario (mean steps over all
    episodes), and of the approach alone from the random starts (reaching the target box without
    moving the object) for both schemes and both ways to act."""
    import pushenv

    rows = []
    paper = [(None, pushenv.paper_start(math.radians(d))) for d in range(-10, 11)]
    rand = [(seed, None) for seed in range(seeds)]
    for scheme, act in (("snap", "cell"), ("interp", "lookahead")):
        for scenario, starts in (("paper", paper), ("random", rand)):
            policy = policies.make("approach-push", scenario, scheme=scheme, act=act, progress=False)
            k, mean_steps = _run_episodes(policy, scenario, starts)
            rows.append(
                {
                    "policy": f"approach-push {scheme}+{act}",
                    "scenario": scenario,
                    "successes": k,
                    "episodes": len(starts),
                    "mean_steps_all": mean_steps,
                }
            )
    for scheme in ("snap", "interp"):
        for act in ("cell", "lookahead"):
            policy = policies.make("approach", "random", scheme=scheme, act=act, progress=False)
            reached, shoved, mean_reached = _approach_rate(policy, seeds)
            rows.append(
                {
                    "policy": f"approach {scheme}+{act}",
                    "scenario": "random",
                    "successes": reached,
                    "episodes": seeds,
                    "shoved": shoved,
                    "mean_steps_reached": mean_reached,
                }
            )
    return rows


def _print(result: dict[str, Any]) -> None:
    print(f"push MDP on Table 1's grid, tol = {result['tol']} steps (max-norm change)")
    for r in result["schemes"]:
        print(
            f"  {r['scheme']:6s} {r['states']} states x {r['actions']} x {r['corners']} corners, "
            f"table {r['table_mb']:.0f} MB | build {r['build_s']:.2f} s (peak {r['build_peak_mb']:.0f} MB) | "
            f"solve ({r['method']}) {r['solve_s']:.2f} s, {r['sweeps']} sweeps, residual {r['residual']:.1e}, "
            f"peak {r['solve_peak_mb']:.0f} MB"
        )
        if "baseline_solve_s" in r:
            print(
                f"         scipy.sparse Jacobi baseline: {r['baseline_solve_s']:.2f} s, {r['baseline_sweeps']} sweeps, "
                f"peak {r['baseline_peak_mb']:.0f} MB (export {r['baseline_export_s']:.2f} s) | "
                f"max |V - V_baseline| = {r['max_abs_diff']:.2e} | speedup x{r['speedup']:.1f}"
            )
        if "numpy_solve_s" in r:
            ratio = f" | speedup x{r['numpy_speedup']:.1f}" if "numpy_speedup" in r else ""
            print(
                f"         numpy 'ordered' solver (reference): {r['numpy_solve_s']:.2f} s, "
                f"{r['numpy_sweeps']} sweeps{ratio}"
            )
    if "total" in result:
        t = result["total"]
        parts = ", ".join(f"{k} {v['build_s'] + v['solve_s']:.1f} s" for k, v in t.items() if k != "total_s")
        print(f"approach + push, build + solve, both schemes: {t['total_s']:.1f} s ({parts})")


@interruptible("nothing written but whole files (--json is written whole at the end)")
def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--tol", type=positive_float, default=1e-3, help="stopping tolerance [steps]")
    parser.add_argument("--schemes", nargs="+", default=list(SCHEMES), choices=SCHEMES)
    parser.add_argument("--skip-baseline", action="store_true", help="do not run the scipy baseline")
    parser.add_argument("--skip-total", action="store_true", help="do not time approach + push for both schemes")
    parser.add_argument("--rates", action="store_true", help="also measure approach-push success rates")
    parser.add_argument("--seeds", type=positive_int, default=100, help="random-scenario seeds for --rates")
    parser.add_argument("--json", type=output_file, default=None, help="write the numbers to this JSON file")
    parser.add_argument("--progress", action="store_true", help="show tqdm progress bars of the builds")
    args = parser.parse_args(argv)
    result = run_benchmark(tuple(args.schemes), args.tol, not args.skip_baseline, not args.skip_total, args.progress)
    _print(result)
    if args.rates:
        result["rates"] = measure_rates(args.seeds)
        for r in result["rates"]:
            extra = (
                f"mean steps (all episodes) {r['mean_steps_all']:.1f}"
                if "mean_steps_all" in r
                else f"shoved {r['shoved']}, mean steps to the target {r['mean_steps_reached']:.1f}"
            )
            print(f"  {r['policy']:32s} {r['scenario']:6s} {r['successes']}/{r['episodes']} successes, {extra}")
    if args.json:
        from pushenv.io import atomic_write_json

        atomic_write_json(args.json, result)


if __name__ == "__main__":
    raise SystemExit(main())
