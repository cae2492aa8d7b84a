"""Action-conditioned saliency of the BrowserEnv teacher on its zoomed frames (route 1 on BrowserEnv).

`browser_saliency` is the `saliency` stage for a teacher stored as a network (``browser_teacher``):
captum's saliency of pi_T(a_t | o_t) on each ``(3, 96, 96)`` frame (:func:`synth.saliency.core.saliency_maps`),
summed over colour channels and average-pooled to ``pool x pool`` pixel blocks (a 96 / pool grid of the
fovea: the features the regimes are clustered on), normalised per frame. ``saliency.npz`` holds
``saliency`` ``(N, 96 / pool, 96 / pool)``, which the `regimes` stage reads as any saliency.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
import torch

from synth.artifacts import load_npz, save_npz
from synth.nets.student import load_student
from synth.pipeline.config import check_positive
from synth.pipeline.registry import StageContext, report_section, stage
from synth.report.context import ReportContext, short_key
from synth.saliency.core import normalise, saliency_maps


@dataclass(frozen=True)
class BrowserSaliencyConfig:
    """Saliency of the BrowserEnv teacher on its rollouts' zoomed frames."""

    pool: int = 4
    """Pixel block (pool x pool) the channel-summed maps are averaged over (96 / 4 = a 24 x 24 grid)."""
    norm: Literal["max", "sum", "none"] = "max"
    """Per-frame normalisation of the pooled maps."""
    figure_frames: int = 6
    """Frames shown with their saliency in ``saliency.png``."""

    def __post_init__(self):
        check_positive(self, "pool", "figure_frames")


def pooled(maps: np.ndarray, pool: int) -> np.ndarray:
    """``(N, C, H, W)`` maps summed over C and averaged over ``pool x pool`` blocks.

    >>> pooled(np.ones((1, 3, 4, 4)), 2).tolist()
    [[[3.0, 3.0], [3.0, 3.0]]]
    """
    n, _, h, w = maps.shape
    s = maps.sum(axis=1)[:, : h - h % pool, : w - w % pool]
    return s.reshape(n, h // pool, pool, w // pool, pool).mean(axis=(2, 4))


@stage("browser_saliency", config=BrowserSaliencyConfig, inputs=("teacher", "rollouts"), version="1",
       headline="frames")
def browser_saliency(ctx: StageContext) -> dict:
    """Action-conditioned saliency of the BrowserEnv teacher on every frame of D, pooled to blocks."""
    cfg: BrowserSaliencyConfig = ctx.config
    torch.set_num_threads(1)
    _, (net,), _ = load_student(ctx.inputs["teacher"])
    net.eval()
    d = load_npz(ctx.inputs["rollouts"].file("rollouts.npz"))
    obs = d["obs"].astype(np.float32)
    probs = lambda x: torch.softmax(net(x), -1)  # noqa: E731
    raw = saliency_maps(probs, obs, d["actions"], norm="none", batch_size=64)
    maps = normalise(pooled(raw, cfg.pool).astype(np.float32), cfg.norm)
    save_npz(ctx.out / "saliency.npz", saliency=maps)
    _figure(obs, maps, d, cfg.figure_frames, ctx.out / "saliency.png")
    flat = maps.reshape(len(maps), -1)
    return {"frames": int(len(maps)), "grid": list(maps.shape[1:]), "pool": cfg.pool, "norm": cfg.norm,
            "mean_map_entropy": float(np.mean([_entropy(m) for m in flat]))}


def _entropy(m: np.ndarray) -> float:
    p = m / m.sum() if m.sum() > 0 else np.full_like(m, 1 / m.size)
    p = p[p > 0]
    return float(-(p * np.log(p)).sum())


def _figure(obs: np.ndarray, maps: np.ndarray, d: dict, n: int, path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = np.linspace(0, len(obs) - 1, n).astype(int)
    fig, axes = plt.subplots(2, n, figsize=(1.8 * n, 3.8))
    for j, r in enumerate(rows):
        axes[0, j].imshow(obs[r].transpose(1, 2, 0))
        axes[0, j].set_title(f"frame {r}\nepisode {d['episode_index'][r]}, step {d['step_index'][r]}", fontsize=7)
        axes[1, j].imshow(maps[r], cmap="hot", vmin=0, vmax=1)
        for ax in axes[:, j]:
            ax.set_xticks([])
            ax.set_yticks([])
    axes[1, 0].set_ylabel("saliency", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


@report_section("browser_saliency")
def report(ctx: ReportContext) -> list[str]:
    """Saliency on the zoomed frames: frames and their pooled maps."""
    md = []
    for name in ctx.nodes("browser_saliency"):
        run = ctx.runs[name]
        m = run.metrics
        md += [f"## Saliency on the zoomed frames (`{name}`)", "",
               f"{m['frames']} frames, |d pi_T(a_t | o_t) / d o_t| summed over colour and averaged over "
               f"{m['pool']} x {m['pool']} pixel blocks ({m['grid'][0]} x {m['grid'][1]} grid of the 96 x 96 fovea), "
               f"normalised per frame ({m['norm']}); mean entropy of a map {m['mean_map_entropy']:.2f} nats "
               f"(uniform: {np.log(m['grid'][0] * m['grid'][1]):.2f}). Key `{short_key(run)}`.", ""]
        fig = ctx.figure(run, "saliency.png", name)
        if fig:
            md += [f"![frames and their saliency]({fig})", ""]
    return md


__all__ = ["browser_saliency", "pooled"]
