"""Procgen heist and coinrun as Section 5.7 preprocesses them (Table 5.7), a Gymnasium adapter over gym3.

``procgen`` has no cp311 wheel; ``procgen2`` 0.10.7 has one but pins numpy<2 and old gym. Its
compiled game library is loaded through cffi and never touches numpy's C API, so it runs with the
project's numpy 2 once installed without its stale pins: ``make procgen`` (``pip install --no-deps``
of procgen2, gym3, gym, gym-notices, cffi, pycparser, imageio at the versions in constraints.txt).
This module talks to ``procgen.ProcgenGym3Env`` only (gym3's API), never to old gym.

## Description
One procedurally generated level per episode from Procgen's default distribution
(``distribution_mode="hard"``, unlimited levels); reset with a seed picks the level stream.

## Action Space
``Discrete(15)``: Procgen's full action set.

## Observation Space
``Box(0, 1, (12, 64, 64), float32)``: the last 4 RGB frames (64x64) in [0, 1], oldest first,
channel first (4 frames x 3 channels). After a reset every slot holds the first frame.

## Rewards
The game's: coinrun 10 for the coin; heist 10 for the gem.

## Termination
Terminated when gym3 reports a new episode (the level was finished, the agent died, or the game's
own step limit ran out, which gym3 does not tell apart); the frame returned then is the last one seen.
Each reset makes a fresh gym3 game seeded from the env's RNG (gym3 has no reset).

## Registered Configurations
``synth/ProcgenHeist-v0``, ``synth/ProcgenCoinrun-v0`` (kwargs: ``distribution_mode``).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from synth.errors import ConfigError, did_you_mean

GAMES = ("heist", "coinrun")
PROCGEN_IDS = {"synth/ProcgenHeist-v0": "heist", "synth/ProcgenCoinrun-v0": "coinrun"}
STACK, SIZE = 4, 64


def _procgen():
    try:
        from procgen import ProcgenGym3Env
    except ImportError as exc:
        raise ConfigError("Procgen envs need procgen2 installed without its stale pins: make procgen") from exc
    return ProcgenGym3Env


class ProcgenEnv(gym.Env):
    """One Procgen game through gym3, 4 stacked 64x64 RGB frames in [0, 1], channel first.

    Args:
        game: ``heist`` or ``coinrun``.
        distribution_mode: Procgen's level distribution (``hard`` is its default).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 15}

    def __init__(self, game: str = "coinrun", distribution_mode: str = "hard", render_mode: str | None = None):
        if game not in GAMES:
            raise ConfigError(f"unknown Procgen game `{game}`.{did_you_mean(game, GAMES)} Games: {', '.join(GAMES)}")
        self._make = _procgen()
        self.game, self.distribution_mode, self.render_mode = game, distribution_mode, render_mode
        self.action_space = spaces.Discrete(15)
        self.observation_space = spaces.Box(0.0, 1.0, (3 * STACK, SIZE, SIZE), np.float32)
        self._frames = np.zeros((3 * STACK, SIZE, SIZE), np.float32)
        self._last = np.zeros((SIZE, SIZE, 3), np.uint8)
        self._env = None

    def _frame(self, obs) -> np.ndarray:
        self._last = obs["rgb"][0]
        return self._last.transpose(2, 0, 1).astype(np.float32) / 255.0

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        # gym3 has no reset: each episode gets a fresh game whose level seed comes from the env's RNG
        self.close()
        self._env = self._make(num=1, env_name=self.game, distribution_mode=self.distribution_mode,
                               num_levels=0, start_level=0, rand_seed=int(self.np_random.integers(2 ** 31 - 1)))
        _, obs, _ = self._env.observe()
        self._frames[:] = np.tile(self._frame(obs), (STACK, 1, 1))
        return self._frames.copy(), {}

    def step(self, action):
        if not self.action_space.contains(action):
            raise ValueError(f"action: expected an int in [0, 15), got {action!r}")
        self._env.act(np.array([int(action)]))
        reward, obs, first = self._env.observe()
        if not first[0]:
            self._frames[:-3] = self._frames[3:]
            self._frames[-3:] = self._frame(obs)
        return self._frames.copy(), float(reward[0]), bool(first[0]), False, {}

    def render(self):
        return self._last.copy() if self.render_mode == "rgb_array" else None

    def close(self):
        if self._env is not None:
            if hasattr(self._env, "close"):
                self._env.close()
            self._env = None


def register_procgen_envs() -> list[str]:
    """Register heist and coinrun (idempotent; procgen is imported only when one is made)."""
    for env_id, game in PROCGEN_IDS.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point="synth.envs.procgen:ProcgenEnv", kwargs={"game": game})
    return list(PROCGEN_IDS)
