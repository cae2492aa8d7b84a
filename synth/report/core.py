"""Build ``reports/<pipeline>/REPORT.md`` from the cached runs of a pipeline.

Nothing is computed here that a stage did not store: every number is read from a run's
manifest (or a file the manifest lists), and every table row names the run key it came from.
Evaluate nodes whose names differ only by a ``_s<seed>`` suffix are one row, mean +- std
over those seeds. Nodes that have not run with the pipeline's current config are listed.
"""

from __future__ import annotations

import re
import shutil
import time
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from synth import __version__
from synth.artifacts import save_json
from synth.pipeline.runner import Pipeline, cached_run
from synth.pipeline.store import Run

#: Reference numbers quoted from the chapter, by table and row label: "return / SR % / collapse".
#: A report table names its paper table with ``paper: "5.4"`` in the pipeline's ``report.tables``.
PAPER_TABLES = {
    "5.4": {
        "Teacher (reference)": "0.190 / 21.5 / —",
        "Saliency graph (ours)": "0.248 ± 0.062 / 28.5 ± 7.4 / 0.31",
        "Random decomposition": "0.162 ± 0.001 / 18.5 ± 0.0 / 0.16",
        "Raw observation clustering": "0.162 ± 0.018 / 17.0 ± 1.8 / 0.28",
        "Hidden-state clustering": "0.147 ± 0.039 / 16.8 ± 3.7 / 0.14",
        "No temporal smoothing": "0.055 ± 0.028 / 7.0 ± 3.4 / 0.38",
        "Monolithic (std. HP)": "0.000 / 0.0 / —",
        "Monolithic (teacher HP)": "0.000 / 0.0 / —",
    },
    "5.5": {  # the paper's H sweep is on its K=5 graph
        "H=1": "0.213 / 24.0 / 0.54", "H=5": "0.277 / 31.5 / 0.60", "H=10": "0.273 / 31.0 / 0.44",
        "H=20": "0.267 / 30.5 / 0.50", "H=50": "0.270 / 31.5 / 0.56",
        "K=2": "0.473 ± 0.031 / 54.2 ± 3.4 / 0.39", "K=3": "0.324 ± 0.009 / 37.0 ± 1.0 / 0.41",
        "K=4": "0.273 ± 0.054 / 31.3 ± 6.3 / 0.32", "K=5": "0.248 ± 0.062 / 28.5 ± 7.4 / 0.31",
        "K=6": "0.227 / 26.0 / 0.31",
        "HMM segmentation (K=2, H=10)": "0.398 ± 0.038 / 45.7 ± 4.3 / —",
    },
}

SEED_SUFFIX = re.compile(r"^(?P<row>.+)_s(?P<seed>\d+)$")


def _fmt(values: list[float], digits: int = 3) -> str:
    if not values:
        return "-"
    if len(values) == 1:
        return f"{values[0]:.{digits}f}"
    return f"{np.mean(values):.{digits}f} ± {np.std(values):.{digits}f}"


def _row_label(row: str, pipe: Pipeline) -> str:
    return str(pipe.report.get("labels", {}).get(row, row))


def markdown_table(df: pd.DataFrame) -> str:
    """A DataFrame as a Markdown table, floats with one decimal.

    >>> print(markdown_table(pd.DataFrame({"a": [1.25], "b": ["x"]})))
    | a | b |
    |---|---|
    | 1.2 | x |
    """
    cell = lambda v: f"{v:.1f}" if isinstance(v, float) else str(v)  # noqa: E731
    lines = ["| " + " | ".join(map(str, df.columns)) + " |", "|" + "---|" * len(df.columns)]
    lines += ["| " + " | ".join(cell(v) for v in row) + " |" for row in df.itertuples(index=False)]
    return "\n".join(lines)


def _copy_figure(run: Run, name: str, dest: Path, prefix: str) -> str | None:
    src = run.path / name
    if not src.is_file():
        return None
    target = dest / f"{prefix}_{name}"
    shutil.copyfile(src, target)
    return target.name


def _finetune_steps(runs: dict[str, Run], evaluate_node: str) -> int:
    """Fine-tuning steps behind an evaluated student (0 when it was evaluated straight after distillation)."""
    ref = runs[evaluate_node].manifest.get("inputs", {}).get("student", {})
    student = runs.get(ref.get("node", ""))
    if student is None or student.stage != "finetune":
        return 0
    return int(student.metrics.get("steps", 0))


def _sweep_figure(rows: list[str], groups: dict[str, list[str]], runs: dict[str, Run], dest: Path,
                  index: int) -> str | None:
    """Success and return against K or H when the rows of a table sweep one of them (Fig. 5.13)."""
    if len(rows) < 3:
        return None
    ms = {row: [runs[n].metrics for n in groups[row]] for row in rows}
    for axis in ("k", "horizon"):
        values = [m[0].get(axis) for m in ms.values()]
        others = {m[0].get("horizon" if axis == "k" else "k") for m in ms.values()}
        if len(set(values)) == len(values) and len(others) == 1 and None not in values:
            break
    else:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    order = sorted(rows, key=lambda r: ms[r][0][axis])
    x = [ms[r][0][axis] for r in order]
    fig, ax = plt.subplots(figsize=(5, 3.2))
    for key, label in (("success_rate", "success rate"), ("return_mean", "return")):
        mean = [np.mean([m[key] for m in ms[r]]) for r in order]
        std = [np.std([m[key] for m in ms[r]]) for r in order]
        ax.errorbar(x, mean, yerr=std, marker="o", capsize=3, label=label)
    ax.set_xlabel("number of specialists K" if axis == "k" else "commitment horizon H")
    ax.set_xticks(x)
    ax.legend(fontsize=8)
    fig.tight_layout()
    name = f"sweep_{index}_{axis}.png"
    fig.savefig(dest / name, dpi=120)
    plt.close(fig)
    return name


def build_report(pipe: Pipeline, out_dir: str | Path = "reports") -> Path:
    """Write the report of ``pipe`` and return the path of its REPORT.md.

    Args:
        pipe: A loaded pipeline.
        out_dir: Parent folder; the report goes to ``out_dir/<pipeline>/``.
    """
    dest = Path(out_dir) / pipe.name
    if dest.exists():
        shutil.rmtree(dest)
    dest.mkdir(parents=True)
    runs: dict[str, Run] = {}
    missing: list[str] = []
    for name in pipe.nodes:
        run = cached_run(pipe, name)
        if run is None:
            missing.append(name)
        else:
            runs[name] = run
    data: dict[str, Any] = {"pipeline": pipe.name, "generated": time.strftime("%Y-%m-%d %H:%M:%S"),
                            "synth": __version__, "runs": {n: r.key for n, r in runs.items()}, "missing": missing}
    md = [f"# Report: pipeline `{pipe.name}`", "",
          f"{pipe.description}".strip(), "",
          (f"Overrides: `{' '.join('--set ' + o for o in pipe.overrides)}`." if pipe.overrides else ""), "",
          f"Generated {data['generated']} by synth {__version__} from the cached runs under "
          f"`{pipe.store.root}`. Every number below is read from a run's manifest; the `key` columns "
          "name the run (`synth inspect KEY`).", ""]
    if missing:
        md += [f"**Not run yet** (no cached run with the current config): {', '.join(f'`{m}`' for m in missing)}.", ""]
    else:
        md += ["Every stage of the pipeline has a cached run.", ""]
    by_stage: dict[str, list[str]] = defaultdict(list)
    for name, run in runs.items():
        by_stage[run.stage].append(name)

    teacher_rows: dict[str, dict] = {}
    for name in by_stage.get("teacher", []):
        m, run = runs[name].metrics, runs[name]
        md += [f"## Teacher `{name}`", "",
               "| env | budget (steps) | mode | return | success (%) | episodes | key |", "|---|---|---|---|---|---|---|"]
        for mode in ("greedy", "sampled"):
            md.append(f"| {m.get('env_id')} | {m.get('total_timesteps', m.get('steps', '-'))} | {mode} | "
                      f"{m.get(f'return_{mode}', float('nan')):.3f} | {100 * m.get(f'success_{mode}', float('nan')):.1f} | "
                      f"{m.get('eval_episodes', '-')} | `{run.key[:12]}` |")
        md += ["", f"Later stages roll the teacher out **{m.get('reference_mode')}** (its reference mode).", ""]
        fig = _copy_figure(run, "learning_curve.png", dest, name)
        if fig:
            md += [f"![teacher learning curve]({fig})", ""]
        ref = m.get("reference_mode", "sampled")
        teacher_rows[name] = {"return": m.get(f"return_{ref}"), "success_pct": 100 * m.get(f"success_{ref}", 0.0),
                       "key": run.key[:12]}
        data.setdefault("teacher", {})[name] = m

    for name in by_stage.get("masking", []):
        m, run = runs[name].metrics, runs[name]
        md += [f"## Masking check `{name}`", "", "| condition | success (%) | episodes | key |", "|---|---|---|---|"]
        for cond in ("unmasked", "top", "random"):
            if f"success_{cond}" in m:
                md.append(f"| {cond} | {100 * m[f'success_{cond}']:.1f} | {m.get(f'episodes_{cond}', '-')} | `{run.key[:12]}` |")
        md += ["", f"Top: the {100 * m.get('fraction', 0.2):.0f}% most salient input components of each frame set to "
               f"{m.get('mask_value')}; random: as many random components. Paper: FourRooms top-masked 4% vs random "
               "~39% (unmasked mid-fifties); MemoryS13 0% vs ~53%.", ""]
        data.setdefault("masking", {})[name] = m

    for name in by_stage.get("saliency", []):
        fig = _copy_figure(runs[name], "saliency_phases.png", dest, name)
        if fig:
            md += [f"## Saliency `{name}` (Fig. 5.9 analogue)", "", f"![saliency]({fig})", ""]

    for name in by_stage.get("regimes", []):
        run, m = runs[name], runs[name].metrics
        table = pd.read_csv(run.file("regimes.csv"))
        md += [f"## Regimes `{name}` (Table 5.3 analogue)", "",
               f"feature **{m['feature']}**, method **{m['method']}**, smoothing {'on' if m.get('smoothing', True) else 'off'}, "
               f"K={m['k']} (silhouette-selected: {m['selected_k']}), silhouette "
               f"{'n/a' if m['silhouette'] is None else format(m['silhouette'], '.3f')}, {m['frames']} frames, key `{run.key[:12]}`. "
               f"Mean segment length raw {m['mean_segment_raw']:.2f} -> smoothed {m['mean_segment_smoothed']:.2f}; "
               f"switches per 100 steps {m['switches_per_100_raw']:.1f} -> {m['switches_per_100_smoothed']:.1f}. "
               "Paper (KeyCorridorS3R3): K=5, silhouette 0.295, sizes 10.4 / 50.8 / 11.0 / 24.7 / 3.0 %.", "",
               markdown_table(table), ""]
        for fig_name, title in (("pca.png", "Fig. 5.10 analogue"), ("timelines.png", "Fig. 5.11 analogue")):
            fig = _copy_figure(run, fig_name, dest, name)
            if fig:
                md += [f"![{title}]({fig})", ""]
        data.setdefault("regimes", {})[name] = m

    groups: dict[str, list[str]] = defaultdict(list)
    for name in by_stage.get("evaluate", []):
        match = SEED_SUFFIX.match(name)
        groups[match["row"] if match else name].append(name)
    tables = pipe.report.get("tables") or {"Evaluation (Table 5.4 analogue)": list(groups)}
    data["evaluation"] = {}
    for t_index, (title, spec) in enumerate(tables.items()):
        # a table is a list of rows, or {rows: [...], teacher: NODE} to name its reference teacher
        wanted = spec.get("rows", []) if isinstance(spec, dict) else list(spec)
        if isinstance(spec, dict):
            teacher_row = teacher_rows.get(spec.get("teacher", ""))
        else:  # by default the first table carries the (first) teacher's reference row
            teacher_row = next(iter(teacher_rows.values()), None) if t_index == 0 else None
        # the chapter's numbers only where a table names its paper table (a pipeline on another env has none)
        paper = PAPER_TABLES.get(str(spec.get("paper", ""))) if isinstance(spec, dict) else None
        present = [row for row in wanted if row in groups]
        absent = [row for row in wanted if row not in groups]
        show_teacher = teacher_row is not None
        if not present and not show_teacher:
            continue
        header = "| condition | return ↑ | SR (%) ↑ | decision entropy | collapse ↓ | switch rate | K | H | fine-tune steps | seeds | keys |"
        rule = "|---|---|---|---|---|---|---|---|---|---|---|"
        if paper:
            header, rule = header + " paper: return / SR (%) / collapse |", rule + "---|"
        cite = (lambda label: f" {paper.get(label, '—')} |") if paper else (lambda label: "")
        md += [f"## {title}", "", header, rule]
        if show_teacher:
            md.append(f"| Teacher (reference) | {teacher_row['return']:.3f} | {teacher_row['success_pct']:.1f} | — | — | — "
                      f"| — | — | — | 1 | `{teacher_row['key']}` |" + cite("Teacher (reference)"))
        episodes = mode = None
        for row in present:
            nodes = groups[row]
            ms = [runs[n].metrics for n in nodes]
            episodes, mode = ms[0]["episodes"], ms[0]["mode"]
            r = {"return": [x["return_mean"] for x in ms], "success_pct": [x["success_pct"] for x in ms],
                 "decision_entropy": [x["decision_entropy"] for x in ms], "collapse": [x["collapse"] for x in ms],
                 "switch_rate": [x["switch_rate"] for x in ms], "keys": [runs[n].key[:12] for n in nodes],
                 "finetune_steps": sorted({_finetune_steps(runs, n) for n in nodes})}
            data["evaluation"][row] = r
            graph = ms[0].get("kind") == "graph"
            md.append(f"| {_row_label(row, pipe)} | {_fmt(r['return'])} | {_fmt(r['success_pct'], 1)} | "
                      f"{_fmt(r['decision_entropy']) if graph else '—'} | {_fmt(r['collapse'], 2) if graph else '—'} | "
                      f"{_fmt(r['switch_rate']) if graph else '—'} | {ms[0]['k'] if graph else '—'} | "
                      f"{ms[0]['horizon'] if graph else '—'} | {', '.join(map(str, r['finetune_steps']))} | {len(nodes)} | "
                      f"{', '.join(f'`{k}`' for k in r['keys'])} |" + cite(_row_label(row, pipe)))
        md.append("")
        if episodes is not None:
            md.append(f"Rows evaluated over {episodes} episodes per seed, actions {mode} (the teacher's reference mode).")
        if absent:
            md.append(f"Not run yet in this table: {', '.join(_row_label(a, pipe) for a in absent)}.")
        fig = _sweep_figure(present, groups, runs, dest, t_index)
        if fig:
            md += ["", f"![{title}: success and return against the swept value]({fig})"]
        if paper:
            md.append(f"Paper column: the chapter's Table {spec['paper']} "
                      "(KeyCorridorS3R3, mean ± std over its seeds where it gives one), by row label.")
        md.append("")
    for row, nodes in groups.items():
        fig = _copy_figure(runs[nodes[0]], "call_trace.png", dest, nodes[0])
        if fig:
            md += [f"### Call trace of `{nodes[0]}` (Fig. 5.12 analogue)", "", f"![call trace]({fig})", ""]
    for name in by_stage.get("finetune", []):
        fig = _copy_figure(runs[name], "learning_curve.png", dest, name)
        if fig:
            md += [f"### Fine-tuning `{name}`", "", f"![fine-tuning curve]({fig})", ""]

    from synth.pipeline.registry import all_stages

    for spec in all_stages().values():  # sections the stages declare (synth.pipeline.registry.report_section)
        if spec.name in by_stage:
            for section in spec.report:
                md += section(runs, pipe, dest)
    md += ["## Provenance", "", "| stage | stage type | key | finished | duration (s) |", "|---|---|---|---|---|"]
    for name, run in runs.items():
        m = run.manifest
        md.append(f"| {name} | {run.stage} | `{run.key[:12]}` | {m.get('finished', '')} | {m.get('duration_s', 0):.1f} |")
    md.append("")
    (dest / "REPORT.md").write_text("\n".join(md))
    save_json(dest / "report.json", data)
    return dest / "REPORT.md"
