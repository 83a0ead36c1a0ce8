"""Held-out evaluation for tuning: policies on training-side episodes that no protocol uses.

    python -m scripts.holdout runs/ppo-random/best_model.zip --scenario random
    python -m scripts.holdout ppo@0 ppo@2 --scenario noisy --noise-scale 4 --episodes 500

A recipe, a budget or a selection rule chosen by looking at the evaluation protocols' episodes
(seeds >= ``EVAL_SEED_FLOOR``) would be fitted to the test set. This command runs policies (any
name of the comparison, or a model file) through the same evaluator on ``--episodes`` episodes
seeded ``--first-seed`` .. ``--first-seed + episodes - 1``, all below ``EVAL_SEED_FLOOR``. As in
the comparison, an agent named ``ppo`` or ``dqn`` runs once per training seed it has a model of
for the scenario (``ppo@0``, ``ppo@1``, ...) and is reported across seeds; ``ppo@3`` is that one
seed; a policy given twice is refused. The default block 8000..8999 is none of the seeds
training uses (training env i: seed + i; the training-side evaluation: seed + 5000 + i, for
training seeds below 1000). It prints the comparison's table; ``--json FILE`` also writes the
protocol's record (as ``scripts.compare`` does, atomically). ``--noise-scale K`` runs a noisy
scenario at K times its noise, as the ``noisy-Kx`` protocols do.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Sequence
from typing import Any

from pushenv.evaluation.policies import RegistryBuilder, parse_policy
from pushenv.evaluation.protocols import EVAL_SEED_FLOOR, Episode, Protocol, scaled_noise
from pushenv.evaluation.report import markdown_table, results_document
from pushenv.evaluation.runner import evaluate
from pushenv.io import atomic_write_json
from pushenv.scenarios import SCENARIOS

from .backends import open_backend
from .cli import add_run_options, nonnegative_int, output_file, positive_float, positive_int, run_main
from .policies import check_not_a_policy_file, check_policy_names, expand_agents, refuse_repeats

DEFAULT_FIRST_SEED = 8_000
DEFAULT_EPISODES = 1_000


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="pushenv-holdout",
        description="Success rates on held-out training-side episodes (seeds below the protocols'), for tuning.",
    )
    parser.add_argument(
        "policies",
        nargs="+",
        help="policy names (as pushenv-compare) or model files (.zip); an agent name ppo or dqn runs every "
        "seed it has a model of for --scenario (ppo@0, ppo@1, ...), ppo@K only seed K",
    )
    parser.add_argument("--scenario", required=True, choices=sorted(SCENARIOS))
    parser.add_argument("--episodes", type=positive_int, default=DEFAULT_EPISODES, help="default: %(default)s")
    parser.add_argument("--first-seed", type=nonnegative_int, default=DEFAULT_FIRST_SEED, help="default: %(default)s")
    parser.add_argument(
        "--noise-scale", type=positive_float, default=None, help="a noisy scenario at this multiple of its noise"
    )
    parser.add_argument("--json", type=output_file, default=None, help="also write the record here")
    add_run_options(parser)
    return parser


def holdout_protocol(scenario: str, episodes: int, first_seed: int, noise_scale: float | None = None) -> Protocol:
    """The held-out episodes as a protocol; ValueError if a seed reaches ``EVAL_SEED_FLOOR`` or a
    noise scale is asked of a scenario without noise."""
    last = first_seed + episodes - 1
    if last >= EVAL_SEED_FLOOR:
        raise ValueError(
            f"--first-seed {first_seed} with --episodes {episodes} reaches seed {last}: held-out seeds must stay "
            f"below {EVAL_SEED_FLOOR}, where the evaluation protocols' seeds begin"
        )
    noise = None
    if noise_scale is not None:
        base = SCENARIOS[scenario].noise
        if not base.enabled:
            raise ValueError(f"--noise-scale: scenario {scenario!r} has no noise to scale")
        noise = scaled_noise(noise_scale, base)
    seeds = range(first_seed, last + 1)
    level = "" if noise_scale is None else f" at {noise_scale:g}x noise"
    return Protocol(
        f"holdout-{scenario}",
        scenario,
        tuple(Episode(seed=s, label=f"seed={s}") for s in seeds),
        f"{scenario} scenario{level}, held-out training-side seeds {first_seed}..{last}",
        noise,
    )


def run(args: argparse.Namespace) -> dict[str, Any]:
    protocol = holdout_protocol(args.scenario, args.episodes, args.first_seed, args.noise_scale)
    specs = [parse_policy(name) for name in args.policies]
    check_policy_names([s.name for s in specs], (protocol.scenario,))
    refuse_repeats([s.label for s in specs])
    specs, aggregate = expand_agents(specs, protocol.scenario)
    check_not_a_policy_file(args.json, "--json", specs, protocol.scenario)
    refuse_repeats([s.label for s in specs], " once the agents' seeds are listed")
    builder = RegistryBuilder(progress=not args.no_progress)
    started = time.monotonic()
    with open_backend(args) as backend:
        runs = evaluate(protocol, specs, progress=not args.no_progress, build=builder, backend=backend)
        workers = backend.workers
    document = results_document(protocol, runs, time.monotonic() - started, workers, aggregate)
    print(markdown_table(document, pairwise=False))
    if args.json is not None:
        atomic_write_json(args.json, document)
    return document


def main(argv: Sequence[str] | None = None) -> int:
    return run_main(build_parser(), run, argv, kept="nothing written (--json is written whole at the end)")


if __name__ == "__main__":
    raise SystemExit(main())
