"""A call that fails changes nothing; a call that should not touch state touches none."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import pushenv  # noqa: F401  (registers the envs)


def vector(n: int = 3) -> Any:
    return gym.make_vec("pushenv/Push-v0", num_envs=n, scenario="noisy").unwrapped


def state_of(env: Any) -> tuple[Any, ...]:
    """The sub-envs' seeds and the next draw of each one's generator (drawn on a copy)."""
    import copy

    draws = tuple(copy.deepcopy(rng).random() for rng in env._rngs)
    return env.np_random_seed, draws, env.noise_scale.tolist()


@pytest.mark.parametrize(
    "seed", [[7, -1, 2], [7, 8, True], [7, 8, 2.5], [7, 8, "9"], [-5, None, None], 3.5, [7, 8, np.float64(1)]]
)
def test_a_rejected_vector_reset_seed_reseeds_no_sub_env(seed: Any) -> None:
    env = vector()
    env.reset(seed=100)
    before = state_of(env)
    obs_before = env._observations()
    with pytest.raises(ValueError, match="seed"):
        env.reset(seed=seed)
    assert state_of(env) == before
    np.testing.assert_array_equal(env._observations(), obs_before)


def test_good_vector_seeds_still_work() -> None:
    env = vector()
    env.reset(seed=[7, None, np.int64(9)])
    assert env.np_random_seed[0] == 7 and env.np_random_seed[2] == 9


@pytest.mark.parametrize(
    ("index", "scale"),
    [([True, False, False], 2.0), ([0.9], 2.0), (np.array([1.5]), 2.0), (0.0, 2.0), ([0, 1], True), ([0], [False])],
)
def test_set_noise_scale_refuses_bool_and_fractional_indices_and_bool_scales(index: Any, scale: Any) -> None:
    env = vector()
    env.reset(seed=0)
    before = env.noise_scale.tolist()
    with pytest.raises(ValueError, match="noise scale"):
        env.set_noise_scale(scale, index)
    assert env.noise_scale.tolist() == before


def test_set_noise_scale_takes_integer_indices() -> None:
    env = vector()
    env.set_noise_scale(2.0, [2, np.int64(0)])
    assert env.noise_scale.tolist() == [2.0, 1.0, 2.0]
    env.set_noise_scale([3.0], np.array([1]))
    assert env.noise_scale.tolist() == [2.0, 3.0, 2.0]
    env.set_noise_scale(1.5, [])
    assert env.noise_scale.tolist() == [2.0, 3.0, 2.0]
