"""The regimes' report section: the Table 5.3 analogue and its figures, drawn from the run's ``labels.npz``.

The report names regime ``r`` (1-based, as the chapter's Table 5.3) with the unit distilled on it,
``s<r-1>``, and draws both in that unit's colour (:mod:`synth.report.style`), so the table, the PCA
projection, the timelines, the call-trace strip and the episode viewer agree on names and colours.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from synth.artifacts import load_npz
from synth.pipeline.store import Run
from synth.report.context import ReportContext, markdown_table, short_key
from synth.report.style import BODY_PT, UNIT_COLOURS, regime_name, unit_colour


def regimes_table(run: Run) -> pd.DataFrame:
    """The run's ``regimes.csv`` with the unit of each regime beside its number (regime r -> unit s<r-1>)."""
    table = pd.read_csv(run.file("regimes.csv"))
    table.insert(1, "unit", [f"s{int(r) - 1}" for r in table["regime"]])
    return table


def plot_pca(labels: dict[str, np.ndarray], k: int, feature: str, path) -> None:
    """Fig. 5.10 analogue: the frames' first two principal components, coloured by smoothed regime."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    emb, lab = labels["embedding_2d"], labels["labels"]
    idx = np.random.default_rng(0).choice(len(lab), size=min(8000, len(lab)), replace=False)
    y = emb[idx, 1] if emb.shape[1] > 1 else np.zeros(len(idx))
    fig, ax = plt.subplots(figsize=(6.5, 4.6))
    for r in range(k):
        m = lab[idx] == r
        ax.scatter(emb[idx, 0][m], y[m], s=4, alpha=0.5, color=unit_colour(r), label=f"{regime_name(r)}: {int((lab == r).sum())} frames")
    ax.set_xlabel("principal component 1", fontsize=BODY_PT)
    ax.set_ylabel("principal component 2", fontsize=BODY_PT)
    ax.set_title(f"{feature} features, PCA projection, K={k} (colour: smoothed regime)", fontsize=BODY_PT)
    ax.tick_params(labelsize=BODY_PT - 1)
    ax.legend(markerscale=3, fontsize=BODY_PT - 1)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def plot_timelines(labels: dict[str, np.ndarray], k: int, path, episodes: int = 4) -> None:
    """Fig. 5.11 analogue: raw and smoothed regime labels over the steps of a few episodes."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch

    starts = np.asarray(labels["episode_starts"], bool)
    first = np.flatnonzero(starts)
    ends = np.append(first[1:], len(starts))
    show = [i for i in range(len(first)) if ends[i] - first[i] >= 10][:episodes] or list(range(min(episodes, len(first))))
    cmap = ListedColormap(UNIT_COLOURS)
    fig, axes = plt.subplots(len(show), 1, figsize=(10, 1.05 * len(show) + 1.2), squeeze=False)
    for ax, e in zip(axes[:, 0], show):
        sl = slice(first[e], ends[e])
        ax.imshow(np.stack([labels["raw_labels"][sl], labels["labels"][sl]]), aspect="auto", cmap=cmap,
                  vmin=-0.5, vmax=len(UNIT_COLOURS) - 0.5, interpolation="nearest")
        ax.set_yticks([0, 1], ["raw", "smoothed"], fontsize=BODY_PT - 1)
        ax.set_ylabel(f"episode {e}", fontsize=BODY_PT - 1, rotation=0, ha="right", va="center")
        ax.tick_params(axis="x", labelsize=BODY_PT - 1)
    axes[-1, 0].set_xlabel("step of the episode", fontsize=BODY_PT)
    fig.legend(handles=[Patch(color=unit_colour(r), label=regime_name(r)) for r in range(k)], loc="upper center",
               ncol=min(k, 5), fontsize=BODY_PT, frameon=False)
    fig.tight_layout(rect=(0, 0, 1, 1 - 0.5 / (1.05 * len(show) + 1.2)))
    fig.savefig(path, dpi=100)
    plt.close(fig)


def figures(ctx: ReportContext, node: str, run: Run) -> list[str]:
    """The PCA and timeline figures of a regimes node, drawn from its ``labels.npz`` (the run's own PNGs
    where it has none)."""
    listed = run.held  # a receipt holds no arrays: then the run's own figure
    m = run.metrics
    md: list[str] = []
    if "labels.npz" not in listed:
        for fig_name, title in (("pca.png", "Fig. 5.10 analogue"), ("timelines.png", "Fig. 5.11 analogue")):
            fig = ctx.figure(run, fig_name, node)
            if fig:
                md += [f"![{title}]({fig})", ""]
        if md:  # a receipt (a fresh clone's report): no labels to redraw from
            md += ["The run's own figures (its receipt holds no labels to redraw them from).", ""]
        return md
    labels = load_npz(run.file("labels.npz"))
    if "embedding_2d" in labels:
        fig = ctx.save_figure(f"{node}_pca.png", lambda path: plot_pca(labels, int(m["k"]), m.get("feature", ""), path))
        md += [f"![Fig. 5.10 analogue: PCA projection by regime]({fig})", ""]
    fig = ctx.save_figure(f"{node}_timelines.png", lambda path: plot_timelines(labels, int(m["k"]), path))
    md += [f"![Fig. 5.11 analogue: regime timelines]({fig})", "",
           "Regime r is the behaviour unit s(r-1) was distilled on: the same colour in the table's figures, the "
           "call-trace strips and the episode viewer.", ""]
    return md


def regimes_section(ctx: ReportContext, paper_line) -> list[str]:
    """Each regimes node: the Table 5.3 analogue (with each regime's unit), segment statistics, figures.

    ``paper_line(env_id) -> str`` is the chapter's Table 5.3 in a sentence (empty off its env).
    """
    md: list[str] = []
    for name in ctx.nodes("regimes"):
        run, m = ctx.runs[name], ctx.runs[name].metrics
        sil = "n/a" if m["silhouette"] is None else format(m["silhouette"], ".3f")  # undefined for random labels
        md += [f"## Regimes `{name}` (Table 5.3 analogue)", "",
               f"feature **{m['feature']}**, method **{m['method']}**, smoothing {'on' if m.get('smoothing', True) else 'off'}, "
               f"K={m['k']} (silhouette-selected: {m['selected_k']}), silhouette {sil}, {m['frames']} frames, "
               f"key `{short_key(run)}`. Mean segment length raw {m['mean_segment_raw']:.2f} -> smoothed "
               f"{m['mean_segment_smoothed']:.2f}; switches per 100 steps {m['switches_per_100_raw']:.1f} -> "
               f"{m['switches_per_100_smoothed']:.1f}. {paper_line(ctx.env_of(run))}".rstrip(), "",
               markdown_table(regimes_table(run)), ""]
        md += figures(ctx, name, run)
        ctx.data.setdefault("regimes", {})[name] = m
    return md
