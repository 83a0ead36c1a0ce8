"""What each costs: success against the compute that made the policy, for every agent family and the planner.

    pushenv-costs --scenario random --out docs/results

(``--out`` defaults to ``results/``, as ``pushenv-compare``'s; the project's own tables are in
``docs/results``.)

For each agent family (``ppo``, ``dqn``, ``bc``: every shipped seed of the scenario) the compute
is read from its model cards: env steps of training (PPO, DQN: ``config.total_timesteps``; BC:
the demonstrations' env steps, ``config.env_steps``) and the wall time of training
(``training_wall_time_s``; for BC ``config.budget_wall_time_s``: its fit plus the whole
demonstrations', which the seeds share). The planner's (``repush-best``) compute is its build, timed
here from an empty cache (the DP tables and the re-push particles; no env step). Success is
measured here on ``--episodes`` episodes seeded where the project never looks (``pushenv-unseen``,
a plain Gymnasium loop), or read from a record of that command (``--unseen-json``).

Writes ``costs_<scenario>.md`` (a table per seed and per family) and ``costs_<scenario>.png``
(success against env steps and against wall time, log axes), atomically.
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym

from pushenv import policies
from pushenv.evaluation.policies import PolicyRequest, RegistryBuilder
from pushenv.evaluation.report import count
from pushenv.io import atomic_path, atomic_write_text, load_json
from pushenv.scenarios import SCENARIOS

from .cli import input_dir, input_file, nonnegative_int, output_dir, positive_int, run_main
from .demos import ENV_ID
from .unseen import DEFAULT_EPISODES, FIRST_UNSEEN, play, summary

AGENTS = ("ppo", "dqn", "bc")
PLANNER = "repush-best"


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="pushenv-costs", description=__doc__.split("\n")[0])
    parser.add_argument("--scenario", default="random", choices=sorted(SCENARIOS))
    parser.add_argument("--out", type=output_dir, default=Path("results"), help="output directory (default: results/)")
    parser.add_argument("--episodes", type=positive_int, default=DEFAULT_EPISODES)
    parser.add_argument("--first-seed", type=nonnegative_int, default=FIRST_UNSEEN)
    parser.add_argument(
        "--unseen-json", type=input_file, default=None, help="success from this pushenv-unseen --json record"
    )
    parser.add_argument("--agent-models", type=input_dir, default=None, help="model folder (default: the shipped)")
    parser.add_argument("--no-progress", action="store_true")
    return parser


def agent_costs(agent: str, scenario: str, models_dir: Path | None) -> dict[int, dict[str, float]]:
    """Per seed: env steps and wall time [s] of training, from the cards beside the models."""
    from pushenv_agents.paths import available_seeds, model_path

    out = {}
    for seed in available_seeds(agent, scenario, models_dir):
        card = load_json(model_path(agent, scenario, seed, models_dir).with_suffix(".json"))
        config = card["config"]
        if agent == "bc":
            steps, wall = config["env_steps"], config["budget_wall_time_s"]
        else:
            steps, wall = config["total_timesteps"], card["training_wall_time_s"]
        out[seed] = {"env_steps": float(steps), "wall_time_s": float(wall)}
    return out


def planner_build_time(scenario: str) -> tuple[float, float]:
    """Wall time [s] of building ``PLANNER`` for ``scenario`` from an empty cache, and the machine's
    1-minute load average after it (what else ran)."""
    with tempfile.TemporaryDirectory() as cache:
        started = time.monotonic()
        policies.make(PLANNER, scenario, cache_dir=Path(cache), progress=False)
        return time.monotonic() - started, os.getloadavg()[0]


def successes(args: argparse.Namespace, labels: list[str]) -> tuple[dict[str, float], str]:
    """Success rate per run label on the unseen episodes (measured, or read from ``--unseen-json``),
    and which episodes they are."""
    if args.unseen_json is not None:
        record = load_json(args.unseen_json)
        if not isinstance(record, dict) or record.get("scenario") != args.scenario or record.get("noise_scale"):
            raise ValueError(f"{args.unseen_json} is no pushenv-unseen --json record of scenario {args.scenario!r}")
        missing = [label for label in labels if label not in record["runs"]]
        if missing:
            raise ValueError(f"{args.unseen_json} has no run of {missing}")
        first, last = record["seeds"]
        rates = {label: record["runs"][label]["success_rate"] for label in labels}
        return rates, f"{count(last - first + 1, 'episode')} seeded {first}..{last}"
    builder = RegistryBuilder(progress=not args.no_progress, models_dir=args.agent_models)
    env = gym.make(ENV_ID, scenario=args.scenario)
    seeds = range(args.first_seed, args.first_seed + args.episodes)
    rates = {}
    for label in labels:
        policy = builder(PolicyRequest(label), args.scenario)
        rates[label] = summary(play(policy, env, seeds, not args.no_progress, label))["success_rate"]
    return rates, f"{count(args.episodes, 'episode')} seeded {seeds[0]}..{seeds[-1]}"


def figure(rows: list[dict[str, Any]], path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colours = {"ppo": "tab:blue", "dqn": "tab:orange", "bc": "tab:green", PLANNER: "tab:red"}
    from matplotlib.ticker import FixedLocator, NullLocator, ScalarFormatter

    floor = 10 * (min([90, *(100 * r["success"] for r in rows if r["success"] >= 0.5)]) // 10) - 2  # [%]
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), sharey=True)
    for ax, key, label in ((axes[0], "env_steps", "env steps of training"), (axes[1], "wall_time_s", "wall time [s]")):
        for family in [*AGENTS, PLANNER]:
            mine = [r for r in rows if r["family"] == family]
            if not mine:
                continue
            xs = [max(r[key], 1.0) for r in mine]  # the planner's 0 env steps drawn at 1 (log axis)
            ys = [100 * r["success"] for r in mine]
            shown = [(x, y) for x, y in zip(xs, ys) if y >= floor]
            ax.scatter([x for x, _ in shown], [y for _, y in shown], s=18, alpha=0.6, color=colours[family],
                       label=f"{family}: each seed" if len(mine) > 1 and key == "env_steps" else None)  # fmt: skip
            for r, x, y in zip(mine, xs, ys):
                if y < floor:  # off the scale: a marker on the floor, its rate written beside it
                    ax.scatter([x], [floor + 0.3], marker="v", s=30, color=colours[family])
                    ax.annotate(f"{r['run']}: {y:.1f} %", (x, floor + 0.3), xytext=(-70, 6), textcoords="offset points",
                                fontsize=7, color=colours[family])  # fmt: skip
            ax.scatter([statistics.median(xs)], [statistics.median(ys)], s=120, marker="*", color=colours[family],
                       label=f"{family} (median of {len(mine)})" if len(mine) > 1 else family)  # fmt: skip
        ax.set_xscale("log")
        if key == "wall_time_s":
            ax.xaxis.set_major_locator(FixedLocator([1, 3, 10, 30, 100, 300, 1000]))
            ax.xaxis.set_minor_locator(NullLocator())
            ax.xaxis.set_major_formatter(ScalarFormatter())
            walls = [max(r[key], 1.0) for r in rows]  # as drawn
            ax.set_xlim(min(8.0, 0.6 * min(walls)), max(1500.0, 1.6 * max(walls)))  # every marker whole
        ax.set_xlabel(
            label + (" (planner: none, drawn at 1)" if key == "env_steps" else " (planner: its build)") + ", log scale"
        )
        ax.grid(True, which="both", alpha=0.3)
    axes[0].set_ylabel("success on unseen episodes [%]")
    axes[0].set_ylim(floor, 100.5)
    axes[0].legend(loc="center left", fontsize=8)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)


def run(args: argparse.Namespace) -> list[dict[str, Any]]:
    costs = {agent: agent_costs(agent, args.scenario, args.agent_models) for agent in AGENTS}
    labels = [f"{agent}@{seed}" for agent in AGENTS for seed in costs[agent]] + [PLANNER]
    build, load = planner_build_time(args.scenario)  # first: as a first use would, nothing of it built in this process
    rates, where = successes(args, labels)
    rows: list[dict[str, Any]] = [
        {"family": agent, "run": f"{agent}@{seed}", **c, "success": rates[f"{agent}@{seed}"]}
        for agent in AGENTS
        for seed, c in costs[agent].items()
    ]
    rows.append({"family": PLANNER, "run": PLANNER, "env_steps": 0.0, "wall_time_s": build, "success": rates[PLANNER]})
    lines = [
        f"# What each costs: `{args.scenario}`",
        "",
        f"Success on episodes the project never uses ({where}; plain Gymnasium loop, `pushenv-unseen`) "
        "against the compute that made each policy: for the agents their training (model cards: env steps, wall "
        "time per seed; BC: its demonstrations' env steps, and its fit plus the whole demonstrations' wall time), "
        f"for `{PLANNER}` its build from an empty cache (DP tables and re-push particles), timed by this command. "
        f"Regenerate: `pushenv-costs --scenario {args.scenario} --out {args.out}`.",
        "",
        "Wall times are of the 2-core machine and not of one moment: PPO's and DQN's are their sweep's (two trials "
        "at a time), BC's those of its `pushenv-train-bc` run (one seed at a time, beside the other "
        f"sessions' jobs), the planner's this command's (load average {load:.1f} after the build).",
        "",
        "| family | seeds | env steps per seed | wall time per seed [s] | success per seed [%] | median success [%] |",
        "|---|---:|---|---|---|---:|",
    ]
    for family in [*AGENTS, PLANNER]:
        mine = [r for r in rows if r["family"] == family]
        if not mine:
            continue
        steps = ", ".join(f"{r['env_steps']:,.0f}" for r in mine)
        wall = ", ".join(f"{r['wall_time_s']:.0f}" for r in mine)
        rate = ", ".join(f"{100 * r['success']:.1f}" for r in mine)
        median = 100 * statistics.median(r["success"] for r in mine)
        seeds = len(mine) if family != PLANNER else "-"
        lines.append(f"| {family} | {seeds} | {steps} | {wall} | {rate} | {median:.1f} |")
    lines += ["", f"![success against compute](costs_{args.scenario}.png)", ""]
    figure(rows, args.out / f"costs_{args.scenario}.png", f"{args.scenario}: success against compute ({where})")
    atomic_write_text(args.out / f"costs_{args.scenario}.md", "\n".join(lines))  # after its figure: no table without it
    print("\n".join(lines))
    return rows


def main(argv: Sequence[str] | None = None) -> int:
    return run_main(build_parser(), run, argv, kept="nothing written (the table and figure are written at the end)")


if __name__ == "__main__":
    raise SystemExit(main())
