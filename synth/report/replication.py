"""The verdict table of the replication study (issue 16): one row per claim of a section of the chapter
(Section 5.6 by default; ``section: "5.7"`` for route 2's).

A pipeline opts in with ``report.replication`` (``pipelines/replication.yaml``,
``pipelines/hardrouting-keycorridor-unlockpickup.yaml``): its ``claims``
(what the chapter says, its number, the rows of ours that test it) and ``selections`` (a setting
chosen on validation episodes). Every number of ours is read from the runs ``synth report`` found
(``ctx.runs``); a claim whose rows have no run says "not run" and what it costs at the
pipeline's own budgets, from the step rates of the runs that exist.

Row references in a claim:

* ``NAME``: an evaluate row (the nodes ``NAME``, ``NAME_s0``, ``NAME_s1``, ... are its seeds), its
  success in the reference mode (``mode: greedy|sampled`` picks another);
* ``teacher:NODE``: teacher nodes (``NODE``, ``NODE_s<seed>``), the 200-episode reference success;
  ``teacher:NODE:reached``: only the teachers whose stopping rule fired;
* ``masking:NODE:CONDITION``: masking nodes, success ``unmasked`` / ``top`` / ``random``;
* ``regimes:NODE``: regimes nodes, the K they selected (for ``kind: select``);
* ``select:NAME``: the row a ``selections`` entry chose on validation episodes;
* ``route:NAME`` / ``route:NAME:METRIC``: route_evaluate rows (Section 5.7), each seed's mean return
  (``return_mean``) or another of its metrics (``usage_entropy``, ``success_pct``).

``budgets`` (a list of ``--set`` strings) states the chapter's budgets of a pipeline written at reduced ones:
a row counts as run at the chapter's budgets when its nodes ran under the keys of the pipeline with them.

Intervals: over seeds (n >= 2) the 95% t-interval of the mean (differences: Welch); with one seed
the 95% Wilson interval of the success over its episodes (differences: the normal interval of
two proportions). The verdict rules are :data:`RULES`, printed above the table.
"""

from __future__ import annotations

import math
import statistics
from dataclasses import dataclass, field

from synth.report.context import ReportContext, seed_stats
from synth.report.costs import Costs, per_1000
from synth.report.inconsistencies import inconsistencies_section
from synth.report.tables import SEEDED

RULES = [
    "**level** (the chapter gives a number c): *holds* if c lies in our 95% interval, else *not reproduced* "
    "(ours above or below).",
    "**compare** (the chapter gives a - b = d): our difference D with its 95% interval; *holds* if the interval "
    "excludes 0 on d's side and contains d; *direction only* if it excludes 0 on d's side but not contain d; "
    "*not reproduced* if it contains 0; *reversed* if it excludes 0 on the other side. Where the chapter says "
    "the two are the same (d = 0): *holds* if the interval contains 0, else *not reproduced*.",
    "**destructive** (both masks are highly destructive): *holds* if top and random masking each lose at least "
    "half of the unmasked success and each loss's interval excludes 0; *direction only* if the losses are "
    "significant but one is under half; else *not reproduced*.",
    "**select** (the chapter's silhouette selects K = c): *holds* if every seed selects c, else *not reproduced*.",
    "**direction** (the chapter states a sign only, e.g. \"slightly exceeds\"): *holds* if the interval of the "
    "difference excludes 0 on that side, *reversed* if on the other, else *not reproduced*.",
    "**measure** (the chapter gives no number): ours only, no verdict.",
    "**ratio** (the chapter gives a as c% of b): our 100 mean(a) / mean(b) with its 95% interval (the delta "
    "method over seeds, Welch's degrees of freedom); *holds* if c lies in it, else *not reproduced*. A row of "
    "returns over one seed has no interval: no verdict.",
]


@dataclass
class Row:
    """Per-seed success (percent) of one row, with the episodes behind each value and evidence."""

    ref: str
    values: list[float] = field(default_factory=list)
    episodes: list[int] = field(default_factory=list)
    nodes: list[str] = field(default_factory=list)
    evidence: list[str] = field(default_factory=list)
    unit: str = "%"
    """``%``: a success rate (one seed has Wilson's interval over its episodes); empty: a return or another
    value (intervals over seeds only)."""

    @property
    def n(self) -> int:
        return len(self.values)

    def interval(self) -> tuple[float, float, float]:
        """Mean and 95% interval: t over seeds, or Wilson over one seed's episodes."""
        if self.n >= 2:
            s = seed_stats(self.values)
            return s["mean"], s["ci95_low"], s["ci95_high"]
        if self.unit != "%":
            return self.values[0], math.nan, math.nan
        p, n = self.values[0] / 100, max(self.episodes[0], 1)
        z = 1.959964
        centre = (p + z * z / (2 * n)) / (1 + z * z / n)
        half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
        return 100 * p, 100 * (centre - half), 100 * (centre + half)

    def text(self) -> str:
        mean, lo, hi = self.interval()
        how = "seeds" if self.n >= 2 else f"seed, {self.episodes[0]} episodes"
        if self.unit != "%":
            return (f"{mean:.3f} [{lo:.3f}, {hi:.3f}] (n={self.n} {how})" if self.n >= 2
                    else f"{mean:.3f} (n=1 {how}: no interval)")
        return f"{mean:.1f}% [{lo:.1f}, {hi:.1f}] (n={self.n} {how})"


def ratio(a: Row, b: Row) -> tuple[float, float, float]:
    """100 mean(a) / mean(b) with its 95% interval: the delta method over seeds (each mean's relative
    variance, Welch-Satterthwaite degrees of freedom); NaN bounds unless both rows have two or more seeds, and
    all NaN when mean(b) is 0 (no ratio: e.g. a soft MoE that never reached the goal).

    >>> [round(x, 1) for x in ratio(Row("h", [0.9, 1.0, 1.1], unit=""), Row("s", [1.0, 1.0, 1.0], unit=""))]
    [100.0, 75.2, 124.8]
    """
    from scipy import stats

    ma, mb = statistics.fmean(a.values), statistics.fmean(b.values)
    if mb == 0:
        return math.nan, math.nan, math.nan
    r = 100 * ma / mb
    if a.n < 2 or b.n < 2 or ma == 0:
        return r, math.nan, math.nan
    va, vb = statistics.variance(a.values) / (a.n * ma * ma), statistics.variance(b.values) / (b.n * mb * mb)
    if va + vb == 0:
        return r, r, r
    dof = (va + vb) ** 2 / ((va ** 2 / (a.n - 1)) + (vb ** 2 / (b.n - 1)))
    half = float(stats.t.ppf(0.975, dof)) * abs(r) * math.sqrt(va + vb)
    return r, r - half, r + half


def difference(a: Row, b: Row) -> tuple[float, float, float]:
    """a - b with its 95% interval.

    Both rows over two or more seeds: Welch's t over the seeds. Both over one seed: the two
    proportions over their episodes, Agresti-Caffo (one success and one failure added to each
    side, so that a row at 0% or 100% still has a spread). One of each: the seeds' variance of the
    mean plus the other row's Agresti-Caffo variance, with the seeded row's n - 1 degrees of
    freedom (its episodes pooled as if they were one policy's would hide the spread between seeds).

    >>> three = Row("ft", [96.0, 100.0, 96.0], [50, 50, 50], [])
    >>> one = Row("d", [100.0], [50], [])
    >>> [round(x, 1) for x in difference(three, one)]
    [-2.7, -12.7, 7.3]
    >>> [round(x, 1) for x in difference(Row("a", [46.0], [50], []), Row("b", [44.0], [50], []))]
    [2.0, -17.1, 21.1]
    """
    from scipy import stats

    d = statistics.fmean(a.values) - statistics.fmean(b.values)
    if any(r.unit != "%" and r.n < 2 for r in (a, b)):  # a return over one seed: no spread to measure
        return d, math.nan, math.nan

    def proportion_var(row: Row) -> float:  # Agresti-Caffo, in percent squared
        n = sum(row.episodes)
        p = (statistics.fmean(row.values) / 100 * n + 1) / (n + 2)
        return 1e4 * p * (1 - p) / (n + 2)

    if a.n >= 2 and b.n >= 2:
        va, vb = statistics.variance(a.values) / a.n, statistics.variance(b.values) / b.n
        se = math.sqrt(va + vb)
        if se == 0:
            return d, d, d
        dof = (va + vb) ** 2 / ((va ** 2 / (a.n - 1) if va else 0) + (vb ** 2 / (b.n - 1) if vb else 0) or 1e-12)
        half = float(stats.t.ppf(0.975, dof)) * se
        return d, d - half, d + half
    if a.n >= 2 or b.n >= 2:
        seeded, single = (a, b) if a.n >= 2 else (b, a)
        se = math.sqrt(statistics.variance(seeded.values) / seeded.n + proportion_var(single))
        half = float(stats.t.ppf(0.975, seeded.n - 1)) * se
        return d, d - half, d + half
    half = 1.959964 * math.sqrt(proportion_var(a) + proportion_var(b))
    return d, d - half, d + half


def _signed(d: float, lo: float, hi: float, unit: str) -> str:
    """A difference with its interval: one decimal for percentages, three for returns (none without one)."""
    digits = 1 if unit == "%" else 3
    return f"{d:+.{digits}f}" + ("" if math.isnan(lo) else f" [{lo:+.{digits}f}, {hi:+.{digits}f}]")


def verdict_compare(paper_d: float, d: float, lo: float, hi: float) -> str:
    """The compare rule of :data:`RULES`.

    >>> verdict_compare(7.0, 6.0, 2.0, 10.0), verdict_compare(7.0, 20.0, 15.0, 25.0)
    ('holds', 'direction only')
    >>> verdict_compare(7.0, 1.0, -3.0, 5.0), verdict_compare(28.5, -5.0, -9.0, -1.0), verdict_compare(0.0, 1.0, -2.0, 4.0)
    ('not reproduced', 'reversed', 'holds')
    """
    if paper_d == 0:
        return "holds" if lo <= 0 <= hi else "not reproduced"
    if lo <= 0 <= hi:
        return "not reproduced"
    if (d > 0) != (paper_d > 0):
        return "reversed"
    return "holds" if lo <= paper_d <= hi else "direction only"


def verdict_level(paper: float, lo: float, hi: float, mean: float) -> str:
    """The level rule of :data:`RULES`.

    >>> verdict_level(21.5, 18.0, 30.0, 24.0), verdict_level(0.0, 90.0, 97.0, 94.0)
    ('holds', 'not reproduced (ours higher)')
    """
    if lo <= paper <= hi:
        return "holds"
    return f"not reproduced (ours {'higher' if mean > paper else 'lower'})"


class Reader:
    """Builds :class:`Row` objects from the report's runs."""

    def __init__(self, ctx: ReportContext, spec: dict):
        self.ctx, self.spec = ctx, spec
        self.chosen: dict[str, str] = {}
        self.selection_notes: list[str] = []
        for name, sel in (spec.get("selections") or {}).items():
            self._select(name, sel)

    def _seeds(self, base: str, stage: str | None = None) -> list[str]:
        out = []
        for node, run in self.ctx.runs.items():
            m = SEEDED.match(node)
            if m and m["row"] == base and (stage is None or run.stage == stage):
                out.append(node)
        return sorted(out)

    def _select(self, name: str, sel: dict) -> None:
        """Choose ``setting`` by mean validation success; the test row of the choice is ``select:name``."""
        scores = {}
        for value in sel["values"]:
            row = self.evaluate(sel["validate"].format(v=value))
            if row.n:
                scores[value] = (statistics.fmean(row.values), row.n)
        if not scores:
            self.selection_notes.append(f"`{name}`: no validation run of {sel['setting']} yet")
            return
        best = max(scores, key=lambda v: scores[v][0])  # ties keep the first value listed
        self.chosen[name] = sel["report"].format(v=best)
        listed = ", ".join(f"{sel['setting']}={v}: {s:.1f}% (n={n})" for v, (s, n) in scores.items())
        self.selection_notes.append(f"`{name}`: validation success (episodes disjoint from every table's) {listed} "
                                    f"-> {sel['setting']}={best}; its test row `{self.chosen[name]}` is reported")

    def row(self, ref: str, mode: str | None = None) -> Row:
        kind, _, rest = ref.partition(":")
        if not rest:
            return self.evaluate(ref, mode)
        if kind == "select":
            return self.evaluate(self.chosen[rest], mode) if rest in self.chosen else Row(ref)
        if kind == "teacher":
            node, _, which = rest.partition(":")
            return self.teacher(node, reached=which == "reached")
        if kind == "masking":
            node, _, cond = rest.partition(":")
            return self.masking(node, cond)
        if kind == "regimes":
            return self.regimes(rest)
        if kind == "route":
            node, _, metric = rest.partition(":")
            return self.route(node, metric or "return_mean")
        raise ValueError(f"replication: unknown row reference {ref!r}")

    def route(self, base: str, metric: str) -> Row:
        """Route-2 evaluation rows (``route_evaluate`` nodes ``BASE_s<seed>``): each seed's ``metric``."""
        row = Row(f"route:{base}" + ("" if metric == "return_mean" else f":{metric}"),
                  unit="%" if metric.endswith("_pct") else "")
        for node in self._seeds(base, "route_evaluate"):
            m = self.ctx.runs[node].metrics
            row.values.append(float(m[metric]))
            row.episodes.append(int(m.get("episodes", 0)))
            row.nodes.append(node)
        if row.n:
            m = self.ctx.runs[row.nodes[0]].metrics
            row.evidence.append(f"{m.get('method')}, K={m.get('k')}, H={m.get('horizon')}, trained "
                                f"{'/'.join(sorted({str(self.ctx.runs[n].metrics.get('trained_steps')) for n in row.nodes}))} "
                                f"steps, {m.get('mode')} evaluation")
        return row

    def evaluate(self, base: str, mode: str | None = None) -> Row:
        row = Row(base)
        for node in self._seeds(base, "evaluate"):
            m = self.ctx.runs[node].metrics
            key = f"success_pct_{mode}" if mode else "success_pct"
            if key not in m:
                continue
            row.values.append(float(m[key]))
            row.episodes.append(int(m["episodes"]))
            row.nodes.append(node)
        if row.n:
            m = self.ctx.runs[row.nodes[0]].metrics
            modes = [f"{md} {statistics.fmean(self.ctx.runs[n].metrics[f'success_pct_{md}'] for n in row.nodes):.1f}%"
                     for md in ("greedy", "sampled") if f"success_pct_{md}" in m]
            params = (f"{m.get('student_params', '?')} params (pool {m.get('pool_params', '?')}"
                      + (f", router {m.get('router_params')} trainable + {m.get('router_frozen_params', 0)} frozen"
                         if m.get("kind") == "graph" else f", matched to {m.get('match', 'pool')}") + ")")
            collapse = (f"collapse {statistics.fmean(self.ctx.runs[n].metrics['collapse'] for n in row.nodes):.2f}, "
                        f"decision entropy {statistics.fmean(self.ctx.runs[n].metrics['decision_entropy'] for n in row.nodes):.2f}, "
                        if m.get("kind") == "graph" else "")
            steps = sorted({self._finetune_steps(n) for n in row.nodes})
            row.evidence = [f"{'/'.join(modes)} (greedy/sampled)", params,
                            f"{collapse}K={m.get('k')}, H={m.get('horizon')}, fine-tuned {'/'.join(map(str, steps))} steps"]
            row.evidence += self._diagnostics(row.nodes[0], m.get("kind") == "graph")
        return row

    def _diagnostics(self, node: str, graph: bool) -> list[str]:
        """The fine-tuning run's last checkpoint row (curve.csv): train success, critics' explained variance,
        the router's approx KL and entropy (the diagnostics of issue 8)."""
        import csv

        ref = self.ctx.runs[node].manifest.get("inputs", {}).get("student", {})
        student = self.ctx.runs.get(ref.get("node", ""))
        if student is None or student.stage != "finetune" or not (student.path / "curve.csv").is_file():
            return []
        with open(student.path / "curve.csv") as fh:
            rows = list(csv.DictReader(fh))
        if not rows:
            return []
        last = rows[-1]

        def num(key: str) -> str:
            try:
                return f"{float(last[key]):.3f}"
            except (KeyError, TypeError, ValueError):
                return "?"

        text = f"at the last checkpoint ({last.get('steps')} steps): train success {num('train_success')}"
        if graph:
            text += (f", router explained variance {num('router/explained_variance')}, approx KL "
                     f"{num('router/approx_kl')}, entropy {num('router/entropy')}")
        else:
            text += f", critic explained variance {num('unit0/explained_variance')}"
        return [text]

    def _finetune_steps(self, node: str) -> int:
        ref = self.ctx.runs[node].manifest.get("inputs", {}).get("student", {})
        student = self.ctx.runs.get(ref.get("node", ""))
        return int(student.metrics.get("steps", 0)) if student is not None and student.stage == "finetune" else 0

    def teacher(self, base: str, reached: bool = False) -> Row:
        """The teachers' 200-episode reference success; ``reached`` (``teacher:NODE:reached``): only those
        whose stopping rule fired (frozen at the reference), the others named in the evidence."""
        row = Row(f"teacher:{base}" + (":reached" if reached else ""))
        for node in self._seeds(base, "teacher"):
            m = self.ctx.runs[node].metrics
            if reached and self.ctx.runs[node].manifest["config"].get("stop_at_success") is not None \
                    and m.get("stopped_at") is None:
                row.evidence.append(f"{node}: left out, its stopping rule never fired in {m.get('total_timesteps')} "
                                    f"steps (sampled {100 * m.get('success_sampled', 0):.1f}%)")
                continue
            ref = m.get("reference_mode", "sampled")
            row.values.append(100 * float(m[f"success_{ref}"]))
            row.episodes.append(int(m.get("eval_episodes") or self.ctx.runs[node].manifest["config"]["eval_episodes"]))
            row.nodes.append(node)
            cfg = self.ctx.runs[node].manifest["config"]
            origin = f"loaded {cfg['load']}" if cfg.get("load") else f"trained {m.get('total_timesteps')} steps"
            row.evidence.append(f"{node}: greedy {100 * m.get('success_greedy', 0):.1f}% / sampled "
                                f"{100 * m.get('success_sampled', 0):.1f}% ({origin})")
        return row

    def masking(self, base: str, cond: str) -> Row:
        row = Row(f"masking:{base}:{cond}")
        for node in self._seeds(base, "masking"):
            m = self.ctx.runs[node].metrics
            row.values.append(100 * float(m[f"success_{cond}"]))
            row.episodes.append(int(m[f"episodes_{cond}"]))
            row.nodes.append(node)
            if cond == "top":  # stated once per claim, on its top-masking row
                row.evidence.append(f"{node}: unmasked {100 * m['success_unmasked']:.1f}% over {m['episodes_unmasked']} "
                                    f"episodes, {m['masked_components']} of {m['components']} components set to "
                                    f"{m['mask_value']}, {m['mode']} actions")
        return row

    def regimes(self, base: str) -> Row:
        row = Row(f"regimes:{base}")
        for node in self._seeds(base, "regimes"):
            m = self.ctx.runs[node].metrics
            row.values.append(float(m["k"]))
            row.episodes.append(0)
            row.nodes.append(node)
            sil = m.get("silhouette_by_k") or m.get("silhouettes")
            sil = ", ".join(f"K={k}: {v:.3f}" for k, v in sil.items()) if isinstance(sil, dict) else sil
            row.evidence.append(f"{node}: K={m['k']} of {m.get('frames')} frames" + (f" (silhouette {sil})" if sil else ""))
        return row


def _bases(refs: list[str], selections: dict) -> list[str]:
    """The node bases (without seed suffix) a claim's rows read; a selection reads all its candidates."""
    out = []
    for ref in refs:
        kind, _, rest = ref.partition(":")
        if kind == "select" and rest in selections:
            sel = selections[rest]
            out += [t.format(v=v) for v in sel["values"] for t in (sel["validate"], sel["report"])]
        else:
            out.append(rest.split(":")[0] if rest else kind)
    return out


def replication_section(ctx: ReportContext) -> list[str]:
    """The verdict table of a pipeline with ``report.replication`` (none otherwise)."""
    spec = ctx.pipe.report.get("replication")
    if not spec:
        return []
    from synth.pipeline.runner import load_pipeline

    # the pipeline at the chapter's budgets (its own, or its `budgets` overrides), over the same runs root and
    # receipts: a run a receipt stands for counts as run (a fresh clone's report reads the committed receipts alone)
    receipts = ctx.pipe.store.receipts
    full = load_pipeline(str(ctx.pipe.path), list(spec.get("budgets") or []), root=str(ctx.pipe.store.root),
                         receipts=str(receipts) if receipts else None)
    reader, costs = Reader(ctx, spec), Costs(ctx, full)
    section = str(spec.get("section", "5.6"))
    md = [f"## Replication verdicts (Section {section})", "",
          f"One row per claim of Section {section}: the chapter's number, ours with its 95% interval and n, the verdict "
          "by the rules below, and the evidence. Rows not run give what they cost at the chapter's budgets"
          + (f" (`{' '.join('--set ' + b for b in spec['budgets'])}` on this pipeline)" if spec.get("budgets") else
             " (this pipeline's own)") + f", from the measured rates below; `synth run ... -p {ctx.pipe.name} "
          "--executor ray --address ADDRESS` runs them on a cluster.", "", "Verdict rules:", ""]
    md += [f"- {r}" for r in RULES] + [""]
    if any(ctx.pipe.key(n) != full.key(n) for n in full.nodes if n in ctx.pipe.nodes):
        md += ["Budgets of the runs read here are not the chapter's (the overrides in the header); each row states "
               "its steps and episodes. A verdict at a reduced budget is a verdict on that budget.", ""]
    md += ["| claim | chapter | ours | verdict | evidence |", "|---|---|---|---|---|"]
    data = []
    for claim in spec.get("claims", []):
        line, record = _claim(claim, reader, costs)
        md.append(line)
        data.append(record)
    md.append("")
    if reader.selection_notes:
        md += ["Settings chosen on validation episodes:", ""] + [f"- {n}" for n in reader.selection_notes] + [""]
    every = [n for n in full.nodes if not costs.done(n)]
    md += [f"Run at the pipeline's budgets: {costs.spent()}, each run's wall clock as its manifest gives it. "
           f"Everything not run at them (runs at reduced budgets do not count): {costs.text(every)}.", "",
           "Measured rates (median seconds per unit over the runs read here; teacher training also over the zoo "
           "teachers' manifests): " + "; ".join(f"{s} {u}: {r * (1000 if per_1000(u) else 1):.3g} s per "
                                                f"{'1000 ' if per_1000(u) else ''}{u[:-1]} (n={costs.samples[(s, u)]})"
                                                for (s, u), r in sorted(costs.rate.items())) + ".", ""]
    ctx.data["replication"] = data
    md += inconsistencies_section()
    text = "\n".join([f"# Replication of Section {section}", "", f"Generated by `synth report -p {ctx.pipe.name}` "
                      f"{ctx.data.get('generated', '')}; overrides: "
                      f"`{' '.join('--set ' + o for o in ctx.pipe.overrides) or 'none'}`.", "", *md[2:]])
    ctx.save_figure("REPLICATION.md", lambda path: path.write_text(text + "\n"))
    return md


def _claim(claim: dict, reader: Reader, costs: Costs) -> tuple[str, dict]:
    kind, refs = claim["kind"], list(claim["rows"])
    rows = [reader.row(r, claim.get("mode")) for r in refs]
    paper = claim.get("paper_text", "")
    record = {"claim": claim["claim"], "kind": kind, "rows": refs, "verdict": None}
    notes = list(claim.get("evidence", []))
    if any(r.n == 0 for r in rows):
        missing = costs.missing(_bases(refs, reader.spec.get("selections") or {}))
        ours = f"not run: {costs.text(missing)}" if missing else "not run"
        return f"| {claim['claim']} | {paper} | {ours} | — | {'; '.join(notes)} |", {**record, "not_run": missing}
    if kind == "level":
        mean, lo, hi = rows[0].interval()
        verdict = "—" if math.isnan(lo) else verdict_level(float(claim["paper"]), lo, hi, mean)
        ours = rows[0].text()
    elif kind == "compare":
        a, b = rows
        d, lo, hi = difference(a, b)
        verdict = "—" if math.isnan(lo) else verdict_compare(float(claim["paper"]), d, lo, hi)
        ours = f"{a.text()} vs {b.text()}: {_signed(d, lo, hi, a.unit)}"
    elif kind == "destructive":
        unmasked, top, rand = rows
        losses = [difference(unmasked, r) for r in (top, rand)]
        base = statistics.fmean(unmasked.values)
        significant = all(lo > 0 for _, lo, _ in losses)
        half = all(statistics.fmean(r.values) <= base / 2 for r in (top, rand))
        verdict = "holds" if significant and half else "direction only" if significant else "not reproduced"
        ours = f"unmasked {unmasked.text()}, top {top.text()}, random {rand.text()}"
    elif kind == "direction":
        a, b = rows
        d, lo, hi = difference(a, b)
        sign = float(claim["paper"])
        verdict = ("—" if math.isnan(lo) else "not reproduced" if lo <= 0 <= hi
                   else "holds" if (d > 0) == (sign > 0) else "reversed")
        ours = f"{a.text()} vs {b.text()}: {_signed(d, lo, hi, a.unit)}"
    elif kind == "measure":
        verdict = "—"
        ours = rows[0].text()
    elif kind == "ratio":
        a, b = rows
        r, lo, hi = ratio(a, b)
        verdict = "—" if math.isnan(lo) else verdict_level(float(claim["paper"]), lo, hi, r)
        ours = f"{a.text()} vs {b.text()}: " + ("no ratio (the second's mean is 0)" if math.isnan(r) else f"{r:.1f}%"
                                                 + ("" if math.isnan(lo) else f" [{lo:.1f}, {hi:.1f}]"))
    elif kind == "select":
        ks = [int(v) for v in rows[0].values]
        verdict = "holds" if all(k == int(claim["paper"]) for k in ks) else "not reproduced"
        ours = f"K = {', '.join(map(str, ks))} (n={len(ks)})"
    else:
        raise ValueError(f"replication: unknown claim kind {kind!r}")
    for r in rows:
        if r.evidence:
            notes.append(f"`{r.ref}`: " + ", ".join(r.evidence))
    keys = sorted({reader.ctx.runs[n].key[:12] for r in rows for n in r.nodes})
    notes.append("keys " + " ".join(f"`{k}`" for k in keys))
    missing = costs.missing(_bases(refs, reader.spec.get("selections") or {}))
    shown = f"**{verdict}**" if verdict != "—" else verdict
    if missing:
        ours += f"; at the chapter's budgets and seeds: not run, {costs.text(missing)}"
        record["not_run_full"] = missing
        # never a plain verdict on part of the evidence: at reduced budgets, or before every seed has run
        reduced = any(reader.ctx.runs[n].key != costs.full.key(n) for r in rows for n in r.nodes if n in costs.full.nodes)
        qualifier = ("at reduced budgets: its runs are not the chapter-budget pipeline's" if reduced
                     else "interim: not every seed or stage of the row has run at the chapter's budgets")
        shown = f"{verdict} ({qualifier})" if verdict != "—" else verdict
        record["verdict_qualifier"] = qualifier
    record.update(verdict=verdict, ours=ours)
    return f"| {claim['claim']} | {paper} | {ours} | {shown} | {'; '.join(notes)} |", record
