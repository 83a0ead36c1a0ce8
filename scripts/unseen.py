"""Policies on episodes the project never uses, in a plain Gymnasium loop: the final check of a result.

    pushenv-unseen bc --scenario random                  # every bc seed, 300 episodes
    pushenv-unseen bc ppo@0 repush-best --scenario noisy --noise-scale 2 --json out.json
    pushenv-unseen my_model.zip repush-best --scenario random    # your own agent beside the planner

(``python -m scripts.unseen`` in a checkout.)

Every seed the project uses lies below ``FIRST_UNSEEN``: training and its evaluations and
demonstrations below 10 000, the protocols' 10 000 .. 29 999 (``random`` and ``noisy`` at their
largest size). Each policy plays ``--episodes`` episodes seeded ``--first-seed`` .. (default
30 000 ..) with ``env.reset(seed=...)`` and its deterministic ``predict`` on the raw observation,
one episode after the other: no evaluator, no vector env, nothing of the project's but the env
and the policy. An agent name (``bc``, ``ppo``) runs once per training seed it has a model of for
the scenario. Printed per run: successes, episodes ended by the step limit, by a failure, mean
steps of the successes; then where the failures happened: who left the workspace (the robot's
or the object's centre) and in which mode (the env's ``info["mode"]`` at the last step:
approach, push or repush) and in how many the object was near a wall at the end; then success
on the starts with the object near a wall (its centre closer to one than the contact distance,
40 mm: no robot pose can touch it from the wall's side) and on the others; then per agent the
seeds' median and range. ``--json FILE`` writes the per-episode outcomes too, ``--figure FILE``
where each agent's (its seeds pooled) and each other policy's misses ended: the object's centre
at the last step of each failure and each step-limit cut, on the workspace with its near-wall band
(both atomically).
"""

from __future__ import annotations

import argparse
import collections
import statistics
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from tqdm import tqdm

from pushenv.evaluation.policies import RegistryBuilder, parse_policy
from pushenv.evaluation.report import count
from pushenv.io import atomic_path, atomic_write_json
from pushenv.observation import MODE_NAMES
from pushenv.params import PhysicsParams
from pushenv.physics import outside_workspace
from pushenv.scenarios import SCENARIOS

from .cli import figure_file, nonnegative_int, output_file, positive_float, positive_int, run_main
from .demos import ENV_ID, env_kwargs, level_noise, run_episode
from .policies import check_not_a_policy_file, check_policy_names, expand_agents, refuse_repeats

FIRST_UNSEEN = 30_000  # above every seed the project uses (the protocols' end at 29_999)
DEFAULT_EPISODES = 300


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="pushenv-unseen",
        description="Success of policies on episodes seeded where the project never looks (a plain Gymnasium loop).",
    )
    parser.add_argument("policies", nargs="+", help="policy ids; an agent name (bc, ppo, dqn) runs every seed")
    parser.add_argument("--scenario", required=True, choices=sorted(SCENARIOS))
    parser.add_argument("--episodes", type=positive_int, default=DEFAULT_EPISODES, help="default: %(default)s")
    parser.add_argument("--first-seed", type=nonnegative_int, default=FIRST_UNSEEN, help="default: %(default)s")
    parser.add_argument("--noise-scale", type=positive_float, default=None, help="a noisy scenario at K x its noise")
    parser.add_argument("--json", type=output_file, default=None, help="also write the outcomes here")
    parser.add_argument(
        "--figure", type=figure_file, default=None, help="also draw where the misses ended (.png, .pdf, .svg, ...)"
    )
    parser.add_argument("--no-progress", action="store_true")
    return parser


def left_workspace(info: dict[str, Any], params: PhysicsParams) -> str:
    """Who is outside the workspace at a failure (the env's own test, ``outside_workspace``):
    "robot", "object" or "both" ("neither" for a state inside, which a failure never is)."""
    out = [name for name in ("robot", "object") if outside_workspace(info[name][0], info[name][1], params)]
    return "both" if len(out) == 2 else out[0] if out else "neither"


def wall_clearance(point: Sequence[float], params: PhysicsParams) -> float:
    """Distance [mm] from a point inside the workspace to its nearest wall (negative outside)."""
    size = float(params.workspace_size)
    x, y = float(point[0]), float(point[1])
    return min(x, y, size - x, size - y)


def near_wall(point: Sequence[float], params: PhysicsParams) -> bool:
    """An object centre closer to a wall than the contact distance: the robot, whose centre must
    stay inside, cannot touch it from the wall's side, so it can only be pushed along the wall or
    off it at a slant."""
    return wall_clearance(point, params) < float(params.contact_distance)


LOOP_TOLERANCE = 1e-6  # [mm, rad]: a motion and its inverse return to the state up to float rounding (~1e-14)


def cycle_period(infos: dict[str, np.ndarray], tolerance: float = LOOP_TOLERANCE) -> int | None:
    """How many steps before the episode's last world state (robot pose, object, mode) the same
    state occurred, to within ``tolerance``: the period of the loop a step-limit cut ended in; None
    if it never did. In a noiseless scenario a deterministic policy that holds no state of its own
    repeats such a loop for ever, so the episode could only end at the step limit; a drift that
    never comes back (a slow oscillation that still moves) is no loop."""
    rows = np.concatenate([infos["robot"], infos["object"], infos["mode"][:, None].astype(np.float64)], axis=1)
    earlier = np.flatnonzero(np.abs(rows[:-1] - rows[-1]).max(axis=1) <= tolerance)
    return int(len(rows) - 1 - earlier[-1]) if earlier.size else None


def play(policy: Any, env: gym.Env[Any, Any], seeds: Sequence[int], progress: bool, label: str) -> dict[str, list[Any]]:
    """Outcomes of ``policy`` on ``env`` from each seed: success, step-limit truncation, steps, and
    for a failure who left the workspace in which mode ("robot in approach"; None otherwise), and
    whether the object started near a wall (``near_wall``) and, for a failure, was near one at the
    end (an object centre outside the workspace counts as near), the object's centre [mm] at the
    last step, and for a step-limit cut the period of the loop it ended in (``cycle_period``). The
    policy's ``state`` is handed back at every step, ``episode_start`` true at the first (the re-push
    planners keep their plan in it; SB3's recurrent contract)."""
    params = env.unwrapped.params  # type: ignore[attr-defined]
    success, truncated, steps, failures, near, near_at_failure, last_object, cycle = [], [], [], [], [], [], [], []
    for seed in tqdm(seeds, desc=label, unit="episode", disable=not progress, leave=False):
        episode = run_episode(env, policy, seed, label=label)
        infos = episode.infos
        end = {"robot": infos["robot"][-1], "object": infos["object"][-1]}
        won, term = bool(infos["is_success"][-1]), bool(episode.terminations[-1])
        near.append(near_wall(infos["object"][0], params))
        success.append(won)
        truncated.append(bool(episode.truncations[-1]) and not term)
        cycle.append(cycle_period(infos) if truncated[-1] else None)
        steps.append(len(episode.actions))
        failed = term and not won
        failures.append(f"{left_workspace(end, params)} in {MODE_NAMES[infos['mode'][-1]]}" if failed else None)
        near_at_failure.append(bool(failed and near_wall(end["object"], params)))
        last_object.append([float(v) for v in end["object"]])
    return {"success": success, "truncated": truncated, "steps": steps, "failures": failures, "near_wall": near,
            "near_wall_at_failure": near_at_failure, "last_object": last_object, "cycle": cycle}  # fmt: skip


def _steps(mean: float | None) -> str:
    return "-" if mean is None else f"{mean:.1f}"


def summary(outcome: dict[str, list[Any]]) -> dict[str, float | None]:
    success = np.asarray(outcome["success"])
    steps = np.asarray(outcome["steps"])
    return {
        "success_rate": float(success.mean()),
        "step_limit_rate": float(np.mean(outcome["truncated"])),
        "failure_rate": float(np.mean([kind is not None for kind in outcome["failures"]])),
        "mean_steps_of_successes": float(steps[success].mean()) if success.any() else None,  # JSON has no NaN
    }


SEED_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown", "tab:pink", "tab:olive")


def misses_figure(
    runs: dict[str, Any], groups: dict[str, list[str]], params: PhysicsParams, title: str, path: Path
) -> None:
    """One panel per group of runs (an agent's seeds, or one policy): the object's centre at the end
    of each failure (x) and each step-limit cut (o) on the workspace square [mm], the band within
    the contact distance of the walls shaded; an agent's seeds each in a colour (legend: its
    misses), and the number of misses that end on one spot written beside it."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

    size, band = float(params.workspace_size), float(params.contact_distance)
    columns = min(len(groups), 4)
    rows = -(-len(groups) // columns)
    fig, axes = plt.subplots(rows, columns, figsize=(3.2 * columns, 3.4 * rows), squeeze=False)
    for ax, (name, labels) in zip(axes.flat, groups.items(), strict=False):
        ax.add_patch(Rectangle((0, 0), size, size, facecolor="0.85", edgecolor="black", linewidth=1))
        ax.add_patch(Rectangle((band, band), size - 2 * band, size - 2 * band, facecolor="white", edgecolor="none"))
        counts = {"failure": 0, "step limit": 0}
        spots: collections.Counter[tuple[float, float]] = collections.Counter()  # misses ending on one spot
        for k, label in enumerate(labels):
            colour = SEED_COLOURS[k % len(SEED_COLOURS)] if len(labels) > 1 else "tab:red"
            episodes = runs[label]["episodes"]
            ends = zip(episodes["failures"], episodes["truncated"], episodes["last_object"], strict=True)
            mine = 0
            for kind, cut, end in ends:
                if kind is not None:
                    ax.scatter(*end, marker="x", s=22, color=colour, linewidths=1.2)
                    counts["failure"] += 1
                elif cut:
                    ax.scatter(*end, marker="o", s=22, facecolors="none", edgecolors=colour)
                    counts["step limit"] += 1
                else:
                    continue
                mine += 1
                spots[(round(end[0], 1), round(end[1], 1))] += 1
            if len(labels) > 1:  # the seed's colour and its misses, for the legend
                ax.scatter([], [], marker="s", s=18, color=colour, label=f"{label.split('@')[-1]}: {mine}")
        for (x, y), n in spots.items():
            if n > 1:  # seeds that failed the same start while approaching leave the object on one spot
                ax.annotate(str(n), (x, y), xytext=(3, 3), textcoords="offset points", fontsize=6)
        if len(labels) > 1:
            ax.legend(title="seed: misses", title_fontsize=6, fontsize=6, loc="center", framealpha=0.8)
        seeds = f" ({len(labels)} seeds)" if len(labels) > 1 else ""
        ax.set_title(f"{name}{seeds}: {counts['failure']} failures (x), {counts['step limit']} cut (o)", fontsize=8)
        ax.set_xlim(-15, size + 15)
        ax.set_ylim(-15, size + 15)
        ax.set_aspect("equal")
        ax.set_xlabel("x [mm]", fontsize=7)
        ax.set_ylabel("y [mm]", fontsize=7)
        ax.tick_params(labelsize=7)
    for ax in list(axes.flat)[len(groups) :]:
        ax.set_visible(False)
    fig.suptitle(f"{title}\nthe object at the end of each miss; grey: within {band:g} mm of a wall", fontsize=9)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, bbox_inches="tight", format=path.suffix.lower().lstrip("."))
    plt.close(fig)


def run(args: argparse.Namespace) -> dict[str, Any]:
    noise = level_noise(args.scenario, args.noise_scale, "--noise-scale")
    specs = [parse_policy(name) for name in args.policies]
    check_policy_names([s.name for s in specs], (args.scenario,))
    refuse_repeats([s.label for s in specs])
    specs, expanded = expand_agents(specs, args.scenario)
    refuse_repeats([s.label for s in specs], " once the agents' seeds are listed")
    for flag, output in (("--json", args.json), ("--figure", args.figure)):
        check_not_a_policy_file(output, flag, specs, args.scenario)
    seeds = list(range(args.first_seed, args.first_seed + args.episodes))
    builder = RegistryBuilder(progress=not args.no_progress)
    env = gym.make(ENV_ID, **env_kwargs(args.scenario, noise))
    params = env.unwrapped.params  # type: ignore[attr-defined]
    contact_distance = float(params.contact_distance)
    started = time.monotonic()
    runs: dict[str, Any] = {}
    for spec in specs:
        outcome = play(builder(spec, args.scenario, noise), env, seeds, not args.no_progress, spec.label)
        runs[spec.label] = {**summary(outcome), "episodes": outcome}
    env.close()
    level = "" if args.noise_scale is None else f" at {args.noise_scale:g}x noise"
    episodes = count(args.episodes, "episode")
    print(f"{args.scenario}{level}, {episodes} seeded {seeds[0]}..{seeds[-1]} (plain Gymnasium loop)")
    print("| policy | success | step limit | failure | steps (successes) |\n|---|---:|---:|---:|---:|")
    for label, r in runs.items():
        print(
            f"| {label} | {100 * r['success_rate']:.1f} % | {100 * r['step_limit_rate']:.1f} % | "
            f"{100 * r['failure_rate']:.1f} % | {_steps(r['mean_steps_of_successes'])} |"
        )
    kinds = sorted({kind for r in runs.values() for kind in r["episodes"]["failures"] if kind is not None})
    if kinds:
        print("\nfailures by who left the workspace, in which mode (episodes):")
        header = " | ".join([*kinds, "object near a wall at the end"])
        print(f"| policy | {header} |\n|---|" + "---:|" * (len(kinds) + 1))
        for label, r in runs.items():
            counts = [str(r["episodes"]["failures"].count(kind)) for kind in kinds]
            print(f"| {label} | " + " | ".join(counts) + f" | {sum(r['episodes']['near_wall_at_failure'])} |")
    cuts = {
        label: [c for c, t in zip(r["episodes"]["cycle"], r["episodes"]["truncated"]) if t] for label, r in runs.items()
    }
    if any(cuts.values()):
        print("\nstep-limit cuts that ended in a loop of the world state (the same state k steps before):")
        print("| policy | cuts | in a loop | periods k (episodes) |\n|---|---:|---:|---|")
        for label, periods in cuts.items():
            if periods:
                looped = collections.Counter(k for k in periods if k is not None)
                shown = ", ".join(f"{k} ({n})" for k, n in sorted(looped.items())) or "-"
                print(f"| {label} | {len(periods)} | {sum(looped.values())} | {shown} |")
    print(f"\nsuccess by start: the object closer than {contact_distance:g} mm to a wall or not (episodes):")
    print("| policy | near a wall | success there | elsewhere | success there |\n|---|---:|---:|---:|---:|")
    for label, r in runs.items():
        near, success = np.asarray(r["episodes"]["near_wall"]), np.asarray(r["episodes"]["success"])
        cells = [f"{int(m.sum())} | " + (f"{100 * success[m].mean():.1f} %" if m.any() else "-") for m in (near, ~near)]
        print(f"| {label} | " + " | ".join(cells) + " |")
    agents = {}
    for name in expanded:
        rates = [r["success_rate"] for label, r in runs.items() if label.startswith(f"{name}@")]
        if rates:
            agents[name] = {
                "median": statistics.median(rates),
                "min": min(rates),
                "max": max(rates),
                "seeds": len(rates),
            }
            a = agents[name]
            print(
                f"{name}: median seed {100 * a['median']:.1f} %, range {100 * a['min']:.1f} .. "
                f"{100 * a['max']:.1f} % ({a['seeds']} seeds)"
            )
    document = {
        "scenario": args.scenario,
        "noise_scale": args.noise_scale,
        "seeds": [seeds[0], seeds[-1]],
        "runs": runs,
        "agents": agents,
        "wall_time_s": time.monotonic() - started,
    }
    if args.json is not None:
        atomic_write_json(args.json, document)
    if args.figure is not None:
        groups: dict[str, list[str]] = {}
        for label in runs:
            name = label.split("@")[0] if label.split("@")[0] in expanded else label
            groups.setdefault(name, []).append(label)
        title = f"{args.scenario}{level}, {count(args.episodes, 'episode')} seeded {seeds[0]}..{seeds[-1]}"
        misses_figure(runs, groups, params, title, args.figure)
        print(f"wrote {args.figure}")
    return document


def main(argv: Sequence[str] | None = None) -> int:
    return run_main(build_parser(), run, argv, kept="nothing written (--json is written whole at the end)")


if __name__ == "__main__":
    raise SystemExit(main())
