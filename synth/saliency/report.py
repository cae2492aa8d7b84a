"""The saliency report section: Fig. 5.9 analogue redrawn from the run's maps, with colourbars.

The run stores its maps (``saliency.npz``, per-frame normalised by its ``norm``) and the frames its
own figure shows (``figure_frames.json``); the observations are its ``rollouts`` input's. Every
map panel of the figure shares one colour scale (the sum panels another, the sum of three
channels), so a brighter cell is more salient wherever it is, and a colourbar says what the
colours mean.
"""

from __future__ import annotations

import numpy as np

from synth.artifacts import load_json, load_npz
from synth.pipeline.store import Run
from synth.report.context import ReportContext
from synth.report.style import BODY_PT

CHANNELS = ("object", "colour", "state")
ACTIONS = ("left", "right", "forward", "pickup", "drop", "toggle", "done")
NORMS = {"max": "divided by the frame's max", "sum": "divided by the frame's sum", "none": "not normalised"}


def _observation_image(obs: np.ndarray, tile_size: int = 16) -> np.ndarray:
    """The 7x7x3 egocentric observation drawn the way MiniGrid draws the agent's view."""
    from minigrid.core.grid import Grid

    grid, vis_mask = Grid.decode(obs)
    width, height = obs.shape[:2]
    return grid.render(tile_size, agent_pos=(width // 2, height - 1), agent_dir=3, highlight_mask=vis_mask)


def plot_phases(d: dict[str, np.ndarray], maps: np.ndarray, rows: list[int], norm: str, path) -> None:
    """Observations beside their saliency (sum and per channel) at the given frames, shared scales, colourbars."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cols = 2 + len(CHANNELS)
    sums = [maps[i].sum(axis=2).T for i in rows]  # MiniGrid encodes the view as [x, y, channel]: rows are y
    channels = [[maps[i][:, :, c].T for c in range(len(CHANNELS))] for i in rows]
    vmax_sum = max(float(np.max(s)) for s in sums) or 1.0
    vmax_channel = max(float(np.max(c)) for row in channels for c in row) or 1.0
    height = 1.75 * len(rows) + 1.2
    fig, axes = plt.subplots(len(rows), cols, figsize=(1.75 * cols + 0.9, height), squeeze=False)
    for r, i in enumerate(rows):
        axes[r, 0].imshow(_observation_image(d["obs"][i]))
        carrying = "carrying" if d["carrying"][i] else "empty-handed"
        axes[r, 0].set_ylabel(f"ep {d['episode_index'][i]} t={d['step_index'][i]}\n"
                              f"{ACTIONS[int(d['actions'][i])]}, {carrying}", fontsize=BODY_PT - 2)
        im_sum = axes[r, 1].imshow(sums[r], cmap="inferno", vmin=0, vmax=vmax_sum)
        for c, panel in enumerate(channels[r], start=2):
            im_channel = axes[r, c].imshow(panel, cmap="inferno", vmin=0, vmax=vmax_channel)
        for ax in axes[r]:
            ax.set_xticks([])
            ax.set_yticks([])
    for c, title in enumerate(["observation", "saliency (sum)", *CHANNELS]):
        axes[0, c].set_title(title, fontsize=BODY_PT)
    fig.suptitle("teacher saliency |d pi(a_t|o_t) / d o_t| across episode phases", fontsize=BODY_PT)
    fig.tight_layout(rect=(0, 0.8 / height, 1, 1 - 0.3 / height))  # room for the colourbars and the title
    how = NORMS.get(norm, norm)
    bar_sum = fig.add_axes([0.24, 0.4 / height, 0.18, 0.12 / height])
    fig.colorbar(im_sum, cax=bar_sum, orientation="horizontal").set_label(
        f"sum over channels ({how})", fontsize=BODY_PT - 2)
    bar_channel = fig.add_axes([0.52, 0.4 / height, 0.42, 0.12 / height])
    fig.colorbar(im_channel, cax=bar_channel, orientation="horizontal").set_label(
        f"per channel, one scale for all ({how})", fontsize=BODY_PT - 2)
    for bar in (bar_sum, bar_channel):
        bar.tick_params(labelsize=BODY_PT - 2)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def figure(ctx: ReportContext, node: str, run: Run) -> str | None:
    """The node's Fig. 5.9 analogue drawn from its maps; the run's own PNG where the data is missing."""
    listed = run.held  # a receipt holds no arrays: then the run's own figure
    ref = run.manifest.get("inputs", {}).get("rollouts")
    rollouts = ctx.pipe.store.get(ref["stage"], ref["key"]) if isinstance(ref, dict) and "key" in ref else None
    if not {"saliency.npz", "figure_frames.json"} <= listed or rollouts is None:
        return ctx.figure(run, "saliency_phases.png", node)
    rows = [int(r) for r in load_json(run.file("figure_frames.json"))]
    if not rows:
        return None
    d = load_npz(rollouts.file("rollouts.npz"))
    if d["obs"].shape[1:] != (7, 7, 3):  # not MiniGrid's egocentric codes
        return ctx.figure(run, "saliency_phases.png", node)
    maps = load_npz(run.file("saliency.npz"))["saliency"]
    norm = str(run.manifest.get("config", {}).get("norm", run.metrics.get("norm", "max")))
    return ctx.save_figure(f"{node}_saliency_phases.png", lambda path: plot_phases(d, maps, rows, norm, path))


def saliency_section(ctx: ReportContext) -> list[str]:
    """Each saliency node's figure: observations beside their saliency across episode phases."""
    md: list[str] = []
    for node in ctx.nodes("saliency"):
        run = ctx.runs[node]
        fig = figure(ctx, node, run)
        if fig:
            md += [f"## Saliency `{node}` (Fig. 5.9 analogue)", "", f"![saliency]({fig})", ""]
            if "saliency.npz" not in run.held:  # a receipt (a fresh clone's report): no maps to redraw from
                md += ["The run's own figure (its receipt holds no maps to redraw it from, so no shared colour "
                       "scale or colourbars).", ""]
    return md
