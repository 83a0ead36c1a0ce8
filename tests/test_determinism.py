"""Determinism: the same seed gives the same episode in a new process, in a ``spawn`` subprocess and
in the vector env, whatever ran before and whatever the global random generators hold.

An episode is fingerprinted by ``scripts.soak.episode_digest`` (SHA-256 of every observation,
reward, flag and info value of a seeded random-motion run, episodes continuing through resets).
Same-process reruns after other episodes and the vector env's agreement with single envs are in
tests/test_env.py and tests/test_vector.py; this file adds the process boundary.
"""

import json
import multiprocessing
import os
import random
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import pushenv
from scripts.soak import episode_digest

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = sorted(pushenv.SCENARIOS)
SEED = 2024
VECTOR_ENVS = 4

# (scenario, seed, n_steps, vector_envs): every scenario single and vector.
CASES = [(s, SEED, 300, 0) for s in SCENARIOS] + [(s, SEED, 150, VECTOR_ENVS) for s in SCENARIOS]


def digests(cases) -> list[str]:
    return [episode_digest(*case) for case in cases]


def _digest_case(case) -> str:  # top-level so that a spawned worker can unpickle it
    return episode_digest(*case)


@pytest.fixture(scope="module")
def here() -> list[str]:
    return digests(CASES)


def test_the_digest_tells_episodes_apart(here):
    assert len(set(here)) == len(here)
    assert episode_digest("random", SEED + 1) != episode_digest("random", SEED)
    assert episode_digest("noisy", SEED, 300) != episode_digest("noisy", SEED, 299)


@pytest.mark.parametrize("hash_seed", ["0", "12345"])
def test_same_seed_same_episode_in_a_new_process(here, hash_seed):
    """A fresh interpreter (with a different PYTHONHASHSEED) reproduces every episode bit for bit."""
    code = (
        "import json, sys\n"
        "from scripts.soak import episode_digest\n"
        f"print(json.dumps([episode_digest(*case) for case in {CASES!r}]))\n"
    )
    env = {
        **os.environ,
        "PYTHONHASHSEED": hash_seed,
        "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]),
    }
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout.strip().splitlines()[-1]) == here


def test_same_seed_same_episode_in_a_spawned_subprocess(here):
    ctx = multiprocessing.get_context("spawn")
    with ctx.Pool(1) as pool:
        assert pool.map(_digest_case, CASES) == here


def test_episodes_ignore_the_global_random_generators(here):
    """Only the env's own generator is used: reseeding or draining numpy's and Python's global
    generators changes nothing."""
    saved = np.random.get_state(), random.getstate()  # noqa: NPY002 - the legacy global generator on purpose
    try:
        np.random.seed(99)  # noqa: NPY002
        random.seed(99)
        np.random.random(1000)  # noqa: NPY002
        random.random()
        assert digests(CASES) == here
    finally:
        np.random.set_state(saved[0])  # noqa: NPY002
        random.setstate(saved[1])
