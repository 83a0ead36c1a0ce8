"""One trial of a training sweep: train with the project's training code, then evaluate.

The one module that calls the agents' training API (``pushenv_agents.train.train``,
``pushenv_agents.config.TrainConfig``, ``PPOConfig``, ``DQNConfig``, ``config_from_dict``). A trial
folder ``<sweep>/<trial-id>/`` holds what ``train`` writes (``config.json``, ``best_model.zip``,
``final_model.zip``, ``learning_curve.json``, ``checkpoints/``), then ``trained.json`` (training
finished) and ``eval.json`` (the trial finished: the best model's results on each protocol).

``run_trial`` picks up where a killed trial stopped: nothing if ``eval.json`` is valid
(``eval_is_valid``); only the evaluation if ``trained.json`` is valid (``trained_seconds``);
``train(..., resume=True)`` if ``config.json`` exists (the training code continues from its
newest readable checkpoint, or from step 0 if there is none); otherwise a new training. A file
that does not parse, or holds what the sweep's record and tables could not read, counts as
missing.
"""

from __future__ import annotations

import dataclasses
import math
import time
import traceback
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pushenv.evaluation.policies import PolicyRequest, RegistryBuilder
from pushenv.evaluation.protocols import get_protocol
from pushenv.evaluation.report import summarize
from pushenv.evaluation.runner import LocalPool, evaluate
from pushenv.io import CorruptFileError, atomic_write_json, load_json
from pushenv_agents.config import DQNConfig, PPOConfig, TrainConfig, config_from_dict

__all__ = [
    "ALGORITHMS",
    "TrialTask",
    "eval_is_valid",
    "hyperparameter_defaults",
    "is_seconds",
    "run_trial",
    "train_config",
    "trained_seconds",
]

MODEL = "best_model.zip"  # the model evaluated: the training's best on its own evaluations
ALGORITHMS: dict[str, type[PPOConfig] | type[DQNConfig]] = {"ppo": PPOConfig, "dqn": DQNConfig}


def hyperparameter_defaults(algo: str) -> dict[str, Any]:
    """Field name -> default of the algorithm's config class (``PPOConfig`` or ``DQNConfig``)."""
    return {f.name: f.default for f in dataclasses.fields(ALGORITHMS[algo])}


@dataclass(frozen=True)
class TrialTask:
    """What a worker needs to run one trial (picklable)."""

    trial_id: str
    folder: str  # <sweep>/<trial-id>
    config: dict[str, Any]  # TrainConfig fields as ``train_config`` gives them
    protocols: tuple[str, ...]


def train_config(
    algo: str, scenario: str, seed: int, hp: dict[str, Any], settings: dict[str, Any], folder: Path
) -> dict[str, Any]:
    """The trial's TrainConfig as data, checked (ValueError naming a bad field or value)."""
    algo_config = {k: list(v) if isinstance(v, tuple) else v for k, v in hp.items()}
    data = {"algo": algo, "scenario": scenario, "seed": seed, "output_dir": str(folder), **settings}
    data["algo_config"] = algo_config
    config_from_dict(dict(data))  # validates every field now, before any trial runs
    return data


def _count(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and value >= 0


def is_seconds(value: Any) -> bool:
    """Whether ``value`` is a duration as the trials record it: a finite number >= 0 (not a bool)."""
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value) and value >= 0


def _summary_is_valid(result: Any) -> bool:
    """Whether one protocol's entry of ``eval.json`` holds the summary the sweep's tables read."""
    summary = result.get("summary") if isinstance(result, dict) else None
    return (
        isinstance(summary, dict)
        and _count(summary.get("successes"))
        and _count(summary.get("episodes"))
        and summary["successes"] <= summary["episodes"]
        and isinstance(summary.get("success_rate"), (int, float))
        and not isinstance(summary["success_rate"], bool)
        and 0 <= summary["success_rate"] <= 1
    )


def eval_is_valid(path: Path, trial_id: str, protocols: tuple[str, ...]) -> bool:
    """Whether ``path`` is this trial's finished evaluation, on every protocol: its ``trial`` is
    ``trial_id`` and its ``protocols`` map exactly ``protocols`` each to a ``summary`` of whole
    ``successes`` <= ``episodes`` and a ``success_rate`` in [0, 1] (what the sweep's tables show)."""
    try:
        document = load_json(path)
    except (OSError, CorruptFileError):
        return False
    return (
        isinstance(document, dict)
        and document.get("trial") == trial_id
        and isinstance(document.get("protocols"), dict)
        and set(document["protocols"]) == set(protocols)
        and all(_summary_is_valid(result) for result in document["protocols"].values())
    )


def trained_seconds(path: Path, trial_id: str) -> float | None:
    """The training time [s] that ``path`` (a ``trained.json``) records for this trial; None if
    it is missing, does not parse, is another trial's or its ``train_seconds`` is no duration
    (``is_seconds``): then the training is not known to have finished."""
    try:
        document = load_json(path)
    except (OSError, CorruptFileError):
        return None
    if not isinstance(document, dict) or document.get("trial") != trial_id:
        return None
    seconds: Any = document.get("train_seconds")
    return float(seconds) if is_seconds(seconds) else None


def _train(task: TrialTask, out: Path) -> float:
    """Train (or resume) into ``out``; the wall time of this call [s]."""
    from pushenv_agents.train import train

    start = time.perf_counter()
    config: TrainConfig = config_from_dict(dict(task.config))
    resume = (out / "config.json").exists()
    train(config, resume=resume, command=f"scripts.sweep trial {task.trial_id}", progress_bar=False)
    return time.perf_counter() - start


def _evaluate(task: TrialTask, out: Path) -> dict[str, Any]:
    """The best model on each protocol: summary and per-episode successes, in this process."""
    spec = PolicyRequest(str(out / MODEL))
    build = RegistryBuilder(progress=False)
    results = {}
    for name in task.protocols:
        (run,) = evaluate(get_protocol(name), [spec], progress=False, build=build, backend=LocalPool(1)).values()
        summary = summarize(run).as_dict()
        summary["policy"] = MODEL
        results[name] = {"summary": summary, "successes": [r.success for r in run.results]}
    return results


def run_trial(task: TrialTask) -> dict[str, Any]:
    """Run (or finish) one trial; its record: status "done" or "failed" (with the error), times [s]."""
    out = Path(task.folder)
    record: dict[str, Any] = {"trial": task.trial_id, "status": "done"}
    try:
        if not out.parent.is_dir():
            raise FileNotFoundError(f"the sweep folder {out.parent} is not visible here (use a shared filesystem)")
        if eval_is_valid(out / "eval.json", task.trial_id, task.protocols):
            return {**record, "skipped": True}
        trained = trained_seconds(out / "trained.json", task.trial_id)
        if trained is None:
            trained = round(_train(task, out), 2)
            atomic_write_json(out / "trained.json", {"trial": task.trial_id, "train_seconds": trained})
        start = time.perf_counter()
        protocols = _evaluate(task, out)
        record["eval_seconds"] = round(time.perf_counter() - start, 2)
        record["train_seconds"] = trained
        atomic_write_json(out / "eval.json", {"trial": task.trial_id, "model": MODEL, "protocols": protocols})
    except Exception as exc:  # a trial's failure is its record; the sweep goes on
        lines = traceback.format_exception(exc)
        return {**record, "status": "failed", "error": f"{type(exc).__name__}: {exc}", "traceback": lines[-6:]}
    return record
