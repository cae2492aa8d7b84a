"""Configs of the ``saliency`` and ``masking`` stages (Section 5.6, "Problem setting" and
"Training schedule and saliency validation")."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from synth.errors import ConfigError
from synth.pipeline.config import check_positive

Norm = Literal["max", "sum", "none"]
ActionMode = Literal["sampled", "greedy"]


@dataclass(frozen=True)
class SaliencyConfig:
    """S_t = Norm(|d pi_T(a_t|o_t) / d o_t|) for every frame of D (captum ``Saliency``)."""

    norm: Norm = "max"
    """Per-frame normalisation: divide by the frame's max (maps in [0, 1]), by its sum, or none."""
    batch_size: int = 4096
    """Frames per captum call."""
    figure_episodes: int = 2
    """Successful episodes shown in the Fig. 5.9-like figure (one row per phase frame)."""

    def __post_init__(self):
        check_positive(self, "batch_size", "figure_episodes")


@dataclass(frozen=True)
class MaskingConfig:
    """Masks the top-``fraction`` salient vs a random ``fraction`` of input components on held-out episodes."""

    fraction: float = 0.2
    """Fraction of each frame's components masked (top-salient, or random with the same count)."""
    mask_value: int | Literal["unseen"] = "unseen"
    """What masked components receive, the same for both strategies: ``unseen`` writes per channel a
    code meaning "nothing seen" (object 0 = MiniGrid's unseen; colour 6 and state 3, one past their
    vocabularies, since 0 there is red / an open door); an integer writes that code into every channel."""
    episodes: int = 200
    """Held-out episodes per condition (unmasked, top-masked, random-masked), same seeds for all three."""
    mode: ActionMode | None = None
    """Action mode; None uses the teacher's ``reference_mode``."""
    n_parallel: int = 16
    """Episodes stepped side by side."""
    seed: int = 0
    """Seed of the held-out episodes, the sampled actions and the random masks."""

    def __post_init__(self):
        if not 0.0 < self.fraction < 1.0:
            raise ConfigError(f"fraction: expected a value in (0, 1), got {self.fraction}")
        check_positive(self, "episodes", "n_parallel")
