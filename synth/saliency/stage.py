"""The ``saliency`` and ``masking`` stages.

saliency writes ``saliency.npz`` (one map per frame of D, the observation's shape) and
``saliency_phases.png`` (a Fig. 5.9-like figure). masking writes ``masking.json`` and
``masking.csv`` (success per held-out episode and condition). See docs/ARTIFACTS.md.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pandas as pd

from synth.artifacts import load_npz, save_json, save_npz
from synth.envs.families import env_family
from synth.envs.minigrid import ACTION_NAMES as ACTIONS
from synth.envs.minigrid import CHANNELS
from synth.errors import StageError
from synth.pipeline.registry import StageContext, report_section, stage, summary
from synth.pipeline.store import Run
from synth.report.context import ReportContext, short_key
from synth.report.paper import paper_entry
from synth.saliency.config import MaskingConfig, SaliencyConfig
from synth.saliency.core import (
    apply_mask, mask_fill, masked_count, random_fraction_mask, saliency_maps, top_fraction_mask,
)
from synth.teacher.core import HELD_OUT_SEED, choose_actions, probs_and_hidden, run_episodes, torch_threads
from synth.nets.sb3 import action_probs
from synth.teacher.loading import teacher_of


def _forward(policy):
    policy.set_training_mode(False)
    return lambda x: action_probs(policy, x)


@stage("saliency", config=SaliencyConfig, inputs=("teacher", "rollouts"), version="1", headline="frames_per_s")
def run(ctx: StageContext) -> dict:
    """Saliency of the teacher's chosen action for every frame of D (captum, per-frame normalised)."""
    with torch_threads(1):
        return _saliency(ctx, ctx.config)


def _saliency(ctx: StageContext, cfg: SaliencyConfig) -> dict:
    model, teacher_metrics, _ = teacher_of(ctx)
    plugin = env_family(teacher_metrics["env_id"])  # names of the observation's last axis, and of the actions
    d = load_npz(ctx.inputs["rollouts"].file("rollouts.npz"))
    bar = ctx.progress(total=len(d["obs"]), desc="saliency", unit="frame")
    t0 = time.perf_counter()
    maps = saliency_maps(_forward(model.policy), d["obs"], d["actions"], norm=cfg.norm,
                         batch_size=cfg.batch_size, progress=bar.update)
    seconds = time.perf_counter() - t0
    bar.close()
    save_npz(ctx.out / "saliency.npz", saliency=maps)
    # the share of each index of the channel axis: MiniGrid's channels, a vector's components, stacked frames
    channels = np.moveaxis(maps, plugin.channel_axis % (maps.ndim - 1) + 1, -1)
    names = plugin.obs_names or tuple(f"x{i}" for i in range(channels.shape[-1]))
    share = channels.reshape(len(maps), -1, channels.shape[-1]).sum(axis=1)
    share = share / np.maximum(share.sum(axis=1, keepdims=True), 1e-12)
    rows = _phase_frames(d, cfg.figure_episodes)
    if rows and plugin.family == "minigrid":
        _plot_phases(d, maps, rows, ctx.out / "saliency_phases.png")
    elif rows and maps.ndim == 2:
        _plot_vector_phases(d, maps, rows, names, plugin.action_names, ctx.out / "saliency_phases.png")
    save_json(ctx.out / "figure_frames.json", [int(r) for r in rows])
    return {"frames": int(len(maps)), "norm": cfg.norm, "seconds": round(seconds, 3),
            "frames_per_s": round(len(maps) / max(seconds, 1e-9), 1),
            "channel_share": {c: float(share[:, i].mean()) for i, c in enumerate(names)},
            "zero_maps": int((maps.reshape(len(maps), -1).max(axis=1) == 0).sum())}


def _phase_frames(d: dict[str, np.ndarray], episodes: int) -> list[int]:
    """Frame indices from different phases of the first successful episodes.

    Where the agent picks something up (``carrying`` changes, MiniGrid) the frames are: mid-way
    through the phase before, the last frame before the pick-up, the first after it and the
    episode's last frame; otherwise four frames spread over the episode.
    """
    chosen: list[int] = []
    successes = np.flatnonzero(d["episode_success"])[:episodes]
    for e in successes:
        idx = np.flatnonzero(d["episode_index"] == e)
        carrying = d["carrying"][idx] if "carrying" in d else np.zeros(len(idx))
        changes = np.flatnonzero(np.diff(carrying) != 0)
        if len(changes):
            c = int(changes[0])
            picks = [c // 2, c, c + 1, len(idx) - 1]
        else:
            picks = [int(q * (len(idx) - 1)) for q in (0.1, 0.4, 0.7, 1.0)]
        chosen += sorted({int(idx[p]) for p in picks})
    return chosen


def render_observation(obs: np.ndarray, tile_size: int = 16) -> np.ndarray:
    """The 7x7x3 egocentric observation drawn the way MiniGrid draws the agent's view."""
    from minigrid.core.grid import Grid

    grid, vis_mask = Grid.decode(obs)
    width, height = obs.shape[:2]
    return grid.render(tile_size, agent_pos=(width // 2, height - 1), agent_dir=3, highlight_mask=vis_mask)


def _plot_phases(d: dict[str, np.ndarray], maps: np.ndarray, rows: list[int], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cols = 2 + len(CHANNELS)
    fig, axes = plt.subplots(len(rows), cols, figsize=(2.0 * cols, 2.1 * len(rows)), squeeze=False)
    for r, i in enumerate(rows):
        # MiniGrid encodes the view as [x, y, channel]: transpose to draw rows as y.
        panels = [maps[i].sum(axis=2).T] + [maps[i][:, :, c].T for c in range(len(CHANNELS))]
        axes[r, 0].imshow(render_observation(d["obs"][i]))
        carrying = "carrying" if d["carrying"][i] else "empty-handed"
        axes[r, 0].set_ylabel(f"ep {d['episode_index'][i]} t={d['step_index'][i]}\n"
                              f"{ACTIONS[int(d['actions'][i])]}, {carrying}", fontsize=7)
        for c, panel in enumerate(panels, start=1):
            axes[r, c].imshow(panel, cmap="inferno", vmin=0)
        for ax in axes[r]:
            ax.set_xticks([])
            ax.set_yticks([])
    for c, title in enumerate(["observation", "saliency (sum)", *CHANNELS]):
        axes[0, c].set_title(title, fontsize=8)
    fig.suptitle("teacher saliency |d pi(a_t|o_t) / d o_t| across episode phases", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _plot_vector_phases(d: dict[str, np.ndarray], maps: np.ndarray, rows: list[int], names: tuple[str, ...],
                        actions: tuple[str, ...], path: Path) -> None:
    """The figure for a vector observation: each frame's components beside their saliency, one row a frame."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(rows), 2, figsize=(8, 1.5 * len(rows) + 0.6), squeeze=False)
    at = np.arange(len(names))
    for r, i in enumerate(rows):
        axes[r, 0].bar(at, d["obs"][i], color="grey")
        axes[r, 1].bar(at, maps[i], color="darkorange")
        action = int(d["actions"][i])
        axes[r, 0].set_ylabel(f"ep {d['episode_index'][i]} t={d['step_index'][i]}\n"
                              f"{actions[action] if action < len(actions) else action}", fontsize=7)
        for ax in axes[r]:
            ax.set_xticks(at, names if r == len(rows) - 1 else [""] * len(names), fontsize=7)
            ax.tick_params(axis="y", labelsize=7)
    axes[0, 0].set_title("observation", fontsize=8)
    axes[0, 1].set_title("saliency", fontsize=8)
    fig.suptitle("teacher saliency |d pi(a_t|o_t) / d o_t| across episode phases", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


@summary("saliency")
def describe(run: Run) -> str:
    """Frames, speed, where the saliency mass lies, and the figure."""
    m = run.metrics
    share = ", ".join(f"{k} {v:.0%}" for k, v in m["channel_share"].items())
    text = (f"{m['frames']} saliency maps (norm={m['norm']}) in {m['seconds']:.1f}s "
            f"({m['frames_per_s']:.0f} frames/s); mean share per channel: {share}; "
            f"{m['zero_maps']} all-zero maps")
    if (run.path / "saliency_phases.png").is_file():
        text += f"\nfigure (observations beside saliency, phases of an episode): {run.path / 'saliency_phases.png'}"
    return text


@report_section("saliency")
def report(ctx: ReportContext) -> list[str]:
    """Each saliency node's figure: observations beside their saliency across episode phases, redrawn from
    its maps with colourbars (:func:`synth.saliency.report.saliency_section`)."""
    # imported here: the module's import lines enter its runs' keys, this function does not (synth/pipeline/code.py)
    from synth.saliency.report import saliency_section

    return saliency_section(ctx)


def masking_actor(policy, condition: str, cfg: MaskingConfig, norm: str, mode: str,
                  rng: np.random.Generator):
    """An ``act`` function that masks each observation before the teacher acts on it.

    ``top``: the ``fraction`` most salient components, saliency taken for the teacher's
    preferred (argmax) action on the unmasked frame; ``random``: as many random components;
    ``unmasked``: no mask. Both masks write ``mask_value``.
    """
    forward = _forward(policy)

    def act(obs: np.ndarray):
        fill = mask_fill(cfg.mask_value, obs.shape[1:])
        if condition == "top":
            probs, _ = probs_and_hidden(policy, obs)
            sal = saliency_maps(forward, obs, probs.argmax(axis=1), norm=norm)
            obs = apply_mask(obs, top_fraction_mask(sal, cfg.fraction), fill)
        elif condition == "random":
            obs = apply_mask(obs, random_fraction_mask(obs.shape, cfg.fraction, rng), fill)
        probs, _ = probs_and_hidden(policy, obs)
        return choose_actions(probs, mode, rng), {}

    return act


@stage("masking", config=MaskingConfig, inputs=("teacher", "saliency"), version="1", headline="success_top")
def masking(ctx: StageContext) -> dict:
    """Success on held-out episodes unmasked, with the top-20% salient and with a random 20% masked."""
    with torch_threads(1):
        return _masking(ctx, ctx.config)


def _masking(ctx: StageContext, cfg: MaskingConfig) -> dict:
    model, teacher_metrics, _ = teacher_of(ctx)
    env_id, t_max = teacher_metrics["env_id"], teacher_metrics["t_max"]
    mode = cfg.mode or teacher_metrics["reference_mode"]
    norm = ctx.inputs["saliency"].manifest["config"]["norm"]
    seeds = [HELD_OUT_SEED + cfg.seed * 10_000 + i for i in range(cfg.episodes)]
    plugin = env_family(env_id)
    if cfg.mask_value == "unseen" and plugin.family != "minigrid":
        raise StageError(f"{ctx.node}: mask_value unseen writes MiniGrid's 'nothing seen' codes; {env_id}'s "
                         "observations take a number (e.g. mask_value: 0)")
    env = plugin.make(t_max)
    frame_shape = env.observation_space.shape
    env.close()
    metrics: dict = {"env_id": env_id, "mode": mode, "fraction": cfg.fraction, "mask_value": cfg.mask_value,
                     "masked_components": masked_count(frame_shape, cfg.fraction),
                     "components": int(np.prod(frame_shape))}
    table = []
    for condition in ctx.progress(("unmasked", "top", "random"), desc="masking", unit="condition"):
        rng = np.random.default_rng(cfg.seed)
        eps = run_episodes(plugin.make_fn(t_max),
                           masking_actor(model.policy, condition, cfg, norm, mode, rng), seeds,
                           n_parallel=cfg.n_parallel, success=plugin.success)
        metrics[f"success_{condition}"] = eps.success_rate
        metrics[f"return_{condition}"] = float(eps.episode_return.mean())
        metrics[f"episodes_{condition}"] = int(len(eps.episode_success))
        table.append(pd.DataFrame({"condition": condition, "seed": eps.episode_seed,
                                   "success": eps.episode_success, "return": eps.episode_return,
                                   "length": eps.episode_length}))
    pd.concat(table).to_csv(ctx.out / "masking.csv", index=False)
    save_json(ctx.out / "masking.json", metrics)
    return metrics


@summary("masking")
def describe_masking(run: Run) -> str:
    """The masking table."""
    m = run.metrics
    lines = [f"masking on {m['env_id']} ({m['mode']} actions): {m['masked_components']} of "
             f"{m['components']} components ({m['fraction']:.0%}) set to {m['mask_value']}",
             f"{'condition':>10}  success  episodes"]
    for c in ("unmasked", "top", "random"):
        lines.append(f"{c:>10}  {m[f'success_{c}']:7.1%}  {m[f'episodes_{c}']:8d}")
    return "\n".join(lines)


def paper_masking(env_id: str | None) -> str:
    """The chapter's masking result on ``env_id`` in words, "" where it reports none.

    >>> paper_masking("MiniGrid-FourRooms-v0")
    'unmasked mid-fifties, top 4%, random ~39%'
    >>> paper_masking("MiniGrid-KeyCorridorS3R1-v0")
    ''
    """
    entry = paper_entry("masking", env_id)
    if entry is None:
        return ""
    row = entry.rows.get("success_pct", {})
    parts = [f"{c} {row[c]}{'%' if row[c][-1].isdigit() else ''}" for c in entry.columns if row.get(c, "—") != "—"]
    return "; ".join(p for p in (", ".join(parts), entry.note) if p)


@report_section("masking")
def report_masking(ctx: ReportContext) -> list[str]:
    """Each masking node: success unmasked, top-salient masked and randomly masked."""
    md: list[str] = []
    for name in ctx.nodes("masking"):
        run = ctx.runs[name]
        m = run.metrics
        md += [f"## Masking check `{name}`", "", "| condition | success (%) | episodes | key |", "|---|---|---|---|"]
        for cond in ("unmasked", "top", "random"):
            if f"success_{cond}" in m:
                md.append(f"| {cond} | {100 * m[f'success_{cond}']:.1f} | {m.get(f'episodes_{cond}', '-')} | `{short_key(run)}` |")
        md += ["", f"Top: the {100 * m.get('fraction', 0.2):.0f}% most salient input components of each frame set to "
               f"{m.get('mask_value')}; random: as many random components."]
        env_id = ctx.env_of(run)
        paper = paper_masking(env_id)
        if paper:
            md[-1] += f" Paper ({env_id.removeprefix('MiniGrid-').removesuffix('-v0')}, Section 5.6): {paper}."
        md.append("")
        ctx.data.setdefault("masking", {})[name] = m
    return md


@report_section("masking", across=True)
def report_masking_across(ctx: ReportContext) -> list[str]:
    """Every masking run of the report's pipelines, one row each, beside the chapter's result on its env."""
    rows = []
    for nr in ctx.node_runs("masking"):
        x = nr.run.metrics
        ref = nr.run.manifest["inputs"]["teacher"]
        store = next(p.store for p in ctx.pipes if p.name == nr.pipeline)
        teacher = store.get(ref["stage"], ref["key"])
        tm = teacher.metrics if teacher is not None else {}
        who = (f"loaded {Path(tm['loaded_from']).name}" if "loaded_from" in tm
               else f"{tm['total_timesteps'] / 1e6:.2f}M steps" if "total_timesteps" in tm else f"`{ref['key'][:12]}`")
        rows.append(f"| {x['env_id']} | `{nr.name}` | {who} | {x['fraction']:.0%} set to {x['mask_value']} | "
                    f"{x['success_unmasked']:.1%} | {x['success_top']:.1%} | "
                    f"{x['success_random']:.1%} | {x['episodes_top']} | {paper_masking(x['env_id']) or '—'} | "
                    f"`{short_key(nr)}` |")
        ctx.data.setdefault("masking", {})[short_key(nr)] = {"node": nr.name, "metrics": x}
    if not rows:
        return []
    return ["## Masking validation (top salient vs random, same count)", "",
            "| env | node | teacher | masked | unmasked | top | random | episodes each | paper (Section 5.6) | key |",
            "|---|---|---|---|---|---|---|---|---|---|", *rows, ""]


__all__ = ["run", "describe", "masking", "describe_masking", "render_observation", "masking_actor"]
