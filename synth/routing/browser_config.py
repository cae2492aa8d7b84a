"""Configs of the BrowserEnv route-2 stages: reference agents and labelled routing states (Section 5.7)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from synth.pipeline.config import check_positive


@dataclass(frozen=True)
class BrowserAgentsConfig:
    """Success of the uniformly random and the scripted agent on a BrowserEnv task level."""

    env_id: str = "synth/BrowserEnv-Form-L1-Frames-v0"
    """BrowserEnv id (the form task's zoomed frames by default)."""
    random_episodes: int = 20
    """Episodes of the uniformly random agent."""
    scripted_episodes: int = 5
    """Episodes of the scripted agent (privileged: it reads element positions from the page)."""
    seed: int = 0
    """Seed of the episodes and of the random agent."""

    def __post_init__(self):
        check_positive(self, "random_episodes", "scripted_episodes")


@dataclass(frozen=True)
class RouteLabelsConfig:
    """Per-specialist activation on labelled form states and the forced-return failure analysis."""

    episodes: int = 20
    """Episodes of the routed policy itself (its acting unit on each labelled state it visits)."""
    mode: Literal["greedy", "sampled"] = "sampled"
    """Action and routing-decision selection."""
    probe_env_id: str | None = "synth/BrowserEnv-Form-L4-Frames-v0"
    """Env whose scripted-agent episodes probe the router off-policy (the unit it would call on each
    state); a two-page form, so that page-2 states exist; None turns the probe off."""
    probe_episodes: int = 3
    """Scripted episodes of the probe."""
    seed: int = 0
    """Seed of the episodes and of the sampling."""

    def __post_init__(self):
        check_positive(self, "episodes", "probe_episodes")
