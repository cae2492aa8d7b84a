"""ViZDoom scenarios as Section 5.7 preprocesses them (Table 5.7), registered with Gymnasium.

Needs the optional extra: ``pip install -e ".[vizdoom]"`` (``vizdoom`` 1.3.2 ships its scenarios).

## Description
A real Doom engine (ViZDoom) running one of its bundled scenarios off screen, greyscale, with a
fixed action repeat. The agent sees the last four frames, each downsampled to 84x84.

## Action Space
``Discrete(8)``: eight combinations of the scenario's buttons (:data:`ACTIONS`). The three-button
scenarios use every combination of their buttons (2**3 = 8, no-op included); deadly_corridor picks
eight of its seven buttons' combinations (no-op, left, right, attack, forward, turn left, turn right,
forward + attack).

## Observation Space
``Box(0, 1, (4, 84, 84), float32)``: the last 4 greyscale frames in [0, 1], oldest first, channel
first (the chapter's CNN reads them as 4 channels). After a reset every slot holds the first frame.

## Rewards
The scenario's own (its ``.cfg``): basic +101 for the kill, -1 per tic, -5 per missed shot;
deadly_corridor the change in distance to the vest, -100 on death; health_gathering +1 per tic
alive; defend_the_center +1 per kill, -1 on death. Summed over the repeated tics of a step and
multiplied by ``reward_scale``.

## Termination
Terminated when the player dies or the scenario's goal ends the episode before its timeout;
truncated at the scenario's ``episode_timeout`` (tics; a step is ``frame_skip`` tics).

## Registered Configurations
``synth/VizdoomBasic-v0``, ``synth/VizdoomDeadlyCorridor-v0``, ``synth/VizdoomHealthGathering-v0``,
``synth/VizdoomDefendTheCenter-v0`` (kwargs: ``frame_skip``, ``reward_scale``).
"""

from __future__ import annotations

import itertools
import os
import tempfile
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from synth.errors import ConfigError, did_you_mean

FRAME, STACK = 84, 4

#: Buttons of each scenario, in the order the action combinations index them.
BUTTONS: dict[str, tuple[str, ...]] = {
    "basic": ("MOVE_LEFT", "MOVE_RIGHT", "ATTACK"),
    "deadly_corridor": ("MOVE_LEFT", "MOVE_RIGHT", "ATTACK", "MOVE_FORWARD", "TURN_LEFT", "TURN_RIGHT"),
    "health_gathering": ("TURN_LEFT", "TURN_RIGHT", "MOVE_FORWARD"),
    "defend_the_center": ("TURN_LEFT", "TURN_RIGHT", "ATTACK"),
}


def _combinations(n: int) -> list[list[int]]:
    return [list(c) for c in itertools.product((0, 1), repeat=n)]


#: The 8 discrete actions of each scenario, as button vectors (Table 5.7: 8 discrete combinations).
ACTIONS: dict[str, list[list[int]]] = {
    "basic": _combinations(3),
    "health_gathering": _combinations(3),
    "defend_the_center": _combinations(3),
    "deadly_corridor": [[0, 0, 0, 0, 0, 0], [1, 0, 0, 0, 0, 0], [0, 1, 0, 0, 0, 0], [0, 0, 1, 0, 0, 0],
                        [0, 0, 0, 1, 0, 0], [0, 0, 0, 0, 1, 0], [0, 0, 0, 0, 0, 1], [0, 0, 1, 1, 0, 0]],
}

#: Registered id -> scenario.
VIZDOOM_IDS = {
    "synth/VizdoomBasic-v0": "basic",
    "synth/VizdoomDeadlyCorridor-v0": "deadly_corridor",
    "synth/VizdoomHealthGathering-v0": "health_gathering",
    "synth/VizdoomDefendTheCenter-v0": "defend_the_center",
}


def _vizdoom():
    try:
        import vizdoom
    except ImportError as exc:
        raise ConfigError("ViZDoom envs need the optional extra: pip install -e \".[vizdoom]\"") from exc
    return vizdoom


def downsample(frame: np.ndarray, size: int = FRAME) -> np.ndarray:
    """A ``(H, W)`` uint8 greyscale frame area-averaged to ``(size, size)`` float32 in [0, 1].

    >>> downsample(np.full((120, 160), 255, np.uint8)).shape, float(downsample(np.full((120, 160), 255, np.uint8)).max())
    ((84, 84), 1.0)
    """
    h, w = frame.shape
    rows = np.linspace(0, h, size + 1).astype(int)
    cols = np.linspace(0, w, size + 1).astype(int)
    sums = np.add.reduceat(np.add.reduceat(frame.astype(np.float32), rows[:-1], axis=0), cols[:-1], axis=1)
    counts = np.outer(np.diff(rows), np.diff(cols))
    return (sums / counts / 255.0).astype(np.float32)


class VizdoomEnv(gym.Env):
    """One ViZDoom scenario, off screen, greyscale, 4 stacked 84x84 frames, 8 discrete actions.

    Args:
        scenario: ``basic``, ``deadly_corridor``, ``health_gathering`` or ``defend_the_center``.
        frame_skip: Tics each action is repeated for (rewards summed).
        reward_scale: Factor on the scenario's reward.
        render_mode: ``rgb_array`` returns the last greyscale frame as RGB.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 35}

    def __init__(self, scenario: str = "basic", frame_skip: int = 4, reward_scale: float = 1.0,
                 render_mode: str | None = None):
        if scenario not in BUTTONS:
            raise ConfigError(f"unknown ViZDoom scenario `{scenario}`.{did_you_mean(scenario, BUTTONS)} "
                              f"Scenarios: {', '.join(BUTTONS)}")
        if frame_skip < 1:
            raise ConfigError(f"frame_skip: expected a positive integer, got {frame_skip}")
        vzd = _vizdoom()
        self.scenario, self.frame_skip, self.reward_scale, self.render_mode = scenario, frame_skip, reward_scale, render_mode
        game = vzd.DoomGame()
        game.load_config(os.path.join(vzd.scenarios_path, f"{scenario}.cfg"))
        # the engine writes its own settings file; keep it out of the working directory
        game.set_doom_config_path(os.path.join(tempfile.gettempdir(), "synth_vizdoom.ini"))
        game.set_window_visible(False)
        game.set_sound_enabled(False)
        game.set_screen_format(vzd.ScreenFormat.GRAY8)
        game.set_screen_resolution(vzd.ScreenResolution.RES_160X120)
        game.set_mode(vzd.Mode.PLAYER)
        game.set_available_buttons([getattr(vzd.Button, b) for b in BUTTONS[scenario]])
        game.set_available_game_variables([])
        game.init()
        self.game = game
        self._actions = ACTIONS[scenario]
        self.action_space = spaces.Discrete(len(self._actions))
        self.observation_space = spaces.Box(0.0, 1.0, (STACK, FRAME, FRAME), np.float32)
        self._frames = np.zeros((STACK, FRAME, FRAME), np.float32)
        self._last = np.zeros((120, 160), np.uint8)

    def _grab(self) -> np.ndarray:
        state = self.game.get_state()
        if state is not None:  # None once the episode has finished: keep the last frame
            self._last = state.screen_buffer
        return downsample(self._last)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self.game.set_seed(int(seed) % (2 ** 31))
        elif self.np_random is not None:
            self.game.set_seed(int(self.np_random.integers(2 ** 31)))
        self.game.new_episode()
        self._frames[:] = self._grab()[None]
        return self._frames.copy(), {}

    def step(self, action):
        if not self.action_space.contains(action):
            raise ValueError(f"action: expected an int in [0, {self.action_space.n}), got {action!r}")
        reward = self.game.make_action(self._actions[int(action)], self.frame_skip) * self.reward_scale
        finished = self.game.is_episode_finished()
        timed_out = finished and self.game.get_episode_time() >= self.game.get_episode_timeout() - 1
        self._frames[:-1] = self._frames[1:]
        self._frames[-1] = self._grab()
        terminated = bool(finished and not timed_out)
        return self._frames.copy(), float(reward), terminated, bool(finished and timed_out), {}

    def render(self):
        if self.render_mode == "rgb_array":
            return np.repeat(self._last[..., None], 3, axis=-1)
        return None

    def close(self):
        if getattr(self, "game", None) is not None:
            self.game.close()
            self.game = None


def register_vizdoom_envs() -> list[str]:
    """Register the four scenarios (idempotent; the engine is imported only when one is made)."""
    for env_id, scenario in VIZDOOM_IDS.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point="synth.envs.vizdoom:VizdoomEnv", kwargs={"scenario": scenario})
    return list(VIZDOOM_IDS)
