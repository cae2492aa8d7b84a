"""The evaluation tables of ``synth report`` (Table 5.4 and 5.5 analogues) and their figures.

Evaluate nodes whose names differ only by a ``_s<seed>`` suffix (a ``matrix`` over ``seed``
names them so) are one row: mean ± sample std [95% t-interval of the mean] over those seeds,
n in the seeds column. The pipeline's ``report.tables`` groups rows into tables; a table may name its
reference teacher (a row on top) and the chapter's table whose numbers stand beside ours, which
they do only where the table's runs are on the env the chapter measured (``paper.yaml``).
"""

from __future__ import annotations

import re

import numpy as np
import pandas as pd

from synth.pipeline.store import Run
from synth.report.context import ReportContext, fmt_mean_std, short_key
from synth.report.paper import PaperEntry, paper_entry
from synth.report.summary import RESUMED_MARK, resumed_rows
from synth.report.tables import TableSpec, seed_groups, table_specs

#: How the paper column names the fields of ``paper.yaml`` rows.
PAPER_TITLES = {"return": "return", "sr_pct": "SR (%)", "entropy": "entropy", "collapse": "collapse"}

HEADER = ("| condition | return ↑ | SR (%) ↑ | SR greedy / sampled (%) | decision entropy | collapse ↓ | switch rate | K | H "
          "| params: student / pool / router | fine-tune steps | seeds | keys |")
COLUMNS = 13


def _finetune_steps(ctx: ReportContext, evaluate_node: str) -> int:
    """Fine-tuning steps behind an evaluated student (0 when it was evaluated straight after distillation)."""
    ref = ctx.runs[evaluate_node].manifest.get("inputs", {}).get("student", {})
    student = ctx.runs.get(ref.get("node", ""))
    if student is None or student.stage != "finetune":
        return 0
    return int(student.metrics.get("steps", 0))


def _row_numbers(ctx: ReportContext, nodes: list[str]) -> dict:
    ms = [ctx.runs[n].metrics for n in nodes]
    return {"return": [x["return_mean"] for x in ms], "success_pct": [x["success_pct"] for x in ms],
            "decision_entropy": [x["decision_entropy"] for x in ms], "collapse": [x["collapse"] for x in ms],
            "switch_rate": [x["switch_rate"] for x in ms], "keys": [ctx.runs[n].key[:12] for n in nodes],
            "greedy": [x["success_pct_greedy"] for x in ms if "success_pct_greedy" in x],
            "sampled": [x["success_pct_sampled"] for x in ms if "success_pct_sampled" in x],
            "finetune_steps": sorted({_finetune_steps(ctx, n) for n in nodes})}


def _row_line(label: str, r: dict, first: dict, seeds: int) -> str:
    graph = first.get("kind") == "graph"
    dash = "—"
    modes = (f"{fmt_mean_std(r['greedy'], 1)} / {fmt_mean_std(r['sampled'], 1)}"
             if r.get("greedy") and r.get("sampled") else dash)
    router = (f"{first.get('router_params', '?')}+{first.get('router_frozen_params', 0)} frozen" if graph
              else f"unit {first['unit']} alone" if first.get("kind") == "unit"
              else f"matched to {first.get('match', 'pool')}")
    params = (f"{first['student_params']} / {first.get('pool_params', '?')} / {router}" if "student_params" in first else dash)
    return (f"| {label} | {fmt_mean_std(r['return'])} | {fmt_mean_std(r['success_pct'], 1)} | {modes} | "
            f"{fmt_mean_std(r['decision_entropy']) if graph else dash} | {fmt_mean_std(r['collapse'], 2) if graph else dash} | "
            f"{fmt_mean_std(r['switch_rate']) if graph else dash} | {first['k'] if graph else dash} | "
            f"{first['horizon'] if graph else dash} | {params} | {', '.join(map(str, r['finetune_steps']))} | {seeds} | "
            f"{', '.join(f'`{k}`' for k in r['keys'])} |")


def _teacher_line(run: Run) -> str:
    m = run.metrics
    ref = m.get("reference_mode", "sampled")
    return (f"| Teacher (reference) | {m.get(f'return_{ref}'):.3f} | {100 * m.get(f'success_{ref}', 0.0):.1f} | "
            f"{100 * m.get('success_greedy', 0.0):.1f} / {100 * m.get('success_sampled', 0.0):.1f} | — | — | — "
            f"| — | — | — | — | 1 | `{short_key(run)}` |")


def _table_env(ctx: ReportContext, teacher: Run | None, present: list[str], groups: dict[str, list[str]]) -> str | None:
    """The env of a table's runs: its teacher's, else its first row's."""
    run = teacher or (ctx.runs[groups[present[0]][0]] if present else None)
    return ctx.env_of(run) if run is not None else None


def render_table(ctx: ReportContext, spec: TableSpec, groups: dict[str, list[str]], index: int) -> list[str]:
    """One evaluation table: teacher row, a row per condition, the paper column where env and table match."""
    teacher = ctx.runs.get(spec.teacher) if spec.teacher else None
    present = [row for row in spec.rows if row in groups]
    absent = [row for row in spec.rows if row not in groups]
    if not present and teacher is None:
        return []
    cite: PaperEntry | None = paper_entry(spec.paper, _table_env(ctx, teacher, present, groups)) if spec.paper else None
    header, rule = HEADER, "|---" * COLUMNS + "|"
    if cite:
        header += f" paper: {' / '.join(PAPER_TITLES.get(c, c) for c in cite.columns)} |"
        rule += "---|"
    suffix = (lambda label: f" {cite.cell(label)} |") if cite else (lambda label: "")
    md = [f"## {spec.title}", "", header, rule]
    if teacher is not None:
        md.append(_teacher_line(teacher) + suffix("Teacher (reference)"))
    first, resumed = None, False
    for row in present:
        nodes = groups[row]
        first = ctx.runs[nodes[0]].metrics
        numbers = _row_numbers(ctx, nodes)
        ctx.data.setdefault("evaluation", {})[row] = numbers
        mark = f" {RESUMED_MARK}" if resumed_rows(ctx, nodes) else ""
        resumed |= bool(mark)
        md.append(_row_line(ctx.label(row) + mark, numbers, first, len(nodes)) + suffix(ctx.label(row)))
    md.append("")
    if resumed:
        md.append(f"{RESUMED_MARK} The row depends on a run resumed on an env that cannot be checkpointed (its manifest "
                  "records `resumes`): not bit-identical to an uninterrupted run of the same key.")
    if first is not None:
        md.append(f"Rows evaluated over {first['episodes']} episodes per seed, actions {first['mode']} "
                  "(the teacher's reference mode). Rows over several seeds: mean ± sample standard deviation "
                  "[95% confidence interval of the mean, t-distribution], n in the seeds column.")
    if absent:
        md.append(f"Not run yet in this table: {', '.join(ctx.label(a) for a in absent)}.")
    fig = sweep_figure(ctx, present, groups, index)
    if fig:
        md += ["", f"![{spec.title}: success and return against the swept value]({fig})"]
    if cite:
        md.append(f"Paper column: the chapter's {cite.source}, by row label.")
    return md + [""]


def _sweep_axis(ms: dict[str, list[dict]]) -> str | None:
    """``k`` or ``horizon`` when the rows take distinct values of one and share the other."""
    for axis, other in (("k", "horizon"), ("horizon", "k")):
        values = [m[0].get(axis) for m in ms.values()]
        if None not in values and len(set(values)) == len(values) and len({m[0].get(other) for m in ms.values()}) == 1:
            return axis
    return None


def sweep_figure(ctx: ReportContext, rows: list[str], groups: dict[str, list[str]], index: int) -> str | None:
    """Success and return against K or H when the rows of a table sweep one of them (Fig. 5.13)."""
    if len(rows) < 3:
        return None
    ms = {row: [ctx.runs[n].metrics for n in groups[row]] for row in rows}
    axis = _sweep_axis(ms)
    if axis is None:
        return None

    def draw(path) -> None:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        order = sorted(rows, key=lambda r: ms[r][0][axis])
        x = [ms[r][0][axis] for r in order]
        fig, ax = plt.subplots(figsize=(5, 3.2))
        for key, label in (("success_rate", "success rate"), ("return_mean", "return")):
            mean = [np.mean([m[key] for m in ms[r]]) for r in order]
            std = [np.std([m[key] for m in ms[r]], ddof=1) if len(ms[r]) > 1 else 0.0 for r in order]
            ax.errorbar(x, mean, yerr=std, marker="o", capsize=3, label=label)
        ax.set_xlabel("number of specialists K" if axis == "k" else "commitment horizon H")
        ax.set_ylabel("success rate / return (mean ± std over seeds)", fontsize=8)
        ax.set_xticks(x)
        ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(path, dpi=120)
        plt.close(fig)

    return ctx.save_figure(f"sweep_{index}_{axis}.png", draw)


def evaluation_section(ctx: ReportContext) -> list[str]:
    """Every evaluation table of the pipeline, then the call trace of each row's first seed."""
    groups = seed_groups(ctx.nodes("evaluate"))
    md: list[str] = []
    ctx.data["evaluation"] = {}
    for index, spec in enumerate(table_specs(ctx, groups)):
        md += render_table(ctx, spec, groups, index)
    for nodes in groups.values():
        fig = ctx.figure(ctx.runs[nodes[0]], "call_trace.png", nodes[0])
        if fig:
            md += [f"### Call trace of `{nodes[0]}` (Fig. 5.12 analogue)", "", f"![call trace]({fig})", ""]
    return md


def _cells(row, names: list[str], digits: int = 2) -> str:
    """``a/b/...`` of the row's values of ``names`` (``-`` where a value is missing)."""
    return "/".join("-" if name not in row or not np.isfinite(row[name]) else f"{row[name]:.{digits}f}" for name in names)


def diagnostics_lines(run: Run) -> list[str]:
    """The trainer's diagnostics over a fine-tuning run, read from its ``curve.csv`` (the same scalars as
    its TensorBoard events) at five points of training: training success, the router's entropy,
    usage and explained variance, and per unit its usage, explained variance, entropy and imitation KL
    (units in order, ``/``-separated). Empty for a run without a curve."""
    path = run.path / "curve.csv"
    if not path.is_file():
        return []
    curve = pd.read_csv(path)
    if curve.empty:
        return []
    units = sorted({int(m.group(1)) for c in curve.columns if (m := re.match(r"unit(\d+)/usage$", c))})
    routed = "router/entropy" in curve.columns
    router_usage = [c for c in curve.columns if re.match(r"router/usage\d+$", c)]
    picks = sorted({0, len(curve) // 4, len(curve) // 2, 3 * len(curve) // 4, len(curve) - 1})
    head = ("| steps | train SR | " + ("router entropy | router usage | router EV | " if routed else "")
            + "unit usage | unit EV | unit entropy | imitation KL |")
    md = ["Diagnostics over training (from `curve.csv`, the run's TensorBoard scalars; units in order, `/`-separated; "
          "EV: explained variance of the value head on the update's returns):", "", head,
          "|" + "---|" * (head.count("|") - 1)]
    for i in picks:
        row = curve.iloc[i]
        cells = [f"{int(row['steps'])}", f"{100 * row['train_success']:.1f}%"]
        if routed:
            cells += [f"{row['router/entropy']:.3f}", _cells(row, router_usage), f"{row.get('router/explained_variance', float('nan')):.2f}"]
        cells += [_cells(row, [f"unit{k}/usage" for k in units]), _cells(row, [f"unit{k}/explained_variance" for k in units]),
                  _cells(row, [f"unit{k}/entropy" for k in units]), _cells(row, [f"unit{k}/imitation_kl" for k in units], 3)]
        md.append("| " + " | ".join(cells) + " |")
    return md + [""]


def _teacher_of(ctx: ReportContext, run: Run) -> Run | None:
    """The teacher a fine-tuning run learned from (its ``teacher`` input), if the store has it."""
    ref = run.manifest.get("inputs", {}).get("teacher")
    return ctx.pipe.store.get(ref["stage"], ref["key"]) if isinstance(ref, dict) and "key" in ref else None


def plot_finetune_curves(curves: dict[str, pd.DataFrame], teacher: dict | None, path, title: str) -> None:
    """Training success and return against fine-tuning env steps, one line per seed (their mean in black
    when there are several), the teacher's level in its reference mode as a dashed line."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from synth.report.style import BODY_PT

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.4))
    for ax, column, name in ((axes[0], "train_success", "success rate"), (axes[1], "train_return", "return")):
        frames = [c for c in curves.values() if len(c) and column in c]
        for node, curve in curves.items():
            if len(curve) and column in curve:
                ax.plot(curve["steps"], curve[column], lw=1, alpha=0.6 if len(frames) > 1 else 1,
                        label=node if len(frames) > 1 else f"{node}")
        if len(frames) > 1 and all(len(f) == len(frames[0]) for f in frames):
            mean = np.mean([f[column].to_numpy() for f in frames], axis=0)
            ax.plot(frames[0]["steps"], mean, color="black", lw=2, label=f"mean of {len(frames)} seeds")
        if teacher is not None and teacher.get(column) is not None:
            ax.axhline(teacher[column], color="grey", ls="--", lw=1.2,
                       label=f"teacher ({teacher['mode']}, {teacher['episodes']} ep.): {teacher[column]:.2f}")
        ax.set_xlabel("fine-tuning env steps", fontsize=BODY_PT)
        ax.set_ylabel(f"training {name}, last 100 episodes", fontsize=BODY_PT)
        if column == "train_success":
            ax.set_ylim(-0.02, 1.02)
        ax.tick_params(labelsize=BODY_PT - 1)
        ax.legend(fontsize=BODY_PT - 2, loc="best")
    fig.suptitle(title, fontsize=BODY_PT + 1)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def finetune_section(ctx: ReportContext) -> list[str]:
    """Each fine-tuning row (nodes ``x``, ``x_s1``, ... are its seeds): its learning curves in one figure with
    the teacher's level as a reference line, then the trainer's diagnostics of each seed."""
    md: list[str] = []
    for row, nodes in seed_groups(ctx.nodes("finetune")).items():
        curves = {}
        for node in nodes:
            path = ctx.runs[node].path / "curve.csv"
            curves[node] = pd.read_csv(path) if path.is_file() else pd.DataFrame()
        teacher_run = _teacher_of(ctx, ctx.runs[nodes[0]])
        teacher = None
        if teacher_run is not None:
            m = teacher_run.metrics
            mode = m.get("reference_mode", "sampled")
            teacher = {"mode": mode, "episodes": m.get("eval_episodes", "?"),
                       "train_success": m.get(f"success_{mode}"), "train_return": m.get(f"return_{mode}")}
        heading = f"Fine-tuning `{row}`" + (f" ({len(nodes)} seeds: {', '.join(f'`{n}`' for n in nodes)})" if len(nodes) > 1 else "")
        md += [f"## {heading}", ""]
        if any(len(c) for c in curves.values()):
            title = f"fine-tuning {row}" + (f", {len(nodes)} seeds" if len(nodes) > 1 else "")
            fig = ctx.save_figure(f"{row}_learning_curve.png",
                                  lambda path: plot_finetune_curves(curves, teacher, path, title))
            md += [f"![fine-tuning curves of {row}]({fig})", "",
                   "Training success and return over the last 100 training episodes (the run's `curve.csv`); dashed: "
                   "the teacher's level in its reference mode, from its evaluation.", ""]
        else:
            fig = ctx.figure(ctx.runs[nodes[0]], "learning_curve.png", nodes[0])
            if fig:
                md += [f"![fine-tuning curve]({fig})", ""]
        for node in nodes:
            lines = diagnostics_lines(ctx.runs[node])
            if lines and len(nodes) > 1:
                md += [f"### `{node}`", ""]
            md += lines
    return md
