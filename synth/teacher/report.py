"""The teacher's report sections: one pipeline's teachers, and every teacher run of several.

The per-pipeline section shows each teacher node's evaluation and learning curve. The section
across pipelines (``synth report -p keycorridor -p fourrooms ... --name teacher``) shows every
run of every teacher node, finished or still training (its curve so far is read from the
checkpoint state in its work folder): their 200-episode references, the learning curves of
all of them by env (env steps and wall clock), and the time each took to a validation success.
The chapter's numbers stand beside a run only where the env is the chapter's.
"""

from __future__ import annotations

import pandas as pd

from synth.artifacts import load_json
from synth.pipeline.config import config_to_dict
from synth.report.context import ReportContext, short_key
from synth.report.paper import paper_entry

#: Validation success levels of the time-to-success table.
THRESHOLDS = (0.25, 0.5, 0.9)


def paper_teacher_line(env_id: str | None) -> list[str]:
    """The chapter's teacher reference for ``env_id``, or nothing where it gives none."""
    entry = paper_entry("teacher", env_id)
    if entry is None:
        return []
    row = entry.rows.get("teacher", {})
    parts = [f"budget {row.get('budget', '—')} steps, T_max {row.get('t_max', '—')}"]
    if row.get("success_pct", "—") != "—":
        parts.insert(0, f"teacher {row['success_pct']}% success over {row.get('episodes', '—')} episodes")
    note = f"; {entry.note}" if entry.note else ""
    return [f"Paper ({entry.short_env}, {entry.source}): {', '.join(parts)}{note}.", ""]


def recipe(config: dict) -> str:
    """A teacher config in one line: curriculum phases and the PPO settings that differ between recipes.

    >>> recipe({"curriculum": [{"env_id": "MiniGrid-FourRooms-v0", "steps": 1e6}], "ent_coef": 0.01,
    ...         "n_epochs": 4, "batch_size": 256, "n_envs": 16, "n_steps": 1024, "architecture": "cnn", "seed": 0})
    'FourRooms 1M; ent 0.01, 4 epochs, batch 256, 16 envs x 1024, cnn, seed 0'
    """
    phases = " -> ".join(f"{p['env_id'].removeprefix('MiniGrid-').removesuffix('-v0')} {p['steps'] / 1e6:g}M"
                         for p in config["curriculum"])
    return (f"{phases}; ent {config['ent_coef']}, {config['n_epochs']} epochs, batch {config['batch_size']}, "
            f"{config['n_envs']} envs x {config['n_steps']}, {config['architecture']}, seed {config['seed']}")


def teacher_runs(ctx: ReportContext) -> list[dict]:
    """Every run of the pipelines' teacher nodes, with its config, metrics, env and curve."""
    rows = []
    for nr in ctx.node_runs("teacher", partials=True):
        if nr.run is not None:
            config, metrics = nr.run.manifest.get("config", {}), nr.run.metrics
            listed = {f["path"] for f in nr.run.manifest.get("files", [])}
            curve = pd.read_csv(nr.run.file("curve.csv")) if "curve.csv" in listed else None
            walls = metrics.get("validation_wall_s")  # the wall clock is a metric, not part of curve.csv
            if curve is not None and "wall_s" not in curve and walls is not None and len(walls) == len(curve):
                curve["wall_s"] = walls
        else:
            state_path = nr.partial.checkpoint("state.json")
            if not state_path.is_file():
                continue
            pipe = next(p for p in ctx.pipes if p.name == nr.pipeline)
            config, metrics = config_to_dict(pipe.nodes[nr.node].config), {}
            curve = pd.DataFrame(load_json(state_path)["curve"])
        rows.append({"nr": nr, "config": config, "metrics": metrics, "curve": curve,
                     "env": metrics.get("env_id") or config.get("env_id"),
                     "state": "finished" if nr.run is not None else "training"})
    return rows


def references_table(teachers: list[dict]) -> list[str]:
    """The frozen best checkpoint of each finished run, evaluated greedy and sampled."""
    md = ["## Teacher references (frozen best checkpoint)", "",
          "| env | node | recipe | steps | best at | greedy | sampled | episodes | steps/s | key |",
          "|---|---|---|---|---|---|---|---|---|---|"]
    for t in teachers:
        if t["state"] != "finished":
            continue
        m = t["metrics"]
        how = f"loaded {m['loaded_from']}" if "loaded_from" in m else recipe(t["config"])
        md.append(f"| {m['env_id']} | `{t['nr'].name}` | {how} | {m['total_timesteps']:,} | "
                  f"{m.get('best_timesteps', 0):,} | {m['success_greedy']:.1%} | {m['success_sampled']:.1%} | "
                  f"{m.get('eval_episodes', '-')} | {m.get('fps', float('nan')):.0f} | `{short_key(t['nr'])}` |")
    md.append("")
    for env in sorted({t["env"] for t in teachers}):
        md += paper_teacher_line(env)
    return md


def threshold_table(teachers: list[dict]) -> list[str]:
    """Env steps and training wall clock at which each run's validation success first reached a level."""
    md = ["### Time to a validation success", "",
          "First validation at or above each level (env steps / training minutes on the machine that ran it); "
          "`-` where the run never got there.", "",
          "| env | node | run | state | steps trained | " + " | ".join(f">= {t:.0%}" for t in THRESHOLDS) + " | key |",
          "|---|---|---|---|---|" + "---|" * len(THRESHOLDS) + "---|"]
    for t in teachers:
        curve = t["curve"]
        if curve is None or curve.empty or "loaded_from" in t["metrics"]:
            continue
        cells = []
        for level in THRESHOLDS:
            hit = curve[curve["val_success"] >= level]
            cells.append("-" if hit.empty else f"{int(hit['timesteps'].iloc[0]):,} / {hit['wall_s'].iloc[0] / 60:.1f} min")
        md.append(f"| {t['env']} | `{t['nr'].name}` | {recipe(t['config'])} | {t['state']} | "
                  f"{int(curve['timesteps'].iloc[-1]):,} | " + " | ".join(cells) + f" | `{short_key(t['nr'])}` |")
    return md + [""]


def plot_curves(teachers: list[dict], path) -> None:
    """One row per env: validation success against env steps and against training wall clock."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    with_curve = [t for t in teachers if t["curve"] is not None and not t["curve"].empty]
    envs = sorted({t["env"] for t in with_curve})
    fig, axes = plt.subplots(len(envs), 2, figsize=(11, 3.4 * len(envs)), squeeze=False)
    for (ax_steps, ax_wall), env in zip(axes, envs):
        for t in (t for t in with_curve if t["env"] == env):
            label = f"{t['nr'].name} ({short_key(t['nr'])}{', still training' if t['state'] != 'finished' else ''})"
            ax_steps.plot(t["curve"]["timesteps"], t["curve"]["val_success"], marker=".", label=label)
            ax_wall.plot(t["curve"]["wall_s"] / 60, t["curve"]["val_success"], marker=".", label=label)
        ax_steps.set_xlabel("env steps")
        ax_wall.set_xlabel("training wall clock (min)")
        for ax in (ax_steps, ax_wall):
            ax.set_ylabel(f"validation success, {env.removeprefix('MiniGrid-')}", fontsize=8)
            ax.set_ylim(-0.02, 1.02)
        ax_steps.legend(fontsize=6, loc="best")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def teacher_section_across(ctx: ReportContext) -> list[str]:
    """Every teacher run of the report's pipelines: references, learning curves, time to success."""
    teachers = teacher_runs(ctx)
    if not teachers:
        return []
    ctx.data["teacher"] = {short_key(t["nr"]): {"node": t['nr'].name, "state": t["state"],
                                                "env": t["env"], "metrics": t["metrics"]} for t in teachers}
    md = references_table(teachers)
    if any(t["curve"] is not None and not t["curve"].empty for t in teachers):
        fig = ctx.save_figure("learning_curves.png", lambda path: plot_curves(teachers, path))
        md += [f"![learning curves of every teacher run]({fig})", "",
               "Validation: each run's `validate_episodes` episodes on its env every `validate_every` steps "
               "(its config); the curve of a run still training is read from its checkpoint state.", ""]
    return md + threshold_table(teachers)


def plot_teacher_curve(curve: pd.DataFrame, metrics: dict, config: dict, level: float, path) -> None:
    """Validation success against env steps, the frozen best checkpoint's evaluation at the end, and the
    stated level every row below the teacher needs (:func:`synth.report.summary.teacher_level`)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from synth.report.style import BODY_PT

    mode = metrics.get("reference_mode", config.get("reference_mode", "sampled"))
    fig, ax = plt.subplots(figsize=(8, 3.6))
    ax.plot(curve["timesteps"], curve["val_success"], marker="o", ms=3,
            label=f"validation success ({mode}, {config.get('validate_episodes', '?')} episodes)")
    ends = [sum(p["steps"] for p in config.get("curriculum", [])[: i + 1]) for i in range(len(config.get("curriculum", [])))]
    for end in ends[:-1]:
        ax.axvline(end, color="grey", ls=":", lw=1)
    ax.axhline(level, color="#d62728", ls="--", lw=1, label=f"stated level {level:.0%} sampled (rows below need it)")
    x = metrics.get("best_timesteps")  # the frozen checkpoint's place on the curve
    x = float(curve["timesteps"].iloc[-1]) if x is None else float(x)
    for m, marker in (("sampled", "D"), ("greedy", "s")):
        if f"success_{m}" in metrics:
            ax.plot([x], [metrics[f"success_{m}"]], marker=marker, ls="none", ms=7,
                    label=f"best checkpoint, {m}: {metrics[f'success_{m}']:.0%} ({metrics.get('eval_episodes', '?')} episodes)")
    ax.set_xlabel("env steps" + (" (dotted: curriculum phase ends)" if len(ends) > 1 else ""), fontsize=BODY_PT)
    ax.set_ylabel(f"success on {metrics.get('env_id', '').removeprefix('MiniGrid-')}", fontsize=BODY_PT)
    ax.set_ylim(-0.02, 1.02)
    ax.tick_params(labelsize=BODY_PT - 1)
    ax.legend(loc="best", fontsize=BODY_PT - 2)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def teacher_figure(ctx: ReportContext, node: str, run) -> str | None:
    """A teacher node's learning curve with its final evaluation and the stated level, drawn from its
    ``curve.csv``; the run's own PNG where it has no curve (a loaded teacher)."""
    from synth.report.summary import teacher_level

    listed = {f["path"] for f in run.manifest.get("files", [])}
    if "curve.csv" not in listed:
        return ctx.figure(run, "learning_curve.png", node)
    curve = pd.read_csv(run.file("curve.csv"))
    if curve.empty:
        return ctx.figure(run, "learning_curve.png", node)
    return ctx.save_figure(f"{node}_learning_curve.png", lambda path: plot_teacher_curve(
        curve, run.metrics, run.manifest.get("config", {}), teacher_level(ctx), path))
