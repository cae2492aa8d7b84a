"""One place to make environments by id, with clear errors for ids that do not exist.

MiniGrid ids may be written short: ``KeyCorridorS3R3`` means ``MiniGrid-KeyCorridorS3R3-v0``.
"""

from __future__ import annotations

import importlib
from typing import Any

import gymnasium as gym

from synth.errors import ConfigError, did_you_mean


def _register_all() -> None:
    importlib.import_module("minigrid")  # registers MiniGrid-* ids
    try:
        importlib.import_module("synth.envs")  # BrowserEnv and friends, when present
    except ModuleNotFoundError as exc:
        if exc.name not in ("synth.envs",):
            raise


def resolve_env_id(env_id: str) -> str:
    """Full registered id for ``env_id`` (short MiniGrid names accepted).

    Raises:
        ConfigError: Unknown id, with the closest registered one suggested.
    """
    _register_all()
    if env_id in gym.registry:
        return env_id
    long = f"MiniGrid-{env_id}-v0"
    if long in gym.registry:
        return long
    names = list(gym.registry)
    short = [n.removeprefix("MiniGrid-").removesuffix("-v0") for n in names if n.startswith("MiniGrid-")]
    hint = did_you_mean(env_id, names) or did_you_mean(env_id, short)
    raise ConfigError(f"unknown env id `{env_id}`.{hint} (MiniGrid ids look like "
                      "MiniGrid-KeyCorridorS3R3-v0 or KeyCorridorS3R3)")


def make_env(env_id: str, **kwargs: Any) -> gym.Env:
    """``gym.make`` with id resolution and a one-line error for bad ids."""
    return gym.make(resolve_env_id(env_id), **kwargs)
