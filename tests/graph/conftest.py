"""A tiny hand-made env whose traces can be worked out by hand."""

import gymnasium as gym
import numpy as np
import pytest


class CountingEnv(gym.Env):
    """Observation = step index; reward = 1 per step; terminates after ``length`` steps."""

    def __init__(self, length: int = 10, reward: float = 1.0):
        self.length = length
        self.reward = reward
        self.observation_space = gym.spaces.Box(0, 10_000, shape=(1,), dtype=np.float32)
        self.action_space = gym.spaces.Discrete(3)
        self.t = 0
        self.actions: list[int] = []

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        self.actions = []
        return np.array([0.0], dtype=np.float32), {}

    def step(self, action):
        self.actions.append(int(action))
        self.t += 1
        done = self.t >= self.length
        return np.array([self.t], dtype=np.float32), self.reward, done, False, {"is_success": done}


@pytest.fixture
def counting_env():
    return CountingEnv
