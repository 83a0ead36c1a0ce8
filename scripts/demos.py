"""Demonstrations as a Minari dataset: any registered policy on a scenario, N seeded episodes.

    pushenv-demos --policy repush-best --scenario random --episodes 20
    python -m scripts.demos --policy repush-best --scenario noisy --episodes 400 --noise-levels 1 2 3 4

Each episode is a plain Gymnasium loop (``gym.make("pushenv/Push-v0", scenario=...)``,
``env.reset(seed=first_seed + i)``, the policy's deterministic ``predict`` on the raw
observation) and becomes one episode of a Minari dataset (``minari.create_dataset_from_buffers``):
observations (T + 1, 10) float32, actions (T,), rewards, terminations, truncations, and infos
(T + 1 rows: the reset's, then each step's): ``is_success``, ``mode`` (an index into
``pushenv.observation.MODE_NAMES``: 0 approach, 1 push, 2 repush), ``contact``, ``n_repush``, the
exact states ``robot`` (x, y [mm], theta [rad]), ``object`` and ``goal`` (x, y [mm]) in float64,
and ``noise_scale`` (the episode's noise level, a multiple of the scenario's noise). Each episode
keeps its reset seed, so ``env.reset(seed=...)`` and the recorded actions replay it.

The dataset id is Minari's ``namespace/name-v<version>``: by default
``pushenv/<scenario>/<policy>-v0``. It is written into a hidden temporary folder of the datasets
root (``--root``, else ``MINARI_DATASETS_PATH``, else ``~/.minari/datasets``; Minari skips hidden
folders) and renamed into place once complete and read back: a killed run leaves no dataset
under the id, and Ctrl-C removes the temporary folder. An existing id is refused before any episode.

``--noise-levels K ...`` (a noisy scenario only): episode i runs at level K[i mod len] times the
scenario's noise, and the policy is built for that level (the re-push planners model the noise
they face, as in the ``noisy-Kx`` protocols).

Needs the ``demos`` extra (``pip install "pushenv[demos]"``: minari with its HDF5 storage).
"""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import shutil
import tempfile
import time
import warnings
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from tqdm import tqdm

from pushenv.evaluation.policies import PolicyRequest, RegistryBuilder, parse_policy
from pushenv.evaluation.protocols import scaled_noise
from pushenv.evaluation.report import count
from pushenv.evaluation.runner import one_action
from pushenv.io import TEMPORARY_MARK
from pushenv.observation import MODE_NAMES
from pushenv.scenarios import SCENARIOS, NoiseConfig

from .cli import nonnegative_int, output_dir, positive_float, positive_int, run_main
from .policies import check_policy_names, file_stem, runs_per_seed

DEMOS_EXTRA = 'pip install "pushenv[demos]"'
ENV_ID = "pushenv/Push-v0"
AUTHOR = "the pushenv developers"
CODE = "pushenv_scripts.demos (pushenv-demos)"
MAX_DEMO_EPISODES = 1_000_000
INFO_KEYS = ("is_success", "mode", "contact", "n_repush", "robot", "object", "goal", "noise_scale")


def import_minari() -> Any:
    """The minari module; ImportError naming the extra if it is not installed."""
    try:
        import minari
    except ImportError as exc:
        raise ImportError(f"the demonstrations need minari ({DEMOS_EXTRA}): {exc}") from None
    return minari


@dataclass
class Episode:
    """One recorded episode: arrays ready for Minari's ``EpisodeBuffer``."""

    seed: int
    observations: np.ndarray  # (T + 1, 10) float32
    actions: np.ndarray  # (T,) int64
    rewards: np.ndarray  # (T,) float64
    terminations: np.ndarray  # (T,) bool
    truncations: np.ndarray  # (T,) bool
    infos: dict[str, np.ndarray] = field(default_factory=dict)  # each (T + 1, ...)

    @property
    def success(self) -> bool:
        return bool(self.infos["is_success"][-1])


def _info_row(info: dict[str, Any], noise_scale: float) -> dict[str, Any]:
    return {
        "is_success": bool(info["is_success"]),
        "mode": MODE_NAMES.index(info["mode"]),
        "contact": bool(info["contact"]),
        "n_repush": int(info["n_repush"]),
        "robot": np.asarray(info["robot"], dtype=np.float64),
        "object": np.asarray(info["object"], dtype=np.float64),
        "goal": np.asarray(info["goal"], dtype=np.float64),
        "noise_scale": float(noise_scale),
    }


INFO_DTYPES = {
    "is_success": np.bool_,
    "mode": np.int64,
    "contact": np.bool_,
    "n_repush": np.int64,
    "robot": np.float64,
    "object": np.float64,
    "goal": np.float64,
    "noise_scale": np.float64,
}


def env_kwargs(scenario: str, noise: NoiseConfig | None) -> dict[str, Any]:
    """``gym.make`` arguments of the env for ``scenario`` at ``noise`` (None: the scenario's own)."""
    kwargs: dict[str, Any] = {"scenario": scenario}
    if noise is not None:
        kwargs.update(wheel_slip_std=noise.wheel_slip_std, push_deflection_std=noise.push_deflection_std)
    return kwargs


def level_noise(scenario: str, level: float | None, flag: str = "--noise-levels") -> NoiseConfig | None:
    """The noise of ``scenario`` at ``level`` times its own (None: the scenario's, unchanged);
    ValueError naming ``flag`` for a level asked of a scenario without noise."""
    if level is None:
        return None
    base = SCENARIOS[scenario].noise
    if not base.enabled:
        raise ValueError(f"{flag}: scenario {scenario!r} has no noise to scale")
    return scaled_noise(level, base)


def run_episode(
    env: gym.Env[Any, Any], policy: Any, seed: int, noise_scale: float = 1.0, label: str = "the policy"
) -> Episode:
    """One episode of ``policy`` (its deterministic ``predict``) on ``env`` from ``reset(seed=seed)``.
    The policy's ``state`` is handed back at every step and ``episode_start`` is true at the first
    (SB3's recurrent contract: the re-push planners keep their plan in it); an action that is not
    one integer is a ValueError naming ``label``."""
    obs, info = env.reset(seed=seed)
    observations, actions, rewards, terminations, truncations = [obs], [], [], [], []
    infos = [_info_row(info, noise_scale)]
    done, state, start = False, None, np.ones(1, dtype=bool)
    while not done:
        action, state = policy.predict(obs, state=state, episode_start=start, deterministic=True)
        start = np.zeros(1, dtype=bool)
        a = one_action(action, label)
        obs, reward, terminated, truncated, info = env.step(a)
        observations.append(obs)
        actions.append(a)
        rewards.append(float(reward))
        terminations.append(bool(terminated))
        truncations.append(bool(truncated))
        infos.append(_info_row(info, noise_scale))
        done = terminated or truncated
    return Episode(
        seed=seed,
        observations=np.asarray(observations, dtype=env.observation_space.dtype),
        actions=np.asarray(actions, dtype=np.int64),
        rewards=np.asarray(rewards, dtype=np.float64),
        terminations=np.asarray(terminations, dtype=np.bool_),
        truncations=np.asarray(truncations, dtype=np.bool_),
        infos={k: np.asarray([row[k] for row in infos], dtype=INFO_DTYPES[k]) for k in INFO_KEYS},
    )


def collect(
    policy: str | PolicyRequest,
    scenario: str,
    episodes: int,
    first_seed: int = 0,
    noise_levels: Sequence[float] | None = None,
    progress: bool = True,
    models_dir: Path | None = None,
) -> list[Episode]:
    """``episodes`` episodes of the registered ``policy`` on ``scenario``, seeded ``first_seed``,
    ``first_seed + 1``, ...; episode i at ``noise_levels[i % len(noise_levels)]`` times the
    scenario's noise if given (the policy built for that level). A plain Gymnasium loop."""
    request = parse_policy(policy) if isinstance(policy, str) else policy
    builder = RegistryBuilder(progress=progress, models_dir=models_dir)
    levels: list[float | None] = list(noise_levels) if noise_levels else [None]
    runners = []
    for level in levels:
        noise = level_noise(scenario, level)
        env = gym.make(ENV_ID, **env_kwargs(scenario, noise))
        runners.append((env, builder(request, scenario, noise), 1.0 if level is None else float(level)))
    out = []
    with tqdm(total=episodes, unit="episode", desc=f"{request.label}: demos", disable=not progress) as bar:
        for i in range(episodes):
            env, built, scale = runners[i % len(runners)]
            out.append(run_episode(env, built, first_seed + i, scale))
            bar.update()
    for env, _, _ in runners:
        env.close()
    return out


def default_dataset_id(policy: str, scenario: str, suffix: str = "") -> str:
    """``pushenv/<scenario>/<name><suffix>-v0``, the name from the policy's label: ``ppo@3`` ->
    ``ppo_3``, a model file by its stem (``runs/my_ppo.zip`` -> ``my_ppo``), a factory by module,
    attribute and keywords (``my_agents:make(hidden=4)`` -> ``my_agents-make-hidden-4``)."""
    name, paren, keywords = policy.partition("(")
    if name.endswith(".zip"):
        name = Path(name).stem
    name = name.replace(":", "-")
    if paren:
        name += "-" + keywords.removesuffix(")").replace(", ", "-").replace("=", "-")
    return f"pushenv/{scenario}/{file_stem(name).strip('_') or 'policy'}{suffix}-v0"


def one_policy(text: str, flag: str) -> PolicyRequest:
    """The request ``text`` names, one policy; ValueError naming ``flag`` for an agent id that
    stands for every training seed (``ppo``: give ``ppo@0``)."""
    request = parse_policy(text)
    if runs_per_seed(request.name) and "@" not in request.name:
        raise ValueError(f"{flag} {request.name!r} names every training seed; give one, e.g. {request.name}@0")
    return request


def datasets_root(root: str | os.PathLike[str] | None = None) -> Path:
    """The Minari datasets root: ``root``, else ``MINARI_DATASETS_PATH``, else ``~/.minari/datasets``."""
    if root is not None:
        return Path(root)
    return Path(import_minari().storage.get_dataset_path())


def valid_dataset_id(dataset_id: str, flag: str = "--dataset-id") -> str:
    """``dataset_id`` if Minari takes it and each of its parts is a plain folder name; ValueError
    naming ``flag`` otherwise."""
    from minari.dataset.minari_dataset import parse_dataset_id

    form = "the form [namespace/]name-vN, e.g. pushenv/random/repush-best-v0"
    try:
        parse_dataset_id(dataset_id)
    except TypeError:  # Minari's for an id without -vN: int(None)
        raise ValueError(f"{flag} {dataset_id!r}: no version; a dataset id has {form}") from None
    except ValueError as exc:
        raise ValueError(f"{flag} {dataset_id!r}: {exc}") from None
    if any(part in ("", ".", "..") or part.startswith(".") for part in dataset_id.split("/")):
        raise ValueError(f"{flag} {dataset_id!r}: each part must be a plain name (no '.', '..' or hidden part)")
    return dataset_id


def check_dataset_id(dataset_id: str, root: Path) -> Path:
    """The folder ``dataset_id`` would occupy under ``root``; ValueError for an id Minari does not
    accept (``valid_dataset_id``) or one that is there already."""
    target = root / valid_dataset_id(dataset_id)
    if target.exists():
        raise ValueError(
            f"dataset {dataset_id!r} exists already ({target}); give another --dataset-id (or version, -v1) "
            "or delete it (minari.delete_dataset)"
        )
    return target


@contextlib.contextmanager
def minari_root(root: Path) -> Iterator[None]:
    """``MINARI_DATASETS_PATH`` set to ``root`` for the block (Minari reads it at every call)."""
    before = os.environ.get("MINARI_DATASETS_PATH")
    os.environ["MINARI_DATASETS_PATH"] = str(root)
    try:
        yield
    finally:
        if before is None:
            os.environ.pop("MINARI_DATASETS_PATH", None)
        else:
            os.environ["MINARI_DATASETS_PATH"] = before


def write_dataset(
    episodes: Sequence[Episode],
    dataset_id: str,
    scenario: str,
    policy: str,
    root: str | os.PathLike[str] | None = None,
    description: str | None = None,
    noise: NoiseConfig | None = None,
) -> Path:
    """Write ``episodes`` as the Minari dataset ``dataset_id`` under ``root`` (``datasets_root``)
    and return its folder. Built in a hidden temporary folder of ``root``, read back by Minari
    (episode and step counts), then renamed into place; on any error or interrupt the temporary
    folder is removed and no dataset is there. ValueError for a bad or existing id."""
    minari = import_minari()
    from minari.data_collector.episode_buffer import EpisodeBuffer
    from minari.dataset.minari_dataset import parse_dataset_id

    if not episodes:
        raise ValueError("a dataset needs at least one episode")
    base = datasets_root(root).absolute()  # Minari joins its paths wrongly onto a relative root
    target = check_dataset_id(dataset_id, base)
    base.mkdir(parents=True, exist_ok=True)
    leaf = dataset_id.rsplit("/", 1)[-1]
    staging = Path(tempfile.mkdtemp(dir=base, prefix=f".{leaf}{TEMPORARY_MARK}"))
    try:
        buffers = [
            EpisodeBuffer(
                id=i,
                seed=e.seed,
                observations=e.observations,
                actions=e.actions,
                rewards=list(e.rewards),
                terminations=list(e.terminations),
                truncations=list(e.truncations),
                infos=dict(e.infos),
            )
            for i, e in enumerate(episodes)
        ]
        env = gym.make(ENV_ID, **env_kwargs(scenario, noise))
        successes = sum(e.success for e in episodes)
        text = description or (
            f"{policy} on pushenv's {scenario!r} scenario: {count(len(episodes), 'episode')} seeded "
            f"{episodes[0].seed}..{episodes[-1].seed}, {successes} successful. Actions are the 20 motions "
            f"(pushenv.motions); infos: {', '.join(INFO_KEYS)} (mode: index into {list(MODE_NAMES)})."
        )
        with minari_root(staging), warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=r"`author_email` is set to None")
            dataset = minari.create_dataset_from_buffers(
                dataset_id,
                buffers,
                env=env,
                eval_env=env.spec,
                algorithm_name=policy,
                author=AUTHOR,
                code_permalink=CODE,
                description=text,
                requirements=["pushenv"],
                data_format="hdf5",
            )
            steps = sum(len(e.actions) for e in episodes)
            if dataset.total_episodes != len(episodes) or dataset.total_steps != steps:
                raise RuntimeError(
                    f"Minari read back {dataset.total_episodes} episodes, {dataset.total_steps} steps; "
                    f"{len(episodes)}, {steps} were written"
                )
        env.close()
        namespace = parse_dataset_id(dataset_id)[0]
        with minari_root(base):
            if namespace is not None and namespace not in minari.namespace.list_local_namespaces():
                minari.namespace.create_namespace(namespace)
        target.parent.mkdir(parents=True, exist_ok=True)
        os.rename(staging / dataset_id, target)  # atomic; fails if another run took the id meanwhile
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return target


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="pushenv-demos",
        description="Run a registered policy on a scenario for N seeded episodes and write them as a Minari dataset.",
    )
    parser.add_argument("--policy", required=True, help="a policy id of pushenv.policies (repush-best, ppo@0, ...)")
    parser.add_argument("--scenario", required=True, choices=sorted(SCENARIOS))
    parser.add_argument(
        "--episodes", type=positive_int, required=True, metavar="N", help=f"episodes (1..{MAX_DEMO_EPISODES})"
    )
    parser.add_argument("--first-seed", type=nonnegative_int, default=0, help="episode i is reset with this + i")
    parser.add_argument(
        "--dataset-id", default=None, help="Minari id namespace/name-vN (default: pushenv/<scenario>/<policy>-v0)"
    )
    parser.add_argument(
        "--root",
        type=output_dir,
        default=None,
        help="datasets root (default: MINARI_DATASETS_PATH or ~/.minari/datasets)",
    )
    parser.add_argument(
        "--noise-levels",
        type=positive_float,
        nargs="+",
        default=None,
        metavar="K",
        help="a noisy scenario: episode i at K[i mod len] times its noise",
    )
    parser.add_argument("--no-progress", action="store_true")
    return parser


MAX_EPISODE_SEED = 2**63 - 1  # the seeds are stored as HDF5 int64


def check_args(args: argparse.Namespace) -> tuple[str, Path]:
    """The dataset id and its folder, every input checked before any episode runs; ValueError otherwise."""
    if args.episodes > MAX_DEMO_EPISODES:
        raise ValueError(f"--episodes must be at most {MAX_DEMO_EPISODES}, got {args.episodes}")
    if args.first_seed + args.episodes - 1 > MAX_EPISODE_SEED:
        raise ValueError(f"--first-seed: the episodes' seeds must be at most {MAX_EPISODE_SEED} (HDF5 int64)")
    request = one_policy(args.policy, "--policy")
    check_policy_names([request.name], (args.scenario,))
    for level in args.noise_levels or ():
        if not math.isfinite(level):
            raise ValueError(f"--noise-levels: {level} is not a finite number")
    level_noise(args.scenario, (args.noise_levels or [None])[0])
    import_minari()
    dataset_id = args.dataset_id or default_dataset_id(request.label, args.scenario)
    return dataset_id, check_dataset_id(dataset_id, datasets_root(args.root))


def run(args: argparse.Namespace) -> Path:
    try:
        dataset_id, _ = check_args(args)
    except ImportError as exc:
        raise ValueError(str(exc)) from None
    started = time.monotonic()
    episodes = collect(
        args.policy, args.scenario, args.episodes, args.first_seed, args.noise_levels, progress=not args.no_progress
    )
    path = write_dataset(episodes, dataset_id, args.scenario, args.policy, args.root)
    successes = sum(e.success for e in episodes)
    steps = sum(len(e.actions) for e in episodes)
    print(
        f"{dataset_id}: {count(len(episodes), 'episode')}, {count(steps, 'step')}, {successes} successful "
        f"({time.monotonic() - started:.1f} s) -> {path}"
    )
    return path


KEPT = "no dataset written (it is built in a hidden temporary folder and renamed into place only when complete)"


def main(argv: Sequence[str] | None = None) -> int:
    return run_main(build_parser(), run, argv, kept=KEPT)


if __name__ == "__main__":
    raise SystemExit(main())
