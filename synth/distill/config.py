"""Configs of the `distill` and `monolithic` stages (Section 5.6, "From regimes to policy-graph units")."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from synth.errors import ConfigError
from synth.pipeline.config import check_positive as _positive


@dataclass(frozen=True)
class DistillConfig:
    """One specialist per regime (KL to the teacher) and a router (CE on the smoothed labels)."""

    specialist_steps: int = 3000
    """Gradient steps per specialist; every specialist gets the same number (inverse-frequency weighting)."""
    router_steps: int = 3000
    """Gradient steps of the router's cross-entropy (class weights N / (K N_k))."""
    batch_size: int = 256
    """Minibatch size."""
    learning_rate: float = 1e-3
    """Adam learning rate."""
    horizon: int = 10
    """Commitment horizon H of the assembled graph (k_min = k_max = H)."""
    router_hidden: int = 64
    """Width of the router's 2-layer MLP head."""
    router_encoder: Literal["own", "shared"] = "own"
    """``own``: the router trains a conv encoder of its own (outside the pool's parameter count);
    ``shared``: its MLP reads a frozen copy of the teacher's encoder (the chapter's "two-layer MLP
    operating on a shared convolutional encoder"), so it trains the MLP and value head only."""
    validation_share: float = 0.1
    """Share of episodes held out to measure KL and router accuracy."""
    seed: int = 0
    """Seed of initialisation and minibatch sampling."""

    def __post_init__(self):
        _positive(self, "specialist_steps", "router_steps", "batch_size", "horizon", "router_hidden")
        if not 0 <= self.validation_share < 1:
            raise ConfigError(f"validation_share: expected a value in [0, 1), got {self.validation_share}")


@dataclass(frozen=True)
class MonolithicConfig:
    """One student with as many parameters as the whole specialist pool, distilled on all of D."""

    steps: int = 6000
    """Gradient steps of KL distillation on the full dataset."""
    batch_size: int = 256
    """Minibatch size."""
    learning_rate: float = 1e-3
    """Adam learning rate."""
    k: int | None = None
    """Pool size whose parameters are matched; None takes K from the `regimes` input."""
    match: Literal["pool", "pool_router"] = "pool"
    """What the student's parameter count matches: the specialist pool alone (K specialists), or the
    pool plus a router built as ``router_encoder`` / ``router_hidden`` say (all its parameters, a
    frozen shared encoder's included)."""
    router_encoder: Literal["own", "shared"] = "own"
    """The router whose parameters ``match: pool_router`` adds (as the `distill` field)."""
    router_hidden: int = 64
    """Width of that router's MLP head (as the `distill` field)."""
    validation_share: float = 0.1
    """Share of episodes held out to measure KL."""
    seed: int = 0
    """Seed of initialisation and minibatch sampling."""

    def __post_init__(self):
        _positive(self, "steps", "batch_size")
        if self.k is not None and self.k < 1:
            raise ConfigError(f"k: expected a positive integer or null, got {self.k}")
