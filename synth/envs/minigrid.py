"""MiniGrid as the teacher sees it, and one place to make any environment by id.

MiniGrid ids may be written short: ``KeyCorridorS3R3`` means ``MiniGrid-KeyCorridorS3R3-v0``;
an unknown id is one :class:`~synth.errors.ConfigError` line with the closest registered id.

## Teacher view (``synth/MiniGrid-Egocentric-v0`` and the named variants below)

The MiniGrid env wrapped in :class:`EgocentricImage`, with MiniGrid's own ``max_steps`` set to
the teacher's episode limit ``t_max``: exactly what the teacher, the students and the
fine-tuning stages see.

### Action Space
MiniGrid's ``Discrete(7)``: left, right, forward, pickup, drop, toggle, done.

### Observation Space
``Box(0, CHANNEL_MAX, (7, 7, 3), uint8)``: the egocentric 7x7 view, one (object, colour,
state) code triple per cell, indexed ``[x, y, channel]`` as MiniGrid encodes it.

### Rewards
MiniGrid's: ``1 - 0.9 * (step_count / max_steps)`` on success, else 0.

### Termination
Terminated on success (or on failure where the task has one); truncated at ``t_max`` steps.

### Registered Configurations
``synth/MiniGrid-Egocentric-v0`` (``env_id`` and ``t_max`` as kwargs) and, at the chapter's
``t_max``, ``synth/<name>-Egocentric-v0`` for each of :data:`TEACHER_ENVS`:

>>> import gymnasium as gym, synth.envs
>>> gym.make("synth/KeyCorridorS3R3-Egocentric-v0").observation_space.shape
(7, 7, 3)
>>> env = gym.make("synth/MiniGrid-Egocentric-v0", env_id="FourRooms", t_max=100)
"""

from __future__ import annotations

import importlib
import operator
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from minigrid.core.constants import COLOR_TO_IDX, OBJECT_TO_IDX, STATE_TO_IDX

from synth.envs.minigrid_view import use_numpy_view
from synth.errors import ConfigError, did_you_mean


def _register_all() -> None:
    importlib.import_module("minigrid")  # registers MiniGrid-* ids
    importlib.import_module("synth.envs")  # the teacher view, BrowserEnv and friends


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
    # a short name gets a short suggestion (not the BabyAI twin of the MiniGrid env)
    first, second = (short, names) if "-v" not in env_id else (names, short)
    hint = did_you_mean(env_id, first) or did_you_mean(env_id, second)
    raise ConfigError(f"unknown env id `{env_id}`.{hint} (MiniGrid ids look like "
                      "MiniGrid-KeyCorridorS3R3-v0 or KeyCorridorS3R3)")


def make_env(env_id: str, **kwargs: Any) -> gym.Env:
    """``gym.make`` with id resolution and a one-line error for bad ids."""
    return gym.make(resolve_env_id(env_id), **kwargs)


#: Largest code per channel of MiniGrid's image encoding (object, colour, door state).
CHANNEL_MAX = (max(OBJECT_TO_IDX.values()), max(COLOR_TO_IDX.values()), max(STATE_TO_IDX.values()))


class EgocentricImage(gym.ObservationWrapper, gym.utils.RecordConstructorArgs):
    """MiniGrid's egocentric ``image`` alone, as uint8 codes bounded per channel.

    Unlike minigrid's ``ImgObsWrapper`` (bounds 0..255) the space is not an SB3 "image
    space", so SB3 feeds the codes to the network unchanged, in the ``(7, 7, 3)`` layout.

    With ``numpy_view`` (the default) the MiniGrid env builds its view with
    :class:`synth.envs.minigrid_view.NumpyView`: the same bytes as MiniGrid's ``gen_obs``, an env step
    about three times faster (``bench/bench_minigrid_view.py``); False keeps MiniGrid's own.
    """

    def __init__(self, env: gym.Env, numpy_view: bool = True):
        gym.utils.RecordConstructorArgs.__init__(self, numpy_view=numpy_view)
        gym.ObservationWrapper.__init__(self, env)
        if numpy_view:
            use_numpy_view(env)
        shape = env.observation_space["image"].shape
        high = np.broadcast_to(np.array(CHANNEL_MAX, dtype=np.uint8), shape).copy()
        self.observation_space = spaces.Box(low=0, high=high, shape=shape, dtype=np.uint8)

    def step(self, action):
        # MiniGrid compares the action with its IntEnum (``action == self.actions.left``). With a numpy
        # integer there, numpy looks up special attributes on the enum and clears whatever that raised
        # (numpy/numpy#20596), a KeyboardInterrupt included: a Ctrl-C landing there was lost (1 in 12
        # in tests/teacher/test_vec_env.py's Ctrl-C test). A Python int compares without numpy.
        return super().step(operator.index(action))

    def observation(self, observation):
        return observation["image"]


def make_teacher_env(env_id: str, t_max: int) -> gym.Env:
    """The env a teacher trains and is evaluated on: ``env_id`` with ``max_steps=t_max``.

    >>> make_teacher_env("KeyCorridorS3R1", 200).observation_space.shape
    (7, 7, 3)
    """
    return EgocentricImage(make_env(env_id, max_steps=t_max))


#: The chapter's MiniGrid envs (and the quick pipeline's) with the episode limit used for them.
TEACHER_ENVS: dict[str, int] = {
    "KeyCorridorS3R1": 200,
    "KeyCorridorS3R3": 200,
    "FourRooms": 300,
    "Unlock": 500,
    "UnlockPickup": 500,
    "MemoryS13": 200,
}


def register_teacher_envs() -> list[str]:
    """Register the teacher's view as Gymnasium ids (idempotent); returns the ids."""
    ids = {"synth/MiniGrid-Egocentric-v0": {}}
    ids.update({f"synth/{name}-Egocentric-v0": {"env_id": name, "t_max": t_max}
                for name, t_max in TEACHER_ENVS.items()})
    for env_id, kwargs in ids.items():
        if env_id not in gym.registry:
            # MiniGrid reports truncation itself (max_steps = t_max): no TimeLimit on top
            gym.register(id=env_id, entry_point="synth.envs.minigrid:make_teacher_env", kwargs=kwargs)
    return list(ids)


# -- the synthesis stages' MiniGrid plug-in (synth.envs.families) ------------------------------------

#: MiniGrid's actions, in the order of its ``Discrete(7)``.
ACTION_NAMES = ("left", "right", "forward", "pickup", "drop", "toggle", "done")
#: The egocentric view's channels (its last axis).
CHANNELS = ("object", "colour", "state")
DOOR, KEY = OBJECT_TO_IDX["door"], OBJECT_TO_IDX["key"]
FRONT_CELL = (3, 5)  # the cell in front of the agent in the 7x7 egocentric view


def carried_object(env: gym.Env) -> dict[str, int]:
    """The object index the agent carries (0 when empty): marks phases such as "has the key"."""
    carrying = env.unwrapped.carrying
    return {"carrying": OBJECT_TO_IDX[carrying.type] if carrying is not None else 0}


def regime_descriptors(d: dict[str, np.ndarray], labels: np.ndarray, k: int) -> list[dict]:
    """Measured descriptors per regime, from the stored rollouts (no hand-typed interpretation): the two
    commonest actions, how often the agent carries something, sees the key or a door, faces a door, and
    where in its episode the regime's frames lie."""
    obs, actions = d["obs"], d["actions"]
    objects = obs[..., 0]
    key_visible = (objects == KEY).any(axis=(1, 2))
    door_visible = (objects == DOOR).any(axis=(1, 2))
    door_ahead = objects[:, FRONT_CELL[0], FRONT_CELL[1]] == DOOR
    carrying = d["carrying"] != 0 if "carrying" in d else np.zeros(len(obs), bool)
    lengths = np.maximum(d["episode_length"][d["episode_index"]], 1) if "episode_index" in d else None
    phase = d["step_index"] / lengths if lengths is not None else np.zeros(len(obs))
    rows = []
    for r in range(k):
        m = labels == r
        counts = np.bincount(actions[m], minlength=len(ACTION_NAMES)) if m.any() else np.zeros(len(ACTION_NAMES))
        top = np.argsort(-counts)[:2]
        total = max(counts.sum(), 1)
        rows.append({
            "dominant_actions": " / ".join(f"{ACTION_NAMES[a]} {100 * counts[a] / total:.0f}%" for a in top if counts[a]),
            "carrying_pct": 100 * float(carrying[m].mean()) if m.any() else 0.0,
            "key_visible_pct": 100 * float(key_visible[m].mean()) if m.any() else 0.0,
            "door_visible_pct": 100 * float(door_visible[m].mean()) if m.any() else 0.0,
            "door_ahead_pct": 100 * float(door_ahead[m].mean()) if m.any() else 0.0,
            "episode_phase_mean": float(phase[m].mean()) if m.any() else 0.0,
        })
    return rows
