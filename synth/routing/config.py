"""Configs of the `route` and `route_evaluate` stages (Section 5.7, "Training Methodology").

Defaults are the chapter's: K=6, H=10, Adam 3e-4 (eps 1e-5), gradient clipping 0.5, gamma 0.99,
GAE 0.95, clip range 0.2, value coefficient 0.5, entropy 0.01, 4 epochs, minibatch 32, 2048 steps
per update (8 envs x 256), 1M steps, usage band [0.10, 0.40] with weights 5 / 10 and coefficient 5.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from synth.errors import ConfigError
from synth.pipeline.config import check_positive
from synth.ppo.config import PPOConfig


@dataclass(frozen=True)
class RouteConfig(PPOConfig):
    """Train a router over a pool of K units: hard routing, soft MoE or soft top-k. The PPO fields are
    :class:`~synth.ppo.config.PPOConfig`'s, with the chapter's route-2 defaults where they differ (and no
    imitation or Switch balance: the pool has no teacher, the usage penalty holds the router)."""

    method: Literal["hard", "soft", "topk"] = "hard"
    """``hard``: one unit acts per call of H steps (policy graph); ``soft``: per-step mixture of all K
    units; ``topk``: per-step mixture of the ``top_k`` highest-weighted units, only those evaluated."""
    env_id: str = "KeyCorridorS3R3"
    """Environment (MiniGrid short names accepted, or a registered id such as ``synth/vizdoom-basic-v0``);
    ignored when a ``pool`` input is given (the pool's env is used)."""
    t_max: int | None = None
    """Episode limit for MiniGrid envs; None uses the chapter's (synth.envs.minigrid.TEACHER_ENVS) or the env's."""
    k: int | None = None
    """Number of units K; None: 6 fresh units, or the pool's K."""
    horizon: int = 10
    """Commitment horizon H of hard routing (``k_min = k_max = H``)."""
    imitation_coef: float = 0.0
    """No imitation term: a pool has no teacher (must stay 0)."""
    balance_coef: float = 0.0
    """Switch-style balance on the router; 0: the usage penalty (``usage_coef``) replaces it."""
    top_k: int = 2
    """Units mixed per step by ``method: topk``."""
    architecture: Literal["cnn", "mlp", "nature"] = "cnn"
    """Fresh units' network: ``cnn`` the MiniGrid CNN, ``mlp``, ``nature`` the chapter's CNN (conv 32 8x8 s4,
    conv 64 4x4 s2, conv 64 3x3 s1, linear 256) for pixel envs. A pool keeps its own."""
    n_steps: int = 256
    """Steps per env between updates (8 x 256 = the chapter's 2048 per update)."""
    batch_size: int = 32
    """Minibatch size (steps for units and mixtures, calls for the hard router)."""
    unit_update: Literal["loop", "stacked"] = "stacked"
    """Every unit's minibatch in one grouped call where the units allow it (MiniGrid CNN, no return heads):
    at the chapter's minibatch of 32 the loop's ~300 small optimizer steps per update dominate hard
    routing's training time (bench/bench_route.py); ``loop`` is the one-unit-at-a-time path."""
    learning_rate: float = 3e-4
    """Adam learning rate (eps 1e-5)."""
    reward_scale: float = 1.0
    """Factor on every training reward (the PPO value targets); evaluations report unscaled returns. ViZDoom's
    rewards reach +-100s per step (basic: +101 per kill, -5 per miss), so its value loss swamps the rest at 1.0."""
    usage_coef: float = 5.0
    """Anti-collapse coefficient lambda_ac of the usage-threshold penalty on the hard router (0 turns it off)."""
    min_usage: float = 0.10
    """Usage below which a unit is penalised."""
    max_usage: float = 0.40
    """Usage above which a unit is penalised."""
    underuse_weight: float = 5.0
    """Penalty weight per unit of usage below ``min_usage``."""
    overuse_weight: float = 10.0
    """Penalty weight per unit of usage above ``max_usage``."""
    switch_penalty: float = 0.0
    """Cost subtracted from a hard-router call's reward when it picks another unit than the call
    before it in the episode (0: off)."""
    checkpoint_every: int = 5
    """Updates between checkpoints (a killed run resumes from the last one, redoing at most this many
    updates); the learning curve's rows come every ``log_every`` updates (None: at each checkpoint)."""
    eval_every: int = 30_720
    """Environment steps between greedy evaluations on the learning curve (the chapter: 30,720)."""
    eval_episodes: int = 3
    """Greedy episodes per curve evaluation (the chapter: 3); 0 turns them off."""
    eval_max_steps: int = 2000
    """Maximum length of a curve evaluation episode (the chapter: 2000)."""

    def __post_init__(self):
        super().__post_init__()
        check_positive(self, "top_k", "eval_every", "eval_max_steps")
        if self.imitation_coef:
            raise ConfigError(f"imitation_coef: a pool has no teacher to imitate; expected 0, "
                              f"got {self.imitation_coef}")
        if self.k is not None and self.k < 1:
            raise ConfigError(f"k: expected a positive integer or null, got {self.k}")
        if self.k is not None and self.method == "topk" and self.top_k > self.k:
            raise ConfigError(f"top_k: expected at most k={self.k}, got {self.top_k}")
        if not 0 <= self.min_usage <= self.max_usage <= 1:
            raise ConfigError(f"min_usage, max_usage: expected 0 <= min <= max <= 1, got {self.min_usage}, "
                              f"{self.max_usage}")
        for name in ("usage_coef", "underuse_weight", "overuse_weight", "switch_penalty"):
            if getattr(self, name) < 0:
                raise ConfigError(f"{name}: expected a value >= 0, got {getattr(self, name)}")
        if self.k_min is not None and not 1 <= self.k_min <= self.horizon:
            raise ConfigError(f"k_min: expected 1 <= k_min <= horizon={self.horizon} or null, got {self.k_min}")
        if self.k_min is not None and self.method != "hard":
            raise ConfigError(f"k_min: learned returns exist only under hard routing, not method {self.method}")
        if self.reward_scale <= 0:
            raise ConfigError(f"reward_scale: expected a positive value, got {self.reward_scale}")
        if self.t_max is not None and self.t_max < 1:
            raise ConfigError(f"t_max: expected a positive integer or null, got {self.t_max}")

@dataclass(frozen=True)
class RouteEvaluateConfig:
    """Run a routed policy for N episodes, counting forward passes and measuring routing behaviour."""

    episodes: int = 100
    """Evaluation episodes."""
    mode: Literal["greedy", "sampled"] = "greedy"
    """Action (and hard-routing decision) selection; the chapter evaluates greedily."""
    max_steps: int = 2000
    """Maximum episode length (the chapter: 2000)."""
    seed: int = 0
    """Seed of the episodes (offset from the training seeds) and of the sampling."""

    def __post_init__(self):
        check_positive(self, "episodes", "max_steps")


@dataclass(frozen=True)
class RouteDistillConfig:
    """Distil a trained soft MoE into a hard router: a router trained to pick the mixture's dominant unit."""

    imitation_steps: int = 8192
    """Environment steps of the soft MoE's own rollouts whose states (and dominant unit) the router imitates."""
    epochs: int = 10
    """Cross-entropy epochs over those states."""
    batch_size: int = 256
    """Minibatch size."""
    learning_rate: float = 1e-3
    """Adam learning rate of the router."""
    horizon: int = 10
    """Commitment horizon H of the hard graph it makes."""
    mode: Literal["greedy", "sampled"] = "sampled"
    """How the soft MoE acts while its states are collected."""
    seed: int = 0
    """Seed of the rollouts, the router's initialisation and the minibatch order."""

    def __post_init__(self):
        check_positive(self, "imitation_steps", "epochs", "batch_size", "horizon")
        if self.learning_rate <= 0:
            raise ConfigError(f"learning_rate: expected a positive value, got {self.learning_rate}")
