"""The ViZDoom scenarios (a real Doom engine): Gymnasium's checker, Table 5.7's preprocessing, seeding."""

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import synth.envs  # noqa: F401  (registers the ids)
from synth.envs.vizdoom import ACTIONS, VIZDOOM_IDS, downsample
from synth.errors import ConfigError


@pytest.mark.parametrize("env_id", list(VIZDOOM_IDS))
def test_check_env_without_warnings(env_id):
    env = gym.make(env_id)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
    env.close()
    assert [str(w.message) for w in caught] == []


@pytest.mark.parametrize("env_id", list(VIZDOOM_IDS))
def test_preprocessing_of_table_5_7(env_id):
    env = gym.make(env_id)
    assert env.observation_space.shape == (4, 84, 84) and env.observation_space.dtype == np.float32
    assert env.action_space.n == 8
    obs, _ = env.reset(seed=3)
    assert obs.min() >= 0 and obs.max() <= 1 and (obs[0] == obs[3]).all()  # the first frame fills the stack
    moved = [env.step(int(a))[0] for a in (3, 3, 1, 2)][-1]
    assert not (moved[0] == moved[3]).all()  # frames shift in as the player acts
    env.close()
    buttons = ACTIONS[VIZDOOM_IDS[env_id]]
    assert len({tuple(b) for b in buttons}) == 8  # eight distinct button combinations


def test_same_seed_same_episode():
    def episode(seed):
        env = gym.make("synth/VizdoomDefendTheCenter-v0")
        obs, _ = env.reset(seed=seed)
        frames, rewards = [obs], []
        for a in [7, 1, 5, 3, 2, 6] * 5:
            obs, r, terminated, truncated, _ = env.step(a)
            frames.append(obs)
            rewards.append(r)
        env.close()
        return np.stack(frames), rewards

    (f1, r1), (f2, r2) = episode(11), episode(11)
    assert np.array_equal(f1, f2) and r1 == r2


def test_downsample_averages_areas():
    frame = np.zeros((120, 160), np.uint8)
    frame[:60] = 255  # top half white
    small = downsample(frame)
    assert small.shape == (84, 84)
    assert small[:41].min() == 1.0 and small[43:].max() == 0.0


def test_unknown_scenario_is_one_line():
    from synth.envs.vizdoom import VizdoomEnv

    with pytest.raises(ConfigError, match="Did you mean: `basic`"):
        VizdoomEnv("basik")
