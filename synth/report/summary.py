"""The summary a pipeline's report opens with: what ran, the headline comparison, one sentence, warnings.

Everything here is read from the runs the report found (``ctx.runs``) and phrased by fixed rules,
so the sentence changes when the numbers do and nobody types it:

* **Headline rows** are the pipeline's evaluation rows (``evaluate``, then ``route_evaluate`` nodes; ``x_s0, x_s1, ..`` are
  the seeds of row ``x``), test split only, in the order of the report's tables, with the teacher on
  top. A row's success is the mean over its seeds with the 95% t-interval of the mean (n >= 2
  seeds), or one seed's success with the 95% Wilson interval over its episodes.
* **The sentence** names the row with the highest mean success and says of every other row
  whether the 95% interval of its difference to that row (Welch over seeds, else the normal
  interval of two proportions; :func:`synth.report.replication.difference`) lies below zero
  ("below it") or contains zero ("cannot be told apart from it"), then the same of the teacher.
* **Warnings**: a teacher whose sampled success is under the stated level (``teacher_level``, 0.8
  by default: ``synth report --teacher-level`` or the pipeline's ``report.teacher_level``) makes
  every row below it uninformative; runs whose manifest's numerics profile differs from the
  others' are named; rows that depend on a run whose manifest records ``resumes`` (a resume on an
  env that cannot be checkpointed, so the run is not the uninterrupted run its key names) are
  marked with a dagger, here and in the evaluation table.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field

from synth.pipeline.store import Run
from synth.report.context import ReportContext
from synth.report.replication import Row, difference
from synth.report.tables import seed_groups, table_specs

#: Sampled success under which a teacher makes every row below it uninformative (``--teacher-level``).
DEFAULT_TEACHER_LEVEL = 0.8
#: How the summary and the evaluation table mark a row that depends on a resumed, non-checkpointable run.
RESUMED_MARK = "†"


def teacher_level(ctx: ReportContext) -> float:
    """The stated teacher level: the report's setting, else the pipeline's ``report.teacher_level``, else 0.8."""
    level = ctx.settings.get("teacher_level")
    if level is None:
        level = ctx.pipe.report.get("teacher_level", DEFAULT_TEACHER_LEVEL)
    return float(level)


def ancestors(ctx: ReportContext, run: Run) -> list[Run]:
    """``run`` and every run upstream of it (its manifest's inputs, transitively), each once."""
    store, seen, order, todo = ctx.pipe.store, set(), [], [run]
    while todo:
        current = todo.pop(0)
        if current is None or current.key in seen:
            continue
        seen.add(current.key)
        order.append(current)
        todo += [store.get(ref["stage"], ref["key"]) for ref in current.manifest.get("inputs", {}).values()
                 if isinstance(ref, dict) and "stage" in ref and "key" in ref]
    return order


def resumes(run: Run) -> int:
    """Resumes the run's manifest records under ``resumes`` (a count, or a list of records); 0 without.

    Only resumes the store could not make exact are recorded there (an env with no checkpoint:
    Chromium, ViZDoom; the manifest's ``inexact_resume`` says why); a record marked ``"exact": true``
    does not count.
    """
    value = run.manifest.get("resumes")
    if isinstance(value, bool) or value is None:
        return int(bool(value))
    if isinstance(value, (int, float)):
        return int(value)
    if isinstance(value, (list, tuple)):
        return sum(1 for r in value if not (isinstance(r, dict) and r.get("exact")))
    return 1


def profile_of(run: Run) -> str | None:
    """The numerics profile of a run as one comparable string (its name and settings); None if unrecorded."""
    record = run.manifest.get("numerics")
    if record is None:
        return None
    if isinstance(record, dict):
        return json.dumps({"profile": record.get("profile"), "settings": record.get("settings")}, sort_keys=True)
    return json.dumps(record, sort_keys=True)


def profile_name(run: Run) -> str:
    record = run.manifest.get("numerics")
    if isinstance(record, dict):
        return str(record.get("profile", "?"))
    return "not recorded" if record is None else str(record)


@dataclass
class Headline:
    """One row of the headline: its label, the success behind it, its evaluate nodes and marks."""

    label: str
    row: Row
    nodes: list[str]
    teacher: bool = False
    marks: list[str] = field(default_factory=list)


def headline_rows(ctx: ReportContext) -> list[Headline]:
    """The teacher (reference mode) on top, then each test-split evaluation row in table order."""
    rows: list[Headline] = []
    for node in ctx.nodes("teacher"):
        m = ctx.runs[node].metrics
        mode = m.get("reference_mode", "sampled")
        if f"success_{mode}" not in m:
            continue
        label = "Teacher (reference)" if len(ctx.nodes("teacher")) == 1 else f"Teacher `{node}`"
        rows.append(Headline(label, Row(node, [100 * m[f"success_{mode}"]], [int(m.get("eval_episodes", 0))], [node]),
                             [node], teacher=True))
    groups = seed_groups(ctx.nodes("evaluate"))
    ordered = [r for spec in table_specs(ctx, groups) for r in spec.rows if r in groups] if groups else []
    groups.update({row: nodes for row, nodes in seed_groups(ctx.nodes("route_evaluate")).items() if row not in groups})
    ordered = list(dict.fromkeys(ordered + list(groups)))
    for name in ordered:
        nodes = groups[name]
        ms = [ctx.runs[n].metrics for n in nodes]
        if ms[0].get("split", "test") != "test" or any("success_pct" not in m for m in ms):
            continue
        rows.append(Headline(ctx.label(name), Row(name, [float(m["success_pct"]) for m in ms],
                                                  [int(m.get("episodes", 0)) for m in ms], nodes), nodes))
    return rows


def _pct(row: Row) -> str:
    mean, lo, hi = row.interval()
    return f"{mean:.1f}% [{lo:.1f}, {hi:.1f}]"


def _join(names: list[str]) -> str:
    return names[0] if len(names) == 1 else ", ".join(names[:-1]) + " and " + names[-1]


def sentence(rows: list[Headline]) -> str:
    """What the headline shows, in one sentence built by the rules of the module docstring.

    >>> a = Headline("graph", Row("g", [30.0, 34.0, 32.0], [50, 50, 50], []), [])
    >>> b = Headline("mono", Row("m", [90.0, 94.0, 92.0], [50, 50, 50], []), [])
    >>> t = Headline("Teacher (reference)", Row("t", [44.0], [50], []), [], teacher=True)
    >>> sentence([t, a, b])
    'mono has the highest success, 92.0% [87.0, 97.0] over 3 seeds; graph (32.0%) and the teacher (44.0%) are below it (the 95% intervals of their differences to it lie under 0).'
    >>> sentence([t, Headline("graph", Row("g", [46.0], [50], []), [])])
    'graph reaches 46.0% [33.0, 59.6] over 50 episodes; the teacher (44.0%) is level with it (the 95% interval of the difference to it contains 0).'
    """
    students = [h for h in rows if not h.teacher]
    if not students:
        return "No evaluation row has a run yet, so there is nothing to compare."
    best = max(students, key=lambda h: h.row.interval()[0])
    how = f"over {best.row.n} seeds" if best.row.n >= 2 else f"over {best.row.episodes[0]} episodes"
    by: dict[str, list[str]] = {"below": [], "level": [], "above": []}
    for h in [s for s in students if s is not best] + [t for t in rows if t.teacher]:
        _, lo, hi = difference(h.row, best.row)
        name = "the teacher" if h.label == "Teacher (reference)" else h.label
        by["below" if hi < 0 else "above" if lo > 0 else "level"].append(f"{name} ({h.row.interval()[0]:.1f}%)")
    if not by["below"] and not by["above"] and len(students) > 1:
        return (f"No row can be told apart from another: {best.label} has the highest mean, {_pct(best.row)} {how}, "
                f"but the 95% intervals of its differences to {_join(by['level'])} all contain 0.")
    head = (f"{best.label} has the highest success, {_pct(best.row)} {how}" if len(students) > 1
            else f"{best.label} reaches {_pct(best.row)} {how}")
    parts = [head]
    for key, verb, why in (("below", "below it", "lie under 0"), ("level", "level with it", "contain 0"),
                           ("above", "above it", "lie over 0")):
        names = by[key]
        if names:
            plural = len(names) > 1
            parts.append(f"{_join(names)} {'are' if plural else 'is'} {verb} (the 95% interval{'s' if plural else ''} "
                         f"of {'their differences' if plural else 'the difference'} to it "
                         f"{why if plural else why.replace('lie', 'lies').replace('contain', 'contains')})")
    return "; ".join(parts) + "."


def _what_ran(ctx: ReportContext) -> list[str]:
    runs = ctx.runs
    envs = sorted({e for r in runs.values() if (e := ctx.env_of(r))})
    budgets = []
    for node in ctx.nodes("teacher"):
        m = runs[node].metrics
        how = f"loaded from {m['loaded_from']}" if "loaded_from" in m else f"{int(m.get('total_timesteps', 0)):,} env steps"
        budgets.append(f"teacher `{node}` {how}")
    for stage, what in (("finetune", "fine-tuning"), ("route", "routing")):
        values = sorted({int(runs[n].metrics["steps"]) for n in ctx.nodes(stage) if "steps" in runs[n].metrics})
        if values:
            budgets.append(f"{what} {' / '.join(f'{v:,}' for v in values)} env steps per run")
    episodes = sorted({int(runs[n].metrics["episodes"]) for n in ctx.nodes("evaluate") if "episodes" in runs[n].metrics})
    if episodes:
        budgets.append(f"evaluation {' / '.join(map(str, episodes))} episodes per seed")
    seeds = sorted({int(r.manifest["seed"]) for r in runs.values() if isinstance(r.manifest.get("seed"), int)})
    lines = [f"- **Ran**: pipeline `{ctx.pipe.name}` on {', '.join(f'`{e}`' for e in envs) or 'no env recorded'}, "
             f"{len(runs)} of {len(ctx.pipe.nodes)} nodes; seeds {', '.join(map(str, seeds)) or '-'}."]
    if budgets:
        lines.append(f"- **Budgets**: {'; '.join(budgets)}.")
    profiles = {}
    for r in runs.values():
        record = r.manifest.get("numerics")
        if isinstance(record, dict):
            profiles.setdefault(profile_name(r), (record.get("description", ""), set()))[1].add(record.get("cpu_model") or "?")
    if profiles:
        lines.append("- **Numerics**: " + "; ".join(
            f"profile `{name}`" + (f" on {', '.join(sorted(cpus))}" if cpus else "") + (f": {desc}" if desc else "")
            for name, (desc, cpus) in profiles.items()) + ".")
    return lines


def _warnings(ctx: ReportContext, rows: list[Headline], weak: dict[str, list[Headline]]) -> list[str]:
    """The summary's warnings; ``weak``: :func:`_below_weak_teachers` of ``rows``."""
    out: list[str] = []
    level = teacher_level(ctx)
    for node, below in weak.items():
        run = ctx.runs[node]
        sampled = run.metrics["success_sampled"]
        for h in below:
            h.marks.append(f"⚠ teacher under {level:.0%}")
        for h in rows:
            if h.teacher and h.nodes == [node]:
                h.marks.append(f"⚠ under the stated {level:.0%}")
        names = ", ".join(h.label for h in below) or "none has run yet"
        out.append(f"**The teacher `{node}` reaches {sampled:.1%} sampled success "
                   f"({run.metrics.get('eval_episodes', '?')} episodes), below the stated level of {level:.0%}: "
                   f"every row below it is uninformative** ({names}). Its students imitate and fine-tune from a "
                   "teacher that has not learned the task, so their numbers say nothing about the method "
                   "(the level: `synth report --teacher-level`).")
    by_profile: dict[str | None, list[str]] = {}
    for node, run in ctx.runs.items():
        by_profile.setdefault(profile_of(run), []).append(node)
    if len(by_profile) > 1 and any(p is not None for p in by_profile):
        common = max(by_profile, key=lambda p: len(by_profile[p]))
        common_name = profile_name(ctx.runs[by_profile[common][0]])
        for profile, nodes in by_profile.items():
            if profile == common:
                continue
            name = profile_name(ctx.runs[nodes[0]])
            how = "recorded no numerics profile (made before profiles)" if profile is None else f"ran under `{name}`"
            out.append(f"**Numerics profile differs**: {', '.join(f'`{n}`' for n in nodes)} {how}, "
                       f"the other {len(by_profile[common])} runs under `{common_name}`; the same key under "
                       "another profile is another result, so these numbers are not comparable bit for bit.")
            for h in rows:
                if set(h.nodes) & set(nodes):
                    h.marks.append(f"numerics `{name}`")
    for h in rows:
        resumed = sorted({f"`{a.manifest.get('node', a.stage)}` {resumes(a)}x"
                          + (f" ({a.manifest['inexact_resume']})" if a.manifest.get("inexact_resume") else "")
                          for n in h.nodes for a in ancestors(ctx, ctx.runs[n]) if resumes(a)})
        if resumed:
            h.marks.append(f"{RESUMED_MARK} resumed")
            out.append(f"{RESUMED_MARK} **{h.label}** depends on runs resumed on an env that cannot be checkpointed, "
                       f"{', '.join(resumed)}: not bit-identical to an uninterrupted run of the same key.")
    return out


def resumed_rows(ctx: ReportContext, nodes: list[str]) -> bool:
    """Whether an evaluation row (its seeds' nodes) depends on a run with recorded ``resumes``."""
    return any(resumes(a) for n in nodes for a in ancestors(ctx, ctx.runs[n]))


def _below_weak_teachers(ctx: ReportContext, rows: list[Headline]) -> dict[str, list[Headline]]:
    """Each teacher node under the stated level (``teacher_level``) with the student rows that descend from it."""
    level = teacher_level(ctx)
    students = [h for h in rows if not h.teacher]
    out: dict[str, list[Headline]] = {}
    for node in ctx.nodes("teacher"):
        run = ctx.runs[node]
        sampled = run.metrics.get("success_sampled")
        if sampled is not None and sampled < level:
            out[node] = [h for h in students
                         if any(run.key == a.key for n in h.nodes for a in ancestors(ctx, ctx.runs[n]))]
    return out


def _the_rows(n: int, other: str = "") -> str:
    """'the row', 'the other row', 'the 3 rows', 'the other 3 rows'."""
    words = ["the", *([other] if other else []), *([] if n == 1 else [str(n)]), "row" if n == 1 else "rows"]
    return " ".join(words)


def shows(ctx: ReportContext, rows: list[Headline], weak: dict[str, list[Headline]]) -> str:
    """The sentence, led by the caveat of a teacher under the stated level (``weak``: :func:`_below_weak_teachers`
    of ``rows``): it voids the whole sentence when every student row descends from such a teacher, and names the
    rows it voids when only some do."""
    text = sentence(rows)
    level = teacher_level(ctx)
    students = [h for h in rows if not h.teacher]
    voided = {id(h) for below in weak.values() for h in below}
    if not voided:
        return text
    if len(voided) < len(students):
        names = ", ".join(h.label for h in students if id(h) in voided)
        rest = len(students) - len(voided)
        return (f"{_the_rows(len(voided))} marked ⚠ teacher under {level:.0%} ({names}) "
                f"{'says' if len(voided) == 1 else 'say'} nothing about the method, since "
                f"{'its' if len(voided) == 1 else 'their'} teacher is under the stated {level:.0%} sampled success "
                f"(see the warnings); {_the_rows(rest, 'other')} {'does' if rest == 1 else 'do'} not descend from "
                f"such a teacher. As measured, {text}")
    if text.startswith("No "):
        text = text[0].lower() + text[1:]
    return (f"nothing about the method, since the teacher is under the stated {level:.0%} sampled success (see the "
            f"warning); as measured, {text}")


def summary_section(ctx: ReportContext) -> list[str]:
    """``## Summary``: what ran, the headline table with intervals, one sentence, the warnings."""
    rows = headline_rows(ctx)
    weak = _below_weak_teachers(ctx, rows)  # each row's ancestors walked once, for the warnings and the sentence
    warnings = _warnings(ctx, rows, weak)
    said = shows(ctx, rows, weak)
    md = ["## Summary", "", *_what_ran(ctx), ""]
    if rows:
        md += ["| row | success (%) | 95% interval | n | notes |", "|---|---|---|---|---|"]
        for h in rows:
            mean, lo, hi = h.row.interval()
            spread = f" ± {_std(h.row.values):.1f}" if h.row.n >= 2 else ""
            n = f"{h.row.n} seeds" if h.row.n >= 2 else f"1 seed, {h.row.episodes[0]} episodes"
            md.append(f"| {h.label} | {mean:.1f}{spread} | [{lo:.1f}, {hi:.1f}] | {n} | {'; '.join(h.marks) or '—'} |")
        md += ["", "Success in each row's reference mode. Several seeds: mean ± sample std and the 95% t-interval "
               "of the mean; one seed: the 95% Wilson interval over its episodes.", ""]
    md += [f"**What it shows**: {said}", ""]
    if warnings:
        md += ["**Warnings**:", "", *[f"- ⚠ {w}" for w in warnings], ""]
    ctx.data["summary"] = {
        "rows": [{"label": h.label, "nodes": h.nodes, "values": h.row.values, "episodes": h.row.episodes,
                  "interval": list(h.row.interval()), "marks": h.marks} for h in rows],
        "sentence": said, "warnings": warnings, "teacher_level": teacher_level(ctx),
        "numerics": sorted({profile_name(r) for r in ctx.runs.values()}),
    }
    return md


def _std(values: list[float]) -> float:
    import statistics

    return statistics.stdev(values) if len(values) > 1 else 0.0

