"""Envs whose episode in progress a checkpoint holds as a few integers.

:class:`EpisodeReplay` records what a sub-env's episode in progress depends on, so that a checkpoint
holds an env's state as a few integers (:func:`episode_states`) and a resumed run rebuilds it exactly
(:func:`restore_episodes`), in whichever process holds the env (the teacher's vector env, the
graph trainer's steppers).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np


class EpisodeReplay(gym.Wrapper):
    """Records how the episode in progress began (its reset seed, or the env generator's state just
    before an unseeded reset) and the actions taken since: all a MiniGrid episode depends on, so
    :meth:`restore_episode` rebuilds the env (grid, agent, step count, generator, and every wrapper's
    count and sums, such as SB3's ``Monitor`` episode return) by resetting and replaying.

    Why a replay and not a pickle of the env: the checkpoint stays a file of integers that loads with
    ``weights_only=True`` or as JSON (no unpickling of arbitrary objects), and it is exact for any
    env whose dynamics are a function of its generator and the actions (:func:`replayable`).
    """

    def __init__(self, env: gym.Env):
        super().__init__(env)
        self._start: dict | None = None
        self._actions: list[int] = []

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        rng = self.env.unwrapped._np_random  # None before the first seeded reset: nothing to replay from
        self._start = ({"seed": int(seed)} if seed is not None else
                       {"rng": rng.bit_generator.state} if rng is not None else None)
        if self._start is not None and options:
            self._start["options"] = options
        self._actions = []
        return self.env.reset(seed=seed, options=options)

    def step(self, action):
        self._actions.append(int(action))
        return self.env.step(action)

    def episode_state(self) -> dict | None:
        """The episode in progress as plain values (``seed`` or ``rng``, ``options``, ``actions``), or
        None where it cannot be replayed (the env was never reset from a known state)."""
        return None if self._start is None else {**self._start, "actions": list(self._actions)}

    def restore_episode(self, state: dict):
        """Rebuild the episode ``state`` describes (from :meth:`episode_state`); its current observation."""
        options = state.get("options")
        if "seed" in state:
            obs, _ = self.reset(seed=state["seed"], options=options)
        else:
            gen = getattr(np.random, state["rng"]["bit_generator"])()
            gen.state = state["rng"]
            self.env.unwrapped._np_random = np.random.Generator(gen)
            obs, _ = self.reset(options=options)
        for action in state["actions"]:
            obs, *_ = self.step(action)
        return obs


def replayable(env: gym.Env) -> bool:
    """Whether :class:`EpisodeReplay` rebuilds ``env`` exactly: a MiniGrid env (its dynamics are its
    generator and the actions). Chromium, ViZDoom or Procgen keep state outside Python's reach."""
    from minigrid.minigrid_env import MiniGridEnv

    return isinstance(env.unwrapped, MiniGridEnv)


def episode_states(venv) -> list[dict] | None:
    """Every sub-env's :meth:`EpisodeReplay.episode_state`, fetched from the process holding it; None
    unless every sub-env is wrapped and replayable."""
    if not all(venv.env_is_wrapped(EpisodeReplay)):
        return None
    states = venv.env_method("episode_state")
    return None if any(s is None for s in states) else states


def restore_episodes(venv, states: list[dict], expected_obs: np.ndarray | None = None) -> None:
    """Rebuild every sub-env's episode from ``states`` (:func:`episode_states`), each in the process
    holding it; with ``expected_obs``, check that each replay ends at the checkpoint's observation.

    Raises:
        RuntimeError: a replay ended elsewhere (the env is not a function of its seed and actions).
    """
    if len(states) != venv.num_envs:
        raise RuntimeError(f"checkpoint holds {len(states)} env states for {venv.num_envs} envs")
    for i, state in enumerate(states):
        (obs,) = venv.env_method("restore_episode", state, indices=[i])
        if expected_obs is not None and not np.array_equal(obs, expected_obs[i]):
            raise RuntimeError(f"env {i} replayed its episode ({len(state['actions'])} actions) to another "
                               "observation than the checkpoint's: it cannot be resumed exactly")
    if hasattr(venv, "_reset_seeds"):  # the seeds set at construction were for a first reset it no longer needs
        venv._reset_seeds()
