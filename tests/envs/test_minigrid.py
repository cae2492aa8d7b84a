"""MiniGrid as the teacher sees it, through the registered ids and through make_teacher_env."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import synth.envs  # noqa: F401  (registers the ids)
from synth.envs.minigrid import TEACHER_ENVS, make_teacher_env, resolve_env_id
from synth.errors import ConfigError


@pytest.mark.parametrize("name", sorted(TEACHER_ENVS))
def test_registered_teacher_view_is_what_the_teacher_sees(name):
    env = gym.make(f"synth/{name}-Egocentric-v0")
    check_env(env.unwrapped, skip_render_check=True)
    ours = make_teacher_env(name, TEACHER_ENVS[name])
    a, _ = env.reset(seed=3)
    b, _ = ours.reset(seed=3)
    assert a.shape == (7, 7, 3) and a.dtype == np.uint8
    np.testing.assert_array_equal(a, b)
    for action in (2, 0, 2, 1, 5):
        np.testing.assert_array_equal(env.step(action)[0], ours.step(action)[0])
    assert env.unwrapped.max_steps == TEACHER_ENVS[name]


def test_generic_teacher_view_takes_env_and_limit():
    env = gym.make("synth/MiniGrid-Egocentric-v0", env_id="FourRooms", t_max=7)
    env.reset(seed=0)
    truncated = False
    for _ in range(7):
        _, _, terminated, truncated, _ = env.step(0)  # turning never reaches the goal
    assert truncated and not terminated


def test_unknown_env_id_suggests_the_closest():
    with pytest.raises(ConfigError, match="Did you mean: `KeyCorridorS3R3`"):
        resolve_env_id("KeyCoridorS3R3")
