"""Env families: what the synthesis stages know of an env beyond its spaces, chosen by its id.

The synthesis chain (teacher, rollouts, saliency, masking, regimes, distillation, fine-tuning,
evaluation) runs on any env a family here takes. A family gives the stages, for one env id
(:class:`EnvPlugin`):

* ``make(t_max)``: the env as the teacher and every later stage see it, its episodes cut at ``t_max``;
* ``success(terminated, last_reward, episode_return)``: whether an episode succeeded, and ``success_rule``
  saying so in words for the report;
* ``probe(env)``: privileged facts recorded beside each step of the rollouts (MiniGrid: what the agent
  carries), or None;
* ``descriptors(d, labels, k)``: measured descriptors of each regime for the regimes table, or None;
* ``action_names`` and ``obs_names`` (names along the observation's last axis) for tables and figures.

Registered families (:data:`FAMILIES`, keyed by name, tried in order on the id's Gymnasium entry point):

``minigrid``
    An env of the ``minigrid`` package, seen through its 7x7x3 egocentric view
    (:func:`synth.envs.minigrid.make_teacher_env`); success is MiniGrid's: the episode ends on a
    positive reward; descriptors from the view (key or door visible, door ahead, carrying).
``gymnasium``
    An env of the ``gymnasium`` package itself (classic control, Box2D, ...) with a ``Box`` observation
    and a ``Discrete`` action space, made by ``gym.make(id, max_episode_steps=t_max)``; success is the
    return reaching the id's registered ``reward_threshold`` where it has one (CartPole-v1: 475, the
    level Gymnasium calls solved), else MiniGrid's rule; generic descriptors (dominant actions, the mean
    of each observation component, the episode phase).

``vizdoom``
    ViZDoom basic (``synth/VizdoomBasic-v0``: 4 stacked 84x84 greyscale frames, channel first, 8 button
    combinations), ``gym.make(id, max_episode_steps=t_max)``, rewards scaled by 0.01
    (:data:`VIZDOOM_REWARD_SCALE`); success: the kill, which ends the episode on a positive reward
    (MiniGrid's rule); the other scenarios define no success and are refused.

Anything else (BrowserEnv, a Dict observation, continuous actions, ...) is refused with one
:class:`~synth.errors.ConfigError` line when the pipeline is loaded. A family of one's own joins with
:func:`register_family`.

>>> plugin = env_family("CartPole-v1")
>>> plugin.family, plugin.observation_shape, plugin.success(False, 1.0, 500.0), plugin.success(True, 1.0, 20.0)
('gymnasium', (4,), True, False)
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass, field

import gymnasium as gym
import numpy as np

from synth.errors import ConfigError

#: ``success(terminated, last_reward, episode_return) -> bool``.
SuccessRule = Callable[[bool, float, float], bool]
#: ``descriptors(rollout arrays, smoothed labels, k) -> one dict of measured values per regime``.
Descriptors = Callable[[dict[str, np.ndarray], np.ndarray, int], list[dict]]


def positive_end(terminated: bool, last_reward: float, episode_return: float) -> bool:
    """MiniGrid's success: the episode terminated on a positive reward (a truncated one failed)."""
    return bool(terminated and last_reward > 0)


@dataclass(frozen=True)
class EnvPlugin:
    """What the synthesis stages know of one env (see the module docstring)."""

    family: str
    """Name of the family that took the env (a key of :data:`FAMILIES`)."""
    env_id: str
    """The full registered id."""
    maker: Callable[[str, int], gym.Env]
    """``maker(env_id, t_max)``: the env as every stage sees it."""
    observation_shape: tuple[int, ...]
    """Shape of the observations the stages see."""
    n_actions: int
    """Size of the Discrete action space."""
    success: SuccessRule = positive_end
    """Whether an episode succeeded."""
    success_rule: str = "the episode ends on a positive reward"
    """The success rule in words (the report and the docs say it)."""
    return_threshold: float | None = None
    """The return at or above which an episode succeeded, where the rule is a return threshold."""
    probe: Callable[[gym.Env], dict[str, int]] | None = None
    """Privileged facts recorded beside each step of the rollouts, or None."""
    descriptors: Descriptors | None = None
    """Per-regime descriptors for the regimes table, or None."""
    action_names: tuple[str, ...] = field(default=())
    """A name per action."""
    obs_names: tuple[str, ...] = field(default=())
    """A name per index of the observation's channel axis (MiniGrid: object, colour, state)."""
    channel_axis: int = -1
    """The observation's channel axis (-1: the last, MiniGrid's and a vector's; 0: stacked frames first)."""

    def make(self, t_max: int) -> gym.Env:
        """The env as the teacher and every later stage see it, its episodes cut at ``t_max`` steps."""
        return self.maker(self.env_id, t_max)

    def make_fn(self, t_max: int) -> Callable[[], gym.Env]:
        """A function of no argument making :meth:`make`'s env (for vector envs and episode runners)."""
        return functools.partial(self.maker, self.env_id, t_max)


@dataclass(frozen=True)
class Family:
    """A family in the registry: which ids it takes and how it builds their plug-in."""

    name: str
    takes: Callable[[str], bool]
    """``takes(entry_point)``: whether the family takes an env registered with this entry point."""
    build: Callable[[str, str], EnvPlugin]
    """``build(full_id, field_name)``: the id's plug-in; a ConfigError line where its spaces do not fit."""


FAMILIES: dict[str, Family] = {}


def register_family(name: str, takes: Callable[[str], bool], build: Callable[[str, str], EnvPlugin]) -> None:
    """Add a family to :data:`FAMILIES` (tried after the families registered before it)."""
    FAMILIES[name] = Family(name, takes, build)
    env_family.cache_clear()


def _entry_point(full: str) -> str:
    entry = gym.spec(full).entry_point
    return entry if isinstance(entry, str) else f"{entry.__module__}:{entry.__qualname__}"


@functools.lru_cache(maxsize=None)
def env_family(env_id: str, field_name: str = "env_id") -> EnvPlugin:
    """The plug-in of ``env_id`` (short MiniGrid ids accepted), from the first family that takes it.

    Raises:
        ConfigError: One line: the id is unknown, no family takes it, or its spaces do not fit.
    """
    from synth.envs.minigrid import resolve_env_id

    full = resolve_env_id(env_id)
    entry = _entry_point(full)
    for family in FAMILIES.values():
        if family.takes(entry):
            return family.build(full, field_name)
    raise ConfigError(f"{field_name}: {env_id} (from {entry.split(':')[0]}) is not an env the synthesis stages "
                      f"take: they take {_taken()}; train a policy graph on any Box/Discrete env with synth.PPO "
                      "(docs/LIBRARY.md)")


def _taken() -> str:
    return ("MiniGrid envs (MiniGrid-<task>-v0 or <task>, e.g. KeyCorridorS3R1) through their 7x7x3 egocentric "
            "view, gymnasium's own envs with a Box observation and a Discrete action space (e.g. CartPole-v1) and "
            "ViZDoom basic (synth/VizdoomBasic-v0)")


def make_stage_env(env_id: str, t_max: int | None) -> gym.Env:
    """The env a stage runs a student or a teacher on: its family's (:meth:`EnvPlugin.make`, with the family's
    success rule), or, for an env no family takes (route 2's other ViZDoom scenarios and Procgen pools),
    :func:`synth.envs.makers.make_task_env`'s."""
    from synth.envs.makers import make_task_env

    try:
        plugin = env_family(env_id)
    except ConfigError:
        return make_task_env(env_id, t_max)
    return plugin.make(t_max)


def describe_spaces(obs: gym.Space, act: gym.Space) -> str:
    """``Box(4,) float32 observations, Discrete(2) actions``."""
    shape = f"{type(obs).__name__}{obs.shape} {obs.dtype}" if isinstance(obs, gym.spaces.Box) else str(obs)
    return f"{shape} observations, {act} actions"


# -- minigrid ---------------------------------------------------------------------------------------


def _minigrid_maker(env_id: str, t_max: int | None) -> gym.Env:
    from synth.envs.makers import make_task_env

    return make_task_env(env_id, t_max)  # make_teacher_env(env_id, t_max); no t_max: the chapter's limit


def _minigrid(full: str, field_name: str) -> EnvPlugin:
    from synth.envs.minigrid import ACTION_NAMES, CHANNELS, carried_object, regime_descriptors

    return EnvPlugin("minigrid", full, _minigrid_maker, (7, 7, 3), len(ACTION_NAMES), probe=carried_object,
                     descriptors=regime_descriptors, action_names=ACTION_NAMES, obs_names=CHANNELS)


register_family("minigrid", lambda entry: entry.startswith("minigrid."), _minigrid)


# -- gymnasium's own envs ---------------------------------------------------------------------------

#: Names of the actions and of the observation components of the gymnasium envs that document them.
NAMES: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "CartPole": (("push left", "push right"),
                 ("cart position", "cart velocity", "pole angle", "pole angular velocity")),
}


def _gymnasium_maker(env_id: str, t_max: int) -> gym.Env:
    return SuccessInfo(gym.make(env_id, max_episode_steps=t_max), env_family(env_id).success)


class ReturnThreshold:
    """Success as the episode's return reaching ``threshold`` (a picklable rule)."""

    def __init__(self, threshold: float):
        self.threshold = float(threshold)

    def __call__(self, terminated: bool, last_reward: float, episode_return: float) -> bool:
        return bool(episode_return >= self.threshold)


def _gymnasium(full: str, field_name: str) -> EnvPlugin:
    env = gym.make(full)
    obs, act = env.observation_space, env.action_space
    env.close()
    if not isinstance(obs, gym.spaces.Box) or not isinstance(act, gym.spaces.Discrete):
        raise ConfigError(f"{field_name}: {full} ({describe_spaces(obs, act)}) is not an env the synthesis stages "
                          "take: they need a Box observation and a Discrete action space")
    actions, components = NAMES.get(full.split("-v")[0], ((), ()))
    n = int(act.n)
    actions = actions or tuple(f"a{i}" for i in range(n))
    components = components or (tuple(f"x{i}" for i in range(obs.shape[-1])) if obs.shape else ())
    threshold = gym.spec(full).reward_threshold
    if threshold is None:
        success, rule = positive_end, "the episode ends on a positive reward"
    else:
        success, rule = ReturnThreshold(threshold), f"the episode's return reaches {threshold:g} (its reward_threshold)"
    return EnvPlugin("gymnasium", full, _gymnasium_maker, tuple(obs.shape), n, success=success, success_rule=rule,
                     return_threshold=threshold, descriptors=generic_descriptors(actions, components),
                     action_names=actions, obs_names=components)


register_family("gymnasium", lambda entry: entry.startswith("gymnasium."), _gymnasium)


# -- ViZDoom basic ----------------------------------------------------------------------------------


#: ViZDoom basic's rewards (+101 for the kill, -1 a tic, -5 a missed shot) as the chain sees them: scaled by
#: 0.01, as route 2's ViZDoom pipelines train on them, so that the value head's loss does not swamp PPO's.
VIZDOOM_REWARD_SCALE = 0.01


def _vizdoom_maker(env_id: str, t_max: int) -> gym.Env:
    env = gym.make(env_id, max_episode_steps=t_max, reward_scale=VIZDOOM_REWARD_SCALE)
    return SuccessInfo(env, positive_end)


def _vizdoom(full: str, field_name: str) -> EnvPlugin:
    from synth.envs.vizdoom import ACTIONS, BUTTONS, FRAME, STACK, VIZDOOM_IDS

    scenario = VIZDOOM_IDS.get(full)
    if scenario != "basic":
        raise ConfigError(f"{field_name}: {full} is not an env the synthesis stages take: of the ViZDoom scenarios "
                          "only synth/VizdoomBasic-v0 has a success (the kill ends its episode on a positive reward)")
    names = tuple("+".join(b.lower() for b, on in zip(BUTTONS[scenario], combo) if on) or "noop"
                  for combo in ACTIONS[scenario])
    frames = tuple(f"frame t-{STACK - 1 - i}" if i < STACK - 1 else "frame t" for i in range(STACK))
    return EnvPlugin("vizdoom", full, _vizdoom_maker, (STACK, FRAME, FRAME), len(names),
                     success_rule="the kill ends the episode (terminated on a positive reward)",
                     descriptors=generic_descriptors(names, ()), action_names=names, obs_names=frames,
                     channel_axis=0)


register_family("vizdoom", lambda entry: entry.startswith("synth.envs.vizdoom:"), _vizdoom)


class SuccessInfo(gym.Wrapper):
    """Sets ``info["is_success"]`` at each episode's last step by a family's rule, where the executor and the
    evaluations read success (without it they count a positive return as one)."""

    def __init__(self, env: gym.Env, success: SuccessRule):
        super().__init__(env)
        self._success, self._return = success, 0.0

    def reset(self, **kwargs):
        self._return = 0.0
        return self.env.reset(**kwargs)

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._return += float(reward)
        if terminated or truncated:
            info = {**info, "is_success": self._success(bool(terminated), float(reward), self._return)}
        return obs, reward, terminated, truncated, info


def generic_descriptors(action_names: tuple[str, ...], obs_names: tuple[str, ...]) -> Descriptors:
    """Descriptors any env has: the two commonest actions, each observation component's mean over the regime in
    standard deviations of that component over all frames (``<name>_z``, vector observations of at most 8
    components: a regime of the pole leaning right has a positive ``pole_angle_z``, whatever the units) and
    where in its episode a regime's frames lie."""

    def describe(d: dict[str, np.ndarray], labels: np.ndarray, k: int) -> list[dict]:
        obs, actions = d["obs"], d["actions"]
        lengths = np.maximum(d["episode_length"][d["episode_index"]], 1)
        phase = d["step_index"] / lengths
        vector = obs.ndim == 2 and obs.shape[1] <= 8
        if vector:
            z = (obs - obs.mean(axis=0)) / np.maximum(obs.std(axis=0), 1e-12)
        rows = []
        for r in range(k):
            m = labels == r
            counts = np.bincount(actions[m], minlength=len(action_names))
            total = max(counts.sum(), 1)
            row = {"dominant_actions": " / ".join(f"{action_names[a]} {100 * counts[a] / total:.0f}%"
                                                  for a in np.argsort(-counts)[:2] if counts[a])}
            if vector:
                row.update({f"{name.replace(' ', '_')}_z": float(z[m, i].mean()) if m.any() else 0.0
                            for i, name in enumerate(obs_names)})
            row["episode_phase_mean"] = float(phase[m].mean()) if m.any() else 0.0
            rows.append(row)
        return rows

    return describe
