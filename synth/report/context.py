"""What a stage's report section sees, and the small helpers sections share.

A section (``@report_section(stage)`` in the stage's module) is ``fn(ctx) -> lines``: it reads
runs through ``ctx``, copies its figures beside the report with :meth:`ReportContext.figure`,
records its numbers in ``ctx.data`` (``report.json``) and returns Markdown lines.
"""

from __future__ import annotations

import shutil
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from synth.pipeline.runner import Pipeline
from synth.pipeline.store import Partial, Run

#: Input slots followed, in this order, to find the env of a run whose metrics do not name it.
ENV_SLOTS = ("teacher", "rollouts", "student", "saliency", "regimes")


@dataclass(frozen=True)
class NodeRun:
    """A run of a pipeline node, finished or (``partial``) still in its work folder."""

    pipeline: str
    node: str
    run: Run | None = None
    partial: Partial | None = None

    @property
    def key(self) -> str:
        """The run's key (the key prefix of its work folder while it is not finished)."""
        return self.run.key if self.run is not None else self.partial.key_prefix

    @property
    def name(self) -> str:
        """``pipeline.node``, how reports across pipelines name a run."""
        return f"{self.pipeline}.{self.node}"


@dataclass
class ReportContext:
    """The pipelines of one report, their current runs and where the report is written.

    Attributes:
        pipes: The report's pipelines (one for ``synth report -p P``).
        dest: The report's folder; figures are copied into it.
        runs: Node -> finished run with the node's current config (the first pipeline's).
        data: What ``report.json`` records; each section adds its numbers under its stage.
        files: Names of the files the report wrote into ``dest`` (figures), for the next rebuild.
        settings: The report's own settings (``teacher_level``), from ``synth report``'s options.
    """

    pipes: tuple[Pipeline, ...]
    dest: Path
    runs: dict[str, Run] = field(default_factory=dict)
    data: dict[str, Any] = field(default_factory=dict)
    files: list[str] = field(default_factory=list)
    settings: dict[str, Any] = field(default_factory=dict)

    @property
    def pipe(self) -> Pipeline:
        """The report's (first) pipeline."""
        return self.pipes[0]

    def nodes(self, stage: str) -> list[str]:
        """Nodes of ``stage`` with a current finished run, in pipeline order."""
        return [n for n, run in self.runs.items() if run.stage == stage]

    def label(self, row: str) -> str:
        """A row's label from the pipeline's ``report.labels`` (the node name by default)."""
        return str(self.pipe.report.get("labels", {}).get(row, row))

    def figure(self, run: Run, name: str, prefix: str) -> str | None:
        """Copy ``name`` of ``run`` beside the report as ``<prefix>_<name>``; None if the run has none."""
        src = run.path / name
        if not src.is_file():
            return None
        return self.save_figure(f"{prefix}_{name}", lambda target: shutil.copyfile(src, target))

    def figure_sections(self, stage: str, name: str, heading: str, alt: str) -> list[str]:
        """One section per node of ``stage`` whose run has the figure ``name``: ``## heading`` then the figure.

        ``heading`` is a format string of the node name, e.g. ``"Fine-tuning `{node}`"``.
        """
        md: list[str] = []
        for node in self.nodes(stage):
            fig = self.figure(self.runs[node], name, node)
            if fig:
                md += [f"## {heading.format(node=node)}", "", f"![{alt}]({fig})", ""]
        return md

    def save_figure(self, name: str, write: Callable[[Path], Any]) -> str:
        """Write a figure the report itself draws (``write(path)``) and return its file name."""
        write(self.dest / name)
        self.files.append(name)
        return name

    def env_of(self, run: Run) -> str | None:
        """The env a run was made on: its metrics' ``env_id``, else its upstream teacher's."""
        store = self.pipe.store
        seen: set[str] = set()
        while run is not None and run.key not in seen:
            seen.add(run.key)
            if run.metrics.get("env_id"):
                return str(run.metrics["env_id"])
            inputs = run.manifest.get("inputs", {})
            ref = next((inputs[s] for s in ENV_SLOTS if s in inputs), None)
            run = store.get(ref["stage"], ref["key"]) if ref else None
        return None

    def node_runs(self, stage: str, partials: bool = False) -> list[NodeRun]:
        """Every finished run (any config) of every node of ``stage`` in the report's pipelines.

        With ``partials``, also the work folder of each such node's current key not finished yet
        (a run still training), so its curve so far can be shown.
        """
        found: list[NodeRun] = []
        for pipe in self.pipes:
            for node, n in pipe.nodes.items():
                if n.spec.name != stage:
                    continue
                found += [NodeRun(pipe.name, node, run=r) for r in pipe.store.node_runs(stage, pipe.name, node, receipts=True)]
                if partials:
                    key = pipe.key(node)
                    found += [NodeRun(pipe.name, node, partial=p) for p in pipe.store.partials(stage)
                              if key.startswith(p.key_prefix)]
        return found


def seed_stats(values: list[float]) -> dict[str, float]:
    """Mean, sample standard deviation, 95% confidence interval of the mean (t-distribution) and n.

    With one value the spread is 0 and the interval is the value itself.

    >>> s = seed_stats([1.0, 2.0, 3.0])
    >>> s["mean"], s["std"], round(s["ci95_low"], 3), round(s["ci95_high"], 3), s["n"]
    (2.0, 1.0, -0.484, 4.484, 3)
    """
    from scipy import stats

    x = np.asarray(values, dtype=float)
    n = len(x)
    mean = float(x.mean()) if n else float("nan")
    if n < 2:
        return {"mean": mean, "std": 0.0, "ci95_low": mean, "ci95_high": mean, "n": n}
    std = float(x.std(ddof=1))
    half = float(stats.t.ppf(0.975, n - 1) * std / np.sqrt(n))
    return {"mean": mean, "std": std, "ci95_low": mean - half, "ci95_high": mean + half, "n": n}


def fmt_mean_std(values: list[float], digits: int = 3) -> str:
    """One value as is; several as mean ± sample std [95% t-interval of the mean]; none as ``-``.

    >>> fmt_mean_std([1.0, 3.0], 1)
    '2.0 ± 1.4 [-10.7, 14.7]'
    """
    if not values:
        return "-"
    if len(values) == 1:
        return f"{values[0]:.{digits}f}"
    s = seed_stats(values)
    return f"{s['mean']:.{digits}f} ± {s['std']:.{digits}f} [{s['ci95_low']:.{digits}f}, {s['ci95_high']:.{digits}f}]"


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


def short_key(run: Run | NodeRun) -> str:
    """The 12-character key prefix reports name runs by."""
    return run.key[:12]
