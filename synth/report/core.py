"""``synth report``: assemble the sections each stage declares into REPORT.md, REPORT.html and report.json.

Nothing is computed here that a stage did not store: every number is read from a run's
manifest (or a file the manifest lists) by the stage's own section
(``@report_section`` in ``synth/<stage>/stage.py``), and every table row names the run key it
came from. This module only orders the sections (pipeline order), writes the header, the list
of nodes not run yet, the verdicts of the pipeline's ``report.replication`` (:mod:`synth.report.replication`,
after every stage's section: its claims read rows of several stages), the benchmark outputs kept beside the
report and the provenance table.

One pipeline (``synth report -p P``) gives ``<runs root>/reports/P/``, from its nodes' current runs:
the runs root is git-ignored, so a clone stays clean; ``--out DIR`` writes ``DIR/P/`` instead (the
committed reference: ``synth report -p quick --out reports``). Several pipelines (``synth report
-p A -p B --name N``) give ``.../reports/N/`` from the stages' ``across`` sections, which read every
run of the pipelines' nodes (each config it was run with), e.g. the teacher report: every
teacher's curves and references and every masking check.

A one-pipeline report opens with a summary (:mod:`synth.report.summary`) and writes its numbers
beside it in ``numbers.json`` (:mod:`synth.report.compare`), which ``--compare`` checks against a
reference's.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from synth import __version__
from synth.artifacts import load_json, save_json
from synth.errors import ConfigError
from synth.pipeline.runner import Pipeline, cached_run
from synth.pipeline.store import PROVENANCE_SUFFIX, TENSORBOARD_DIR
from synth.report.context import ReportContext, short_key
from synth.report.html import write_html
from synth.report.compare import NUMBERS_FILE, machines, table_numbers
from synth.report.replication import replication_section
from synth.report.summary import resumes, summary_section

#: Folder under the runs root that reports go to by default.
REPORTS_DIR = "reports"
#: Folder beside a report under the runs root: one link per training node to its run's TensorBoard logs.
TENSORBOARD_LINKS = "tb"


def default_out(pipes: Pipeline | Sequence[Pipeline]) -> Path:
    """Where ``synth report`` writes without ``--out``: ``<runs root of the first pipeline>/reports``."""
    first = pipes if isinstance(pipes, Pipeline) else pipes[0]
    return Path(first.store.root) / REPORTS_DIR


def build_report(pipes: Pipeline | Sequence[Pipeline], out_dir: str | Path | None = None,
                 name: str | None = None, teacher_level: float | None = None) -> Path:
    """Write the report of one pipeline, or of several, and return the path of its REPORT.md.

    Args:
        pipes: A loaded pipeline, or several for a report across them.
        out_dir: Parent folder; the report goes to ``out_dir/<name>/`` (default: :func:`default_out`).
        name: The report's name; by default the pipeline's (required for several pipelines).
        teacher_level: Sampled success under which a teacher makes the rows below it uninformative
            (default: the pipeline's ``report.teacher_level``, else 0.8).

    Raises:
        ConfigError: Several pipelines and no ``name``.
    """
    pipes = (pipes,) if isinstance(pipes, Pipeline) else tuple(pipes)
    pipes = tuple({(p.name, p.path): p for p in pipes}.values())  # `-p a -p a` is one pipeline
    across = len(pipes) > 1
    if across and not name:
        raise ConfigError(f"a report over several pipelines ({', '.join(p.name for p in pipes)}) needs "
                          "a name: add `--name NAME` (it is written to reports/NAME/)")
    out_dir = default_out(pipes) if out_dir is None else Path(out_dir)
    ctx = ReportContext(pipes=pipes, dest=out_dir / (name or pipes[0].name),
                        settings={} if teacher_level is None else {"teacher_level": teacher_level})
    _clear(ctx.dest)
    ctx.data.update({"report": ctx.dest.name, "pipelines": [p.name for p in pipes],
                     "generated": time.strftime("%Y-%m-%d %H:%M:%S"), "synth": __version__})
    if across:
        md = _header_across(ctx)
    else:
        md = _header(ctx)
    for section in _sections(pipes, across):
        md += section(ctx)
    if not across:
        md += replication_section(ctx)  # the pipeline's own claims, read from the rows of every stage above
    md += _benchmarks(ctx.dest)
    if not across:
        md += _tensorboard(ctx)
        md += _provenance(ctx)
    ctx.data["files"] = sorted(ctx.files)
    (ctx.dest / "REPORT.md").write_text("\n".join(md))
    save_json(ctx.dest / NUMBERS_FILE, {"report": ctx.dest.name, "pipelines": ctx.data["pipelines"],
                                         "numbers": table_numbers(md),
                                         "keys": {n: r.key for n, r in ctx.runs.items()},
                                         "machines": machines(ctx.runs.values())})
    write_html(ctx, md)
    save_json(ctx.dest / "report.json", ctx.data)
    return ctx.dest / "REPORT.md"


def _sections(pipes: Sequence[Pipeline], across: bool) -> list[Callable[[ReportContext], list[str]]]:
    """The report sections of the pipelines' stages, in pipeline order (each stage's first node)."""
    specs = {}
    for pipe in pipes:
        for node in pipe.nodes.values():
            specs.setdefault(node.spec.name, node.spec)
    return [fn for spec in specs.values() for fn in (spec.report_across if across else spec.report)]


def _clear(dest: Path) -> None:
    """Remove what the previous report wrote into ``dest``; outputs of bench/ beside it stay.

    The previous ``report.json`` lists its figures; a report written before it did is taken to
    own every PNG that has no bench provenance record beside it.
    """
    dest.mkdir(parents=True, exist_ok=True)
    previous = dest / "report.json"
    listed = load_json(previous).get("files") if previous.is_file() else None
    figures = [dest / f for f in listed] if listed is not None else [
        p for p in dest.glob("*.png") if not p.with_name(p.name + PROVENANCE_SUFFIX).is_file()]
    for path in [*figures, dest / "REPORT.md", dest / "REPORT.html", dest / NUMBERS_FILE, previous]:
        path.unlink(missing_ok=True)
    if (dest / TENSORBOARD_LINKS).is_dir():
        for link in (dest / TENSORBOARD_LINKS).iterdir():
            if link.is_symlink():
                link.unlink()


def _tensorboard(ctx: ReportContext) -> list[str]:
    """Links ``tb/<node>`` beside a report under the runs root to each current run's TensorBoard folder.

    ``tensorboard --logdir <report>/tb`` then shows the pipeline's current runs named by their
    nodes alone (``finetune_mono``, not ``finetune/<key>/tb/finetune_mono``). A report written
    elsewhere (``--out reports``: committed) gets no links, which would dangle in another clone.
    """
    root = Path(ctx.pipe.store.root).resolve()
    dest = ctx.dest.resolve()
    if root not in dest.parents:
        return []
    linked = []
    for node, run in ctx.runs.items():
        logs = run.path / TENSORBOARD_DIR
        target = logs / node if (logs / node).is_dir() else logs  # runs made before tb/<node>: tb/ itself
        if not target.is_dir() or not any(target.iterdir()):
            continue
        inner = list(target.iterdir())
        if len(inner) == 1 and inner[0].is_dir():  # SB3's own run folder (the teacher's tb/<node>/teacher_0)
            target = inner[0]
        (dest / TENSORBOARD_LINKS).mkdir(exist_ok=True)
        link = dest / TENSORBOARD_LINKS / node
        link.symlink_to(os.path.relpath(target.resolve(), link.parent))
        linked.append(node)
    if not linked:
        return []
    return ["## TensorBoard", "", f"`tensorboard --logdir {ctx.dest / TENSORBOARD_LINKS}` shows this report's "
            f"training runs by node ({', '.join(f'`{n}`' for n in linked)}): `{TENSORBOARD_LINKS}/<node>` beside "
            "the report links each to its run's event files.", ""]


def _header(ctx: ReportContext) -> list[str]:
    pipe = ctx.pipe
    missing = []
    for node in pipe.nodes:
        run = cached_run(pipe, node)
        if run is None:
            missing.append(node)
        else:
            ctx.runs[node] = run
    ctx.data.update({"pipeline": pipe.name, "runs": {n: r.key for n, r in ctx.runs.items()}, "missing": missing})
    md = [f"# Report: pipeline `{pipe.name}`", "", pipe.description.strip(), ""]
    md += summary_section(ctx)
    md += ["## About this report", ""]
    if pipe.overrides:
        md += [f"Overrides: `{' '.join('--set ' + o for o in pipe.overrides)}`.", ""]
    md += [f"Generated {ctx.data['generated']} by synth {__version__} ({code_commit()}) from {_sources(ctx)}. "
           "Every number below is read from a run's manifest; the `key` columns name the run (`synth inspect KEY`).",
           ""]
    if missing:
        md += [f"**Not run yet** (no cached run with the current config): {', '.join(f'`{m}`' for m in missing)}.", ""]
    else:
        md += ["Every stage of the pipeline has a cached run.", ""]
    return md + _notes(pipe)


def _sources(ctx: ReportContext) -> str:
    """Where the report's runs came from: the runs root, the receipts, or both, with how many runs each gave."""
    store, total = ctx.pipe.store, len(ctx.runs)
    receipts = sum(r.receipt is not None for r in ctx.runs.values())
    cached = f"the cached runs under `{store.root}`"
    if not receipts:
        return cached
    from_receipts = f"the receipts in `{store.receipts}` ({receipts} of {total} runs: manifests and small outputs)"
    if receipts == total:
        return from_receipts
    return f"{cached} ({total - receipts} of {total} runs) and {from_receipts}"


def code_commit() -> str:
    """The git commit of the synth code making the report (``commit 3cc316b7a1e2``, ``+ uncommitted changes``
    where synth/ or pipelines/ differ from it), so that a report made from a worktree of an older commit
    (an expensive one, whose runs a later commit re-keys) says which code read its runs."""
    import subprocess

    tree = Path(__file__).resolve().parents[2]
    try:
        head = subprocess.run(["git", "-C", str(tree), "rev-parse", "--short=12", "HEAD"], capture_output=True,
                              text=True, timeout=30, check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(tree), "status", "--porcelain", "--", "synth", "pipelines"],
                               capture_output=True, text=True, timeout=30, check=True).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "not a git checkout"
    return f"commit {head}" + (" + uncommitted changes" if dirty else "")


def _header_across(ctx: ReportContext) -> list[str]:
    names = [p.name for p in ctx.pipes]
    command = "synth report " + " ".join(f"-p {n}" for n in names) + f" --name {ctx.dest.name}"
    roots = sorted({str(p.store.root) for p in ctx.pipes})
    md = [f"# Report `{ctx.dest.name}`: pipelines {', '.join(f'`{n}`' for n in names)}", "",
          f"Generated {ctx.data['generated']} by synth {__version__} ({code_commit()}) with `{command}` from every run of "
          f"these pipelines' nodes under {', '.join(f'`{r}`' for r in roots)} (each config a node was run "
          "with, and runs still in progress). Every number is read from a run's manifest or checkpoint; "
          "the `key` columns name the run (`synth inspect KEY`).", ""]
    md += [f"- `{p.name}`: {p.description.strip()}" for p in ctx.pipes] + [""]
    for pipe in ctx.pipes:
        md += _notes(pipe, heading=f"Notes from `{pipe.name}`")
    return md


def _notes(pipe: Pipeline, heading: str | None = None) -> list[str]:
    """The pipeline's ``report.notes``: paragraphs its author wrote about the experiment."""
    notes = [str(n).strip() for n in pipe.report.get("notes", [])]
    if not notes:
        return []
    return ([f"### {heading}", ""] if heading else []) + [line for n in notes for line in (n, "")]


def _benchmarks(dest: Path) -> list[str]:
    """Outputs of bench/ scripts kept in the report's folder, quoted verbatim with their provenance."""
    outputs = sorted(dest.glob("bench_*.txt"))
    if not outputs:
        return []
    md = ["## Benchmarks (bench/, outputs quoted verbatim)", ""]
    for path in outputs:
        record = path.with_name(path.name + PROVENANCE_SUFFIX)
        if record.is_file():
            p = load_json(record)
            origin = (f"`{p.get('command')}` at commit `{str(p.get('commit', '?'))[:12]}`, {p.get('date')}, "
                      f"{p.get('system', {}).get('cpu_count')} CPUs ({p.get('system', {}).get('platform')})")
        else:
            origin = "no provenance recorded (written before bench/ scripts recorded it)"
        md += [f"`{path.name}`: {origin}.", "", "```", path.read_text().strip(), "```", ""]
    return md


def _provenance(ctx: ReportContext) -> list[str]:
    """Each run: its key, numerics profile and machine, resumes the manifest records, when it finished."""
    md = ["## Provenance", "", "| stage | stage type | key | numerics | CPU | resumes | finished | duration (s) |",
          "|---|---|---|---|---|---|---|---|"]
    described: dict[str, str] = {}
    for name, run in ctx.runs.items():
        m = run.manifest
        numerics = m.get("numerics") if isinstance(m.get("numerics"), dict) else {}
        if numerics.get("profile"):
            described.setdefault(str(numerics["profile"]), str(numerics.get("description", "")))
        md.append(f"| {name} | {run.stage} | `{short_key(run)}` | {numerics.get('profile', '—')} | "
                  f"{numerics.get('cpu_model') or '—'} | {resumes(run) or '—'} | {m.get('finished', '')} | "
                  f"{m.get('duration_s', 0):.1f} |")
    md.append("")
    md += [f"Numerics profile `{name}`: {text} (`synth inspect KEY` prints what each run ran with)." for name, text in
           described.items()]
    return md + [""]
