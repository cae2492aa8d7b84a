"""Configs of the BrowserEnv teacher and its rollouts (route 1 on BrowserEnv, beyond the chapter)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from synth.errors import ConfigError
from synth.pipeline.config import check_positive
from synth.ppo.config import PPOConfig


@dataclass(frozen=True)
class BrowserTeacherConfig(PPOConfig):
    """A neural teacher on a BrowserEnv task: behaviour cloning of the form expert, DAgger, then PPO (the
    fields of :class:`~synth.ppo.config.PPOConfig`, with defaults for refining a cloned policy)."""

    env_id: str = "synth/BrowserEnv-Form-L1-Frames-v0"
    """BrowserEnv id with channel-first [0, 1] frames (``synth/BrowserEnv-Form-L*-Frames-v0``)."""
    architecture: Literal["nature"] = "nature"
    """The chapter's pixel CNN (conv 32 8x8 s4, conv 64 4x4 s2, conv 64 3x3 s1, linear 256)."""
    demo_episodes: int = 40
    """Episodes of the scripted agent whose (frame, action) pairs are cloned."""
    bc_epochs: int = 30
    """Cross-entropy epochs over the demonstrations."""
    bc_batch_size: int = 64
    """Behaviour-cloning minibatch size."""
    bc_learning_rate: float = 1e-3
    """Adam learning rate of behaviour cloning."""
    dagger_iterations: int = 0
    """DAgger iterations after cloning: the learner acts, the form expert (which acts from any state)
    labels the states it visits, the labelled frames join the data and cloning goes on over all of it."""
    dagger_episodes: int = 20
    """Learner episodes per DAgger iteration."""
    dagger_epochs: int = 10
    """Cross-entropy epochs over the aggregated data after each DAgger iteration."""
    dagger_beta: float = 0.5
    """DAgger's mixture: in iteration i the expert's action is taken with probability ``dagger_beta ** i``
    (else the learner's), so the visited states drift from the expert's towards the learner's own."""
    dagger_mode: Literal["greedy", "sampled"] = "greedy"
    """How the learner picks its actions while DAgger collects (the evaluation runs both modes)."""
    total_timesteps: int = 1024
    """PPO env steps after cloning (0: the cloned policy is the teacher)."""
    n_envs: int = 2
    """Envs stepped side by side during PPO."""
    n_steps: int = 128
    """Steps per env between PPO updates."""
    batch_size: int = 64
    """PPO minibatch size."""
    n_epochs: int = 4
    """PPO epochs per update."""
    learning_rate: float = 1e-4
    """PPO Adam learning rate (small: PPO refines the cloned policy)."""
    imitation_coef: float = 0.0
    """No imitation term during PPO (the form expert is not a distribution; must stay 0)."""
    eval_episodes: int = 15
    """Evaluation episodes per mode (greedy and sampled)."""
    reference_mode: Literal["sampled", "greedy"] = "sampled"
    """Mode later stages roll the teacher out in."""

    def __post_init__(self):
        super().__post_init__()
        check_positive(self, "demo_episodes", "bc_epochs", "bc_batch_size", "eval_episodes", "dagger_episodes",
                       "dagger_epochs")
        if self.imitation_coef or self.env_workers != 0 or self.k_min is not None or self.horizon not in (None, 1):
            raise ConfigError("imitation_coef, env_workers, k_min, horizon: the browser teacher is one unit in this "
                              "process, with no teacher of its own (keep 0, 0, null, null)")
        if not 0 <= self.dagger_beta <= 1:
            raise ConfigError(f"dagger_beta: expected a value in [0, 1], got {self.dagger_beta}")
        if self.dagger_iterations < 0:
            raise ConfigError(f"dagger_iterations: expected a value >= 0, got {self.dagger_iterations}")
        for name in ("bc_learning_rate", "learning_rate"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"{name}: expected a positive value, got {getattr(self, name)}")


@dataclass(frozen=True)
class BrowserRolloutsConfig:
    """Roll the frozen BrowserEnv teacher out and store D with every state's labels from ``info``."""

    frames: int = 600
    """Frames to collect (whole episodes: at least this many)."""
    mode: Literal["sampled", "greedy"] | None = None
    """Action selection; None takes the teacher's reference mode."""
    seed: int = 0
    """Seed of the episodes and the sampling."""

    def __post_init__(self):
        check_positive(self, "frames")
