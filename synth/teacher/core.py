"""The teacher pi_T: observation wrapper, the paper's networks, and batched episode rollouts.

No paths and no prints here: the stage functions in :mod:`synth.teacher.stage` do the I/O.

The teacher sees MiniGrid's 7x7x3 egocentric image (object, colour, state index per cell,
indexed ``[x, y, channel]`` as MiniGrid encodes it). :class:`synth.envs.minigrid.EgocentricImage` keeps the raw
integer codes with tight bounds, so SB3 neither transposes nor divides them by 255: the
policy's input is exactly the observation, and a saliency map has the observation's shape.
Another env family's env (:mod:`synth.envs.families`: CartPole's 4-vector) is seen as it is, and
its family says what counts as a successful episode.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn

from synth import numerics
from synth.envs.families import SuccessRule, env_family, positive_end

HIDDEN_DIM = 64
"""Width of the teacher's last hidden layer (the "64-unit layer" stored in D)."""
#: Offsets of the episode seeds of each use of the target env, so they never overlap.
VALIDATION_SEED, EVALUATION_SEED, HELD_OUT_SEED = 1_000_000, 2_000_000, 3_000_000


class PaperCNN(BaseFeaturesExtractor):
    """The paper's KeyCorridor encoder: conv 16 2x2, conv 32 2x2, fc 64 (ReLU after each).

    Takes ``(N, 7, 7, 3)`` observations (channels last, as MiniGrid gives them) and returns
    the 64-unit hidden layer; the 7-action head and the value head are linear on top of it.
    """

    def __init__(self, observation_space: spaces.Box, features_dim: int = HIDDEN_DIM):
        super().__init__(observation_space, features_dim)
        height, width, channels = observation_space.shape
        self.conv = nn.Sequential(
            nn.Conv2d(channels, 16, kernel_size=2), nn.ReLU(),
            nn.Conv2d(16, 32, kernel_size=2), nn.ReLU(),
            nn.Flatten(),
        )
        self.fc = nn.Sequential(nn.Linear(32 * (height - 2) * (width - 2), features_dim), nn.ReLU())

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        return self.fc(self.conv(observations.permute(0, 3, 1, 2)))


class MemorylessMLP(BaseFeaturesExtractor):
    """The memoryless MLP teacher of MemoryS13: flatten, fc 64, fc 64 (ReLU after each)."""

    def __init__(self, observation_space: spaces.Box, features_dim: int = HIDDEN_DIM):
        super().__init__(observation_space, features_dim)
        size = int(np.prod(observation_space.shape))
        self.net = nn.Sequential(nn.Flatten(), nn.Linear(size, 64), nn.ReLU(),
                                 nn.Linear(64, features_dim), nn.ReLU())

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        return self.net(observations)


class NatureCNN(BaseFeaturesExtractor):
    """The chapter's pixel CNN (Section 5.7) as a teacher's extractor: conv 32 8x8 s4, conv 64 4x4 s2, conv 64
    3x3 s1, fc 256 (ReLU after each) on channel-first frames in [0, 1], the layer layout of
    :class:`synth.nets.policy.NatureEncoder` (a router's shared encoder loads it)."""

    def __init__(self, observation_space: spaces.Box, features_dim: int = 256):
        super().__init__(observation_space, features_dim)
        self.conv = nn.Sequential(nn.Conv2d(observation_space.shape[0], 32, 8, stride=4), nn.ReLU(),
                                  nn.Conv2d(32, 64, 4, stride=2), nn.ReLU(),
                                  nn.Conv2d(64, 64, 3, stride=1), nn.ReLU(), nn.Flatten())
        with torch.no_grad():
            flat = self.conv(torch.zeros(1, *observation_space.shape)).shape[1]
        self.fc = nn.Sequential(nn.Linear(flat, features_dim), nn.ReLU())

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        return self.fc(self.conv(observations))


@contextmanager
def torch_threads(n: int) -> Iterator[None]:
    """Run torch with ``n`` intra-op threads, restoring the previous count afterwards.

    The teacher's networks are tiny: one thread is fastest, and on a shared machine extra
    threads spin against other processes (20x slower per forward pass, measured here).
    """
    previous = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(previous)


def policy_kwargs(architecture: str) -> dict:
    """SB3 ``policy_kwargs`` for ``"cnn"``, ``"mlp"`` or ``"nature"``: our extractor, linear heads on its units,
    and SB3's Adam (its ``eps=1e-5``) on the fused step, which rounds alike on every vendor's CPU (synth/numerics.py)."""
    extractor = {"cnn": PaperCNN, "mlp": MemorylessMLP, "nature": NatureCNN}[architecture]
    return {"features_extractor_class": extractor, "net_arch": [], "normalize_images": False,
            "optimizer_kwargs": {"eps": 1e-5, **numerics.ADAM_STEP}}


def spaces_mismatch(model_obs: spaces.Space, model_act: spaces.Space, env_obs: spaces.Space,
                    env_act: spaces.Space) -> str | None:
    """Why a policy's spaces do not fit an env's (None when they fit)."""
    if not isinstance(model_obs, spaces.Box) or model_obs.shape != env_obs.shape:
        return (f"observation space {getattr(model_obs, 'shape', model_obs)} does not match the env's "
                f"{env_obs.shape} (the teacher must take MiniGrid's egocentric image, channels last)")
    if not isinstance(model_act, spaces.Discrete) or model_act.n != env_act.n:
        return f"action space {model_act} does not match the env's {env_act}"
    return None


def probs_and_hidden(policy, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Action probabilities ``(N, A)`` and the actor's last hidden layer ``(N, H)`` (float32)."""
    with torch.no_grad():
        x = torch.as_tensor(obs, dtype=torch.float32)
        features = policy.extract_features(x, policy.pi_features_extractor)
        latent = policy.mlp_extractor.forward_actor(features)
        probs = torch.softmax(policy.action_net(latent), dim=-1)
    return probs.numpy().astype(np.float32), latent.numpy().astype(np.float32)


def choose_actions(probs: np.ndarray, mode: str, rng: np.random.Generator) -> np.ndarray:
    """Greedy (argmax) or sampled actions from rows of probabilities.

    >>> choose_actions(np.array([[0.1, 0.9]]), "greedy", np.random.default_rng(0))
    array([1])
    """
    if mode == "greedy":
        return probs.argmax(axis=1)
    cumulative = np.cumsum(probs, axis=1)
    draws = rng.random(len(probs))[:, None] * cumulative[:, -1:]
    return np.minimum((draws > cumulative).sum(axis=1), probs.shape[1] - 1)


@dataclass
class Episodes:
    """Finished episodes, concatenated in episode order.

    ``steps`` holds per-step arrays of length N (``obs``, ``actions``, ``rewards`` and
    whatever the act function returned as extras); the ``episode_*`` arrays have one entry
    per episode.
    """

    steps: dict[str, np.ndarray] = field(default_factory=dict)
    episode_seed: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    episode_return: np.ndarray = field(default_factory=lambda: np.zeros(0, np.float32))
    episode_length: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int32))
    episode_success: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))

    @property
    def success_rate(self) -> float:
        return float(self.episode_success.mean()) if len(self.episode_success) else 0.0

    @property
    def frames(self) -> int:
        return int(self.episode_length.sum())


ActFn = Callable[[np.ndarray], tuple[np.ndarray, dict[str, np.ndarray]]]


def run_episodes(env_fn: Callable[[], gym.Env], act: ActFn, seeds: Sequence[int], *,
                 n_parallel: int = 16, min_frames: int | None = None, record: bool = False,
                 probe: Callable[[gym.Env], dict[str, int]] | None = None,
                 progress: Callable[[int], None] | None = None, success: SuccessRule = positive_end) -> Episodes:
    """Run episodes side by side, one batched ``act`` call per step.

    Args:
        env_fn: Makes one env.
        act: ``act(obs_batch) -> (actions, extras)``; ``extras`` are per-row arrays recorded
            beside each step when ``record``.
        seeds: Reset seed of each episode, in episode order.
        n_parallel: Envs stepped side by side.
        min_frames: Stop launching episodes once the finished ones hold this many frames
            (episodes still running then are dropped); None runs every seed.
        record: Keep per-step arrays (obs, actions, rewards, extras) of finished episodes.
        probe: ``probe(env) -> {name: int}`` read before each step (privileged env facts, e.g.
            what the agent carries), recorded beside the step.
        progress: Called with the number of frames of each finished episode.
        success: ``success(terminated, last_reward, episode_return)``: the env family's rule
            (:mod:`synth.envs.families`); MiniGrid's by default: the episode ends on a positive reward.
    """
    envs = [env_fn() for _ in range(max(1, min(n_parallel, len(seeds))))]
    slots: list[dict | None] = [None] * len(envs)
    finished: dict[int, dict] = {}
    next_episode, frames = 0, 0

    def launch(i: int) -> None:
        nonlocal next_episode
        if next_episode >= len(seeds) or (min_frames is not None and frames >= min_frames):
            slots[i] = None
            return
        obs, _ = envs[i].reset(seed=int(seeds[next_episode]))
        slots[i] = {"episode": next_episode, "obs": obs, "ret": 0.0, "len": 0, "steps": []}
        next_episode += 1

    for i in range(len(envs)):
        launch(i)
    while any(s is not None for s in slots):
        active = [i for i, s in enumerate(slots) if s is not None]
        batch = np.stack([slots[i]["obs"] for i in active])
        actions, extras = act(batch)
        for row, i in enumerate(active):
            slot = slots[i]
            facts = probe(envs[i]) if probe is not None else {}
            obs, reward, terminated, truncated, _ = envs[i].step(int(actions[row]))
            if record:
                slot["steps"].append({"obs": batch[row], "actions": int(actions[row]),
                                      "rewards": float(reward),
                                      **{k: v[row] for k, v in extras.items()}, **facts})
            slot["ret"] += float(reward)
            slot["len"] += 1
            slot["obs"] = obs
            if terminated or truncated:
                finished[slot["episode"]] = {**slot, "success": success(bool(terminated), float(reward), slot["ret"])}
                frames += slot["len"]
                if progress is not None:
                    progress(slot["len"])
                launch(i)
    for env in envs:
        env.close()
    order = sorted(finished)
    result = Episodes(
        episode_seed=np.array([int(seeds[e]) for e in order], dtype=np.int64),
        episode_return=np.array([finished[e]["ret"] for e in order], dtype=np.float32),
        episode_length=np.array([finished[e]["len"] for e in order], dtype=np.int32),
        episode_success=np.array([finished[e]["success"] for e in order], dtype=bool),
    )
    if record and order:
        rows = [step for e in order for step in finished[e]["steps"]]
        result.steps = {k: np.stack([np.asarray(r[k]) for r in rows]) for k in rows[0]}
    return result


def policy_actor(policy, mode: str, rng: np.random.Generator,
                 with_extras: bool = False) -> ActFn:
    """An ``act`` function for :func:`run_episodes` that follows the teacher.

    With ``with_extras`` it also returns the action probabilities (``probs``) and the
    64-unit hidden layer (``hidden``) of every step.
    """

    def act(obs: np.ndarray):
        probs, hidden = probs_and_hidden(policy, obs)
        actions = choose_actions(probs, mode, rng)
        return actions, ({"probs": probs, "hidden": hidden} if with_extras else {})

    return act


def evaluate(policy, env_id: str, t_max: int, episodes: int, mode: str, seed: int,
             n_parallel: int = 16) -> Episodes:
    """Success and return of the teacher over ``episodes`` seeded episodes in one mode.

    Episode i is reset with seed ``seed + i``; sampled actions draw from a generator seeded
    ``seed``, so an evaluation is reproducible. The env and what counts as a success are its family's
    (:func:`synth.envs.families.env_family`).
    """
    rng = np.random.default_rng(seed)
    plugin = env_family(env_id)
    return run_episodes(plugin.make_fn(t_max), policy_actor(policy, mode, rng),
                        [seed + i for i in range(episodes)], n_parallel=n_parallel, success=plugin.success)


def dataset_arrays(eps: Episodes, obs_dtype=np.uint8) -> dict[str, np.ndarray]:
    """The arrays of ``rollouts.npz`` from recorded episodes (see docs/ARTIFACTS.md): observations in the
    env's ``obs_dtype`` (MiniGrid's uint8 codes, CartPole's float32 state), ``carrying`` where the
    episodes were probed for it (MiniGrid)."""
    lengths = eps.episode_length
    episode_index = np.repeat(np.arange(len(lengths), dtype=np.int32), lengths)
    starts = np.concatenate([[0], np.cumsum(lengths)[:-1]]).astype(np.int64)
    step_index = (np.arange(lengths.sum()) - np.repeat(starts, lengths)).astype(np.int32)
    return {
        "obs": eps.steps["obs"].astype(obs_dtype),
        "actions": eps.steps["actions"].astype(np.int64),
        "rewards": eps.steps["rewards"].astype(np.float32),
        "episode_starts": step_index == 0,
        "step_index": step_index,
        "episode_index": episode_index,
        "probs": eps.steps["probs"].astype(np.float32),
        "hidden": eps.steps["hidden"].astype(np.float32),
        **({"carrying": eps.steps["carrying"].astype(np.int8)} if "carrying" in eps.steps else {}),
        "episode_success": eps.episode_success,
        "episode_return": eps.episode_return,
        "episode_length": lengths,
        "episode_seed": eps.episode_seed,
    }
