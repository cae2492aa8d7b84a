"""The env-family registry (issue 26): which plug-in an id gets, what it makes, what counts as success, and
the one-line refusals of envs no family takes."""

import re

import gymnasium as gym
import numpy as np
import pytest

from synth.envs import families
from synth.envs.families import (
    FAMILIES, EnvPlugin, ReturnThreshold, SuccessInfo, env_family, make_stage_env, positive_end, register_family,
)
from synth.envs.minigrid import ACTION_NAMES, CHANNELS, carried_object, regime_descriptors
from synth.errors import ConfigError


class Toy(gym.Env):
    """Box(2,) observations, Discrete(2) actions: action 1 ends the episode with reward 1."""

    observation_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
    action_space = gym.spaces.Discrete(2)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return np.zeros(2, np.float32), {}

    def step(self, action):
        return np.zeros(2, np.float32), float(action), bool(action), False, {}


if "synthtest/Toy-v0" not in gym.registry:
    gym.register("synthtest/Toy-v0", entry_point=f"{__name__}:Toy")


def test_minigrid_ids_get_minigrid_s_plug_in():
    plugin = env_family("KeyCorridorS3R1")
    assert (plugin.family, plugin.env_id, plugin.observation_shape) == ("minigrid", "MiniGrid-KeyCorridorS3R1-v0", (7, 7, 3))
    assert plugin.probe is carried_object and plugin.descriptors is regime_descriptors
    assert plugin.action_names == ACTION_NAMES and plugin.obs_names == CHANNELS
    assert plugin.success is positive_end and plugin.return_threshold is None
    env = plugin.make(60)
    assert env.observation_space.shape == (7, 7, 3) and env.unwrapped.max_steps == 60
    env.reset(seed=0)
    assert carried_object(env) == {"carrying": 0}


def test_cartpole_gets_the_gymnasium_family_with_its_reward_threshold():
    plugin = env_family("CartPole-v1")
    assert (plugin.family, plugin.observation_shape, plugin.n_actions) == ("gymnasium", (4,), 2)
    assert plugin.return_threshold == 475.0 and "475" in plugin.success_rule
    assert plugin.action_names == ("push left", "push right") and plugin.obs_names[2] == "pole angle"
    # CartPole's +1 per step: 475 steps balanced succeed, whether the pole then falls or time runs out
    assert plugin.success(False, 1.0, 500.0) and plugin.success(True, 1.0, 475.0)
    assert not plugin.success(True, 1.0, 474.0) and not plugin.success(False, 1.0, 100.0)


def test_the_gymnasium_env_is_cut_at_t_max_and_says_whether_it_succeeded():
    env = env_family("CartPole-v1").make(20)
    env.reset(seed=0)
    steps, info, done = 0, {}, False
    while not done:
        _, _, terminated, truncated, info = env.step(steps % 2)  # alternate pushes: balanced for 20 steps
        steps += 1
        done = terminated or truncated
    assert steps == 20 and truncated and info["is_success"] is False  # a return of 20 < 475
    assert make_stage_env("CartPole-v1", 20).spec.max_episode_steps == 20


def test_success_info_marks_the_last_step_only():
    env = SuccessInfo(gym.make("synthtest/Toy-v0"), ReturnThreshold(1.0))
    env.reset(seed=0)
    assert "is_success" not in env.step(0)[4]
    assert env.step(1)[4]["is_success"] is True
    env.reset(seed=0)
    assert SuccessInfo(env.env, positive_end).step(1)[4]["is_success"] is True


def test_an_env_no_family_takes_is_one_line_and_stages_fall_back_to_make_task_env():
    with pytest.raises(ConfigError, match=rf"^env_id: synthtest/Toy-v0 \(from {re.escape(__name__)}\) is not an "
                                          r"env the synthesis stages take: they take MiniGrid envs .*, gymnasium's "
                                          r"own envs with a Box observation and a Discrete action space"):
        env_family("synthtest/Toy-v0")
    assert isinstance(make_stage_env("synthtest/Toy-v0", None).unwrapped, Toy)  # a route 2 pool's env, as before
    with pytest.raises(ConfigError, match=r"^teacher\.env_id: MountainCarContinuous-v0 \(Box\(2,\) float32 "
                                          r"observations, Box\(-1\.0, 1\.0, \(1,\), float32\) actions\)"):
        env_family("MountainCarContinuous-v0", "teacher.env_id")


def test_a_family_of_one_s_own_joins_the_registry():
    def build(full, field_name):
        return EnvPlugin("toy", full, lambda env_id, t_max: gym.make(env_id, max_episode_steps=t_max), (2,), 2,
                         success=ReturnThreshold(1.0), return_threshold=1.0, action_names=("stay", "end"))

    register_family("toy", lambda entry: entry.startswith(f"{__name__}:"), build)
    try:
        plugin = env_family("synthtest/Toy-v0")
        assert plugin.family == "toy" and plugin.make(5).spec.max_episode_steps == 5
    finally:
        del FAMILIES["toy"]
        families.env_family.cache_clear()
    with pytest.raises(ConfigError):
        env_family("synthtest/Toy-v0")


def test_generic_descriptors_measure_each_regime():
    d = {"obs": np.array([[0.0, 1.0], [2.0, 3.0], [4.0, 5.0], [6.0, 7.0]], np.float32),
         "actions": np.array([0, 0, 1, 1]), "episode_length": np.array([4]), "episode_index": np.zeros(4, int),
         "step_index": np.arange(4)}
    rows = families.generic_descriptors(("l", "r"), ("x", "v"))(d, np.array([0, 0, 1, 1]), 2)
    # x: 0, 2, 4, 6 (mean 3, std sqrt(5)); the first regime's mean 1 lies 2 / sqrt(5) below, the second's above
    z = 2 / np.sqrt(5)
    assert rows == [{"dominant_actions": "l 100%", "x_z": pytest.approx(-z), "v_z": pytest.approx(-z),
                     "episode_phase_mean": 0.125},
                    {"dominant_actions": "r 100%", "x_z": pytest.approx(z), "v_z": pytest.approx(z),
                     "episode_phase_mean": 0.625}]


def test_vizdoom_basic_gets_its_family_and_the_other_scenarios_are_refused():
    plugin = env_family("synth/VizdoomBasic-v0")  # built from the module's constants: no engine started
    assert (plugin.family, plugin.observation_shape, plugin.n_actions) == ("vizdoom", (4, 84, 84), 8)
    assert plugin.channel_axis == 0 and plugin.obs_names == ("frame t-3", "frame t-2", "frame t-1", "frame t")
    assert plugin.action_names[:3] == ("noop", "attack", "move_right") and plugin.success is positive_end
    with pytest.raises(ConfigError, match=r"^env_id: synth/VizdoomDefendTheCenter-v0 is not an env the synthesis "
                                          r"stages take: of the ViZDoom scenarios only synth/VizdoomBasic-v0 has a "
                                          r"success"):
        env_family("synth/VizdoomDefendTheCenter-v0")
