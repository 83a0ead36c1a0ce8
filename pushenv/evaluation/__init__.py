"""Evaluation of policies on fixed protocols: runner, statistics, reports and figures.

``evaluate(get_protocol("paper"), [PolicyRequest("straight"), PolicyRequest("repush-best")])`` runs a
protocol for any ids of ``pushenv.policies`` (the baseline, the planners, the agents, model files,
``module:attr`` factories). ``report`` turns the runs into the JSON record and Markdown table;
``scripts.compare`` is the command. Nothing here imports the planners or the agents.
"""

from pushenv.evaluation.policies import (
    Policy,
    PolicyBuilder,
    PolicyRequest,
    RegistryBuilder,
    StraightPolicy,
    parse_policy,
)
from pushenv.evaluation.protocols import EVAL_SEED_FLOOR, PROTOCOLS, Episode, Protocol, get_protocol
from pushenv.evaluation.runner import EpisodeResult, PolicyRun, evaluate, run_episodes, straight_line_bound
from pushenv.evaluation.stats import fisher_exact, mcnemar_exact, wilson_interval

__all__ = [
    "EVAL_SEED_FLOOR",
    "PROTOCOLS",
    "Episode",
    "EpisodeResult",
    "PolicyRun",
    "PolicyRequest",
    "Protocol",
    "Policy",
    "PolicyBuilder",
    "StraightPolicy",
    "RegistryBuilder",
    "evaluate",
    "fisher_exact",
    "get_protocol",
    "mcnemar_exact",
    "parse_policy",
    "run_episodes",
    "straight_line_bound",
    "wilson_interval",
]
