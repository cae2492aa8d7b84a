"""The env a stage trains and evaluates an agent on, from its id alone."""

from __future__ import annotations

import gymnasium as gym


def make_task_env(env_id: str, t_max: int | None, reward_scale: float = 1.0) -> gym.Env:
    """MiniGrid ids as the teacher sees them (egocentric codes, ``t_max`` or the chapter's limit);
    any other registered id (``synth/VizdoomBasic-v0``) through ``gym.make``. ``reward_scale`` multiplies
    every reward (training envs only: evaluations report returns in the env's own units)."""
    from synth.envs.minigrid import TEACHER_ENVS, EgocentricImage, make_env, make_teacher_env, resolve_env_id

    full = resolve_env_id(env_id)
    if not full.startswith("MiniGrid-"):
        env = gym.make(full)
    else:
        short = full.removeprefix("MiniGrid-").removesuffix("-v0")
        limit = t_max or TEACHER_ENVS.get(short)
        env = make_teacher_env(full, limit) if limit else EgocentricImage(make_env(full))
    if reward_scale != 1.0:
        env = gym.wrappers.TransformReward(env, lambda r: r * reward_scale)
    return env
