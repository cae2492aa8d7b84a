"""Stages used only by the tests: loaded with SYNTH_STAGE_MODULES=toy_stages."""

import os
import time
from dataclasses import dataclass, field

import numpy as np

from synth.artifacts import load_json, load_npz, save_json, save_npz
from synth.errors import ConfigError
from synth.pipeline.config import UNKEYED
from synth.pipeline.registry import stage


@dataclass(frozen=True)
class CountConfig:
    n: int = 5
    """How far to count."""
    sleep: float = 0.0
    """Seconds to sleep per count (to have time to kill the process)."""
    seed: int = 0
    """Seed of the noise written beside the counts."""

    def __post_init__(self):
        if self.n < 1:
            raise ConfigError(f"n: expected a positive integer, got {self.n}")


@stage("toy_count", config=CountConfig, version="1", headline="total", resumable=True)
def count(ctx):
    """Count to n, checkpointing after every step."""
    return _count(ctx)


@dataclass(frozen=True)
class HoldConfig(CountConfig):
    hold: str = field(default="", metadata=UNKEYED)
    """A file the count waits for before its step ``hold_at`` ("": none). A test kills the stage while it
    is held and creates the file afterwards: the kill finds the stage mid-run however busy the machine."""
    hold_at: int = field(default=1, metadata=UNKEYED)
    """The step the count is held at (its checkpoint then says ``i == hold_at``)."""


@stage("toy_hold", config=HoldConfig, version="1", headline="total", resumable=True)
def count_held(ctx):
    """toy_count, held at step ``hold_at`` until the file ``hold`` exists."""
    return _count(ctx, ctx.config.hold, ctx.config.hold_at)


def _count(ctx, hold: str = "", hold_at: int = 0):
    ckpt = ctx.out / ".ckpt" / "state.json"
    start = load_json(ckpt)["i"] if ckpt.exists() else 0
    for i in range(start, ctx.config.n):
        while hold and i == hold_at and not os.path.exists(hold):
            time.sleep(0.02)
        time.sleep(ctx.config.sleep)
        # atomically, as the real stages checkpoint: a reader (or a kill) never meets a half-written file
        save_json(ckpt.with_name("state.json.tmp"), {"i": i + 1, "pid": os.getpid()})
        os.replace(ckpt.with_name("state.json.tmp"), ckpt)
    rng = np.random.default_rng(ctx.config.seed)
    save_npz(ctx.out / "counts.npz", counts=np.arange(ctx.config.n), noise=rng.normal(size=3))
    return {"total": int(np.arange(ctx.config.n).sum()), "resumed_from": start}


@dataclass(frozen=True)
class ScaleConfig:
    factor: int = 2
    """Multiplier."""
    workers: int = field(default=0, metadata=UNKEYED)
    """How the stage runs, not what it computes (changes nothing: the unkeyed-field tests)."""


@stage("toy_scale", config=ScaleConfig, inputs=("toy_count",), version="1", headline="total")
def scale(ctx):
    """Multiply the upstream counts."""
    counts = load_npz(ctx.inputs["toy_count"].file("counts.npz"))["counts"]
    save_npz(ctx.out / "scaled.npz", scaled=counts * ctx.config.factor)
    return {"total": int((counts * ctx.config.factor).sum())}


@dataclass(frozen=True)
class FailConfig:
    fail: bool = False
    """Raise instead of finishing (a stage that fails, for the scheduler's tests)."""


@stage("toy_fail", config=FailConfig, inputs=("toy_count",), version="1")
def fail(ctx):
    """Copy the upstream counts, or fail."""
    if ctx.config.fail:
        raise RuntimeError("toy_fail was told to fail")
    counts = load_npz(ctx.inputs["toy_count"].file("counts.npz"))["counts"]
    save_npz(ctx.out / "counts.npz", counts=counts)
    return {}
