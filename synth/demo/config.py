"""Config of the `demo` stage."""

from __future__ import annotations

from dataclasses import dataclass

from synth.errors import ConfigError
from synth.pipeline.config import check_positive


@dataclass(frozen=True)
class DemoConfig:
    """A scripted router and three scripted specialists on a MiniGrid DoorKey task."""

    env_id: str = "MiniGrid-DoorKey-8x8-v0"
    """MiniGrid env with a key, a locked door and a goal (any DoorKey size)."""
    episodes: int = 3
    """Episodes to run."""
    k_min: int = 2
    """Minimum steps per specialist invocation (an earlier Return is refused)."""
    k_max: int = 40
    """Maximum steps per specialist invocation (then control is force-returned)."""
    max_steps: int = 300
    """Step limit per episode (on top of the env's own)."""
    seed: int = 0
    """Seed of the first episode; episode i uses seed + i."""

    def __post_init__(self):
        if "DoorKey" not in self.env_id:
            raise ConfigError(f"env_id: the demo's specialists need a DoorKey env, got {self.env_id!r}")
        check_positive(self, "episodes", "k_max", "max_steps")
        if not 0 <= self.k_min <= self.k_max:
            raise ConfigError(f"k_min: expected 0 <= k_min <= k_max={self.k_max}, got {self.k_min}")
