"""Procgen heist and coinrun through gym3 (a real Procgen build): Gymnasium's checker, Table 5.7, seeding."""

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import synth.envs  # noqa: F401  (registers the ids)
from synth.envs.procgen import PROCGEN_IDS
from synth.errors import ConfigError


@pytest.mark.parametrize("env_id", list(PROCGEN_IDS))
def test_check_env_without_warnings(env_id):
    env = gym.make(env_id)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
    env.close()
    assert [str(w.message) for w in caught] == []


@pytest.mark.parametrize("env_id", list(PROCGEN_IDS))
def test_preprocessing_and_seeding(env_id):
    env = gym.make(env_id)
    assert env.observation_space.shape == (12, 64, 64) and env.action_space.n == 15
    first, _ = env.reset(seed=5)
    assert first.dtype == np.float32 and 0 <= first.min() and first.max() <= 1
    assert (first[:3] == first[9:]).all()  # the first RGB frame fills all four slots
    again, _ = env.reset(seed=5)
    other, _ = env.reset(seed=6)
    assert np.array_equal(first, again) and not np.array_equal(first, other)
    env.close()


def test_unknown_game_is_one_line():
    from synth.envs.procgen import ProcgenEnv

    with pytest.raises(ConfigError, match="Did you mean: `heist`"):
        ProcgenEnv("heists")
