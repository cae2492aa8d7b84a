"""Config of the `finetune` stage: PPO over the whole student graph (Section 5.6, "Training schedule")."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from synth.errors import ConfigError
from synth.pipeline.config import check_positive
from synth.ppo.config import PPOConfig


@dataclass(frozen=True)
class FinetuneConfig(PPOConfig):
    """PPO on the router (macro-transitions) and on each specialist (unit-local steps): the fields and
    defaults of :class:`~synth.ppo.config.PPOConfig`, and which student is fine-tuned."""

    student: Literal["graph", "monolithic"] = "graph"
    """Fine-tune the distilled graph, or the parameter-matched monolithic student."""


@dataclass(frozen=True)
class EvaluateConfig:
    """Roll a student out under the executor and measure return, success and routing behaviour."""

    episodes: int = 200
    """Evaluation episodes (the paper: 200 per seed)."""
    mode: Literal["reference", "greedy", "sampled"] = "reference"
    """Action mode; ``reference`` uses the teacher's reference mode, so every row of a table matches."""
    both_modes: bool = True
    """Also run the same episode seeds in the other action mode (greedy beside sampled); its numbers
    are ``success_pct_greedy`` / ``success_pct_sampled`` (and ``return_*``) beside the main ones."""
    split: Literal["test", "validation"] = "test"
    """``test``: the episodes tables report; ``validation``: a disjoint set of seeds for choosing a
    setting (e.g. the load-balancing coefficient) that no table reports."""
    strip_frames: int = 12
    """Frames in the call-trace strip figure (Fig. 5.12 analogue) of the first successful episode."""
    seed: int = 0
    """Seed of the episodes (offset from the training seeds) and of the action sampling."""
    unit: int | None = None
    """Evaluate unit ``unit`` of a graph student alone, its router replaced by a root that always calls
    it (and its return head, if any, dropped): how much of the task one unit solves by itself (a pool
    whose units each solve it leaves a router, or a learned return, nothing to gain). None: the student."""

    def __post_init__(self):
        check_positive(self, "episodes")
        if self.unit is not None and self.unit < 0:
            raise ConfigError(f"unit: expected a unit index >= 0 or null, got {self.unit}")
        if self.strip_frames < 0:
            raise ConfigError(f"strip_frames: expected a value >= 0, got {self.strip_frames}")
