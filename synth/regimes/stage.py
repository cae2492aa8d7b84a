"""The `regimes` stage: features from the rollouts (or saliency), clustering, smoothing, figures."""

from __future__ import annotations

import dataclasses

import numpy as np
import pandas as pd

from synth.artifacts import load_npz, save_json, save_npz
from synth.regimes.config import RegimesConfig
from synth.regimes.core import discover_regimes
from synth.regimes.episodes import episode_lengths
from synth.regimes.stats import regime_table, segment_stats
from synth.envs.families import env_family
from synth.errors import ConfigError, StageError
from synth.pipeline.registry import StageContext, report_section, stage, summary
from synth.pipeline.store import Run
from synth.report.context import ReportContext
from synth.report.paper import paper_entry


def _features(ctx: StageContext, cfg: RegimesConfig, d: dict[str, np.ndarray]) -> np.ndarray | None:
    if cfg.feature == "random":
        return None
    if cfg.feature == "raw":
        return d["obs"].reshape(len(d["obs"]), -1).astype(np.float32)
    if cfg.feature == "hidden":
        return d["hidden"].astype(np.float32)
    if "saliency" not in ctx.inputs:
        raise StageError(f"{ctx.node}: feature `saliency` needs a `saliency` input (add a saliency stage or "
                         "`inputs: {saliency: NODE}`), or set feature to raw, hidden or random")
    maps = load_npz(ctx.inputs["saliency"].file("saliency.npz"))["saliency"]
    if len(maps) != len(d["obs"]):
        raise StageError(f"{ctx.node}: saliency has {len(maps)} frames but rollouts have {len(d['obs'])}; "
                         "they must come from the same rollouts run")
    return maps.reshape(len(maps), -1).astype(np.float32)


def _descriptors(ctx: StageContext, d: dict[str, np.ndarray], labels: np.ndarray, k: int) -> list[dict] | None:
    """The regimes' descriptors by the env family's plug-in (:mod:`synth.envs.families`: MiniGrid's view,
    generic ones for gymnasium's envs); None for an env no family takes (BrowserEnv describes its regimes
    against its ``info`` labels, :mod:`synth.regimes.browser`)."""
    env_id = ctx.inputs["rollouts"].metrics.get("env_id")
    try:
        plugin = env_family(env_id) if env_id else None
    except ConfigError:
        return None
    return None if plugin is None or plugin.descriptors is None else plugin.descriptors(d, labels, k)


@stage("regimes", config=RegimesConfig, inputs=("rollouts", "saliency?", "reference?"), version="1", headline="k")
def run(ctx: StageContext) -> dict:
    """Discover behavioural regimes: PCA + K-means (or HMM, or random) on a feature, then smoothing."""
    cfg: RegimesConfig = ctx.config
    if cfg.match_k:
        if "reference" not in ctx.inputs:
            raise StageError(f"{ctx.node}: match_k needs a `reference` input (`inputs: {{reference: NODE}}`, "
                             "a regimes stage whose K to use)")
        cfg = dataclasses.replace(cfg, k=int(ctx.inputs["reference"].metrics["k"]), match_k=False)
    d = load_npz(ctx.inputs["rollouts"].file("rollouts.npz"))
    starts = d["episode_starts"]
    # one BLAS/OpenMP thread: measured 5-8x faster than two on a shared 2-core machine (bench_regimes)
    result = discover_regimes(_features(ctx, cfg, d), starts, cfg, threads=1)
    k = result.k
    arrays = {"raw_labels": result.raw_labels, "labels": result.labels, "episode_starts": starts}
    if result.embedding is not None:
        arrays["embedding_2d"] = result.embedding[:, :2].astype(np.float32)
    save_npz(ctx.out / "labels.npz", **arrays)
    table = pd.DataFrame(regime_table(result.labels, k, result.silhouette_per_regime))
    described = _descriptors(ctx, d, result.labels, k)
    if described is not None:
        table = pd.concat([table, pd.DataFrame(described)], axis=1)
    table["regime"] = table["regime"] + 1  # the paper numbers regimes k = 1..K
    table.to_csv(ctx.out / "regimes.csv", index=False)
    if result.sweep is not None:
        pd.DataFrame({"k": result.sweep.ks, "silhouette": result.sweep.silhouette,
                      "inertia": result.sweep.inertia}).to_csv(ctx.out / "sweep.csv", index=False)
    raw_stats, smooth_stats = segment_stats(result.raw_labels, starts), segment_stats(result.labels, starts)
    _figures(ctx, cfg, result, starts)
    metrics = {
        "k": int(k), "selected_k": result.selected_k, "silhouette": float(result.silhouette),
        "frames": int(len(starts)), "episodes": int(len(episode_lengths(starts))),
        "pca_components": None if result.explained_variance_ratio is None else int(len(result.explained_variance_ratio)),
        "pca_variance_kept": None if result.explained_variance_ratio is None else float(result.explained_variance_ratio.sum()),
        "sizes_pct": [float(x) for x in table["share_pct"]],
        "mean_segment_raw": raw_stats.mean_segment_length, "mean_segment_smoothed": smooth_stats.mean_segment_length,
        "switches_per_100_raw": raw_stats.switches_per_100_steps,
        "switches_per_100_smoothed": smooth_stats.switches_per_100_steps,
        "feature": cfg.feature, "method": cfg.method, "smoothing": cfg.smoothing,
    }
    if result.sweep is not None:
        metrics["silhouette_by_k"] = {int(kk): float(s) for kk, s in zip(result.sweep.ks, result.sweep.silhouette)}
    save_json(ctx.out / "metrics.json", metrics)
    return metrics


def _figures(ctx: StageContext, cfg: RegimesConfig, result, starts: np.ndarray) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    k = result.k
    colors = plt.get_cmap("tab10")
    if result.embedding is not None:  # Fig. 5.10 analogue
        rng = np.random.default_rng(0)
        idx = rng.choice(len(result.labels), size=min(8000, len(result.labels)), replace=False)
        emb = result.embedding
        y = emb[idx, 1] if emb.shape[1] > 1 else np.zeros(len(idx))
        fig, ax = plt.subplots(figsize=(5.5, 4.5))
        for r in range(k):
            m = result.labels[idx] == r
            ax.scatter(emb[idx, 0][m], y[m], s=3, alpha=0.5, color=colors(r), label=f"k={r + 1}")
        ax.set_xlabel("PC 1")
        ax.set_ylabel("PC 2")
        ax.set_title(f"{cfg.feature} features, PCA projection (K={k})")
        ax.legend(markerscale=4, fontsize=8)
        fig.tight_layout()
        fig.savefig(ctx.out / "pca.png", dpi=120)
        plt.close(fig)
    first = np.flatnonzero(np.asarray(starts, bool))  # Fig. 5.11 analogue
    ends = np.append(first[1:], len(starts))
    show = [i for i in range(len(first)) if ends[i] - first[i] >= 10][:4] or list(range(min(4, len(first))))
    fig, axes = plt.subplots(len(show), 1, figsize=(8, 1.1 * len(show) + 0.6), squeeze=False)
    for ax, e in zip(axes[:, 0], show):
        sl = slice(first[e], ends[e])
        ax.imshow(np.stack([result.raw_labels[sl], result.labels[sl]]), aspect="auto", cmap="tab10",
                  vmin=0, vmax=9, interpolation="nearest")
        ax.set_yticks([0, 1], ["raw", "smoothed"])
        ax.set_xlabel(f"episode {e}: step")
    fig.tight_layout()
    fig.savefig(ctx.out / "timelines.png", dpi=120)
    plt.close(fig)


@summary("regimes")
def describe(run: Run) -> str:
    """The Table 5.3 analogue and segment statistics."""
    m = run.metrics
    table = pd.read_csv(run.file("regimes.csv"))
    sil = "n/a" if m["silhouette"] is None else f"{m['silhouette']:.3f}"  # undefined for random labels
    lines = [f"K={m['k']} (silhouette-selected: {m['selected_k']}), silhouette {sil}, "
             f"{m['frames']} frames in {m['episodes']} episodes, feature {m['feature']}, method {m['method']}",
             table.to_string(index=False, float_format=lambda x: f"{x:.1f}"),
             f"mean segment length raw {m['mean_segment_raw']:.2f} -> smoothed {m['mean_segment_smoothed']:.2f}; "
             f"switches per 100 steps {m['switches_per_100_raw']:.1f} -> {m['switches_per_100_smoothed']:.1f}"]
    if "silhouette_by_k" in m:
        lines.append("silhouette by K: " + ", ".join(f"K={k}: {s:.3f}" for k, s in m["silhouette_by_k"].items()))
    return "\n".join(lines)


def paper_regimes(env_id: str | None) -> str:
    """Table 5.3 in one sentence where the chapter's env is ``env_id``, else ""."""
    entry = paper_entry("5.3", env_id)
    if entry is None:
        return ""
    rows = list(entry.rows.values())
    sizes = " / ".join(r["share_pct"] for r in rows)
    names = ", ".join(r["interpretation"] for r in rows)
    return (f"Paper ({entry.short_env}, {entry.source}): {entry.note}, silhouette {rows[0]['silhouette']}, "
            f"sizes {sizes} % ({names}).")


@report_section("regimes")
def report(ctx: ReportContext) -> list[str]:
    """Each regimes node: the Table 5.3 analogue, segment statistics, PCA and timeline figures
    (:func:`synth.regimes.report.regimes_section`)."""
    # imported here: the module's import lines enter its runs' keys, this function does not (synth/pipeline/code.py)
    from synth.regimes.report import regimes_section

    return regimes_section(ctx, paper_regimes)
