"""The summary a report opens with: headline rows with intervals, the generated sentence, the warnings
(teacher under the stated level, a differing numerics profile, resumes on a non-checkpointable env)."""

import shutil
from pathlib import Path
from types import SimpleNamespace

import pytest

from synth.pipeline.store import Run
from synth.report.context import ReportContext
from synth.report.replication import Row
from synth.report.summary import Headline, headline_rows, sentence, summary_section

AVX2 = {"profile": "avx2", "description": "AVX2 code paths, one thread", "settings": {"name": "avx2", "threads": 1},
        "cpu_model": "AMD EPYC"}
NATIVE = {**AVX2, "profile": "native", "description": "the CPU's own code paths", "settings": {"name": "native"}}


class _Store:
    def __init__(self, runs):
        self.by_key = {r.key: r for r in runs}
        self.root = Path("/nonexistent")

    def get(self, stage, key):
        return self.by_key.get(key)


def _run(node, stage, metrics, inputs=(), **manifest):
    key = f"{node}-key".ljust(64, "0")
    refs = {slot: {"stage": stage_, "key": f"{ref}-key".ljust(64, "0"), "node": ref} for slot, stage_, ref in inputs}
    return Run(stage=stage, key=key, path=Path("/nonexistent") / node,
               manifest={"node": node, "stage": stage, "seed": 0, "metrics": metrics, "inputs": refs, **manifest})


def _teacher(node, sampled, numerics):
    return _run(node, "teacher", {"success_sampled": sampled, "success_greedy": 0.1, "eval_episodes": 50,
                                  "reference_mode": "sampled", "env_id": "MiniGrid-KeyCorridorS3R1-v0",
                                  "total_timesteps": 40960}, numerics=numerics)


def _context(teacher_sampled=0.9, numerics=None, resumes=None, settings=None, mono_teacher=None):
    """A three-seed fine-tuned graph row and a one-seed monolithic row under one teacher (made-up manifests);
    ``mono_teacher``: the monolithic row's teacher is another one, of that sampled success."""
    numerics = numerics or {}
    runs = [_teacher("teacher", teacher_sampled, numerics.get("teacher", AVX2))]
    if mono_teacher is not None:
        runs.append(_teacher("teacher_mono", mono_teacher, AVX2))
    for seed, sr in enumerate((30.0, 34.0, 32.0)):
        ft = _run(f"finetune_s{seed}", "finetune", {"steps": 16384}, [("student", "distill", "distill")],
                  numerics=numerics.get(f"finetune_s{seed}", AVX2),
                  **({"resumes": resumes, "inexact_resume": "Chromium holds no checkpoint"} if resumes and seed == 1 else {}))
        ev = _run(f"evaluate_graph_s{seed}", "evaluate", {"success_pct": sr, "episodes": 50, "split": "test", "kind": "graph"},
                  [("student", "finetune", f"finetune_s{seed}"), ("teacher", "teacher", "teacher")], numerics=AVX2)
        runs += [ft, ev]
    runs.append(_run("evaluate_monolithic", "evaluate", {"success_pct": 94.0, "episodes": 50, "split": "test", "kind": "mono"},
                     [("teacher", "teacher", "teacher" if mono_teacher is None else "teacher_mono")], numerics=AVX2))
    runs.append(_run("distill", "distill", {}, [("teacher", "teacher", "teacher")], numerics=AVX2))
    pipe = SimpleNamespace(name="made_up", nodes={r.manifest["node"]: None for r in runs}, store=_Store(runs),
                           report={"labels": {"evaluate_graph": "Graph, fine-tuned", "evaluate_monolithic": "Monolithic"}})
    ctx = ReportContext(pipes=(pipe,), dest=Path("/nonexistent"), settings=settings or {})
    ctx.runs = {r.manifest["node"]: r for r in runs}
    return ctx


def test_headline_rows_and_their_intervals():
    rows = {h.label: h for h in headline_rows(_context())}
    assert list(rows) == ["Teacher (reference)", "Graph, fine-tuned", "Monolithic"]
    graph = rows["Graph, fine-tuned"]
    assert graph.nodes == ["evaluate_graph_s0", "evaluate_graph_s1", "evaluate_graph_s2"]
    # mean 32, sample std 2, t(0.975, 2) = 4.3027: half width 4.3027 * 2 / sqrt(3) = 4.968
    mean, lo, hi = graph.row.interval()
    assert (mean, round(lo, 2), round(hi, 2)) == (32.0, 27.03, 36.97)
    # one seed, 47 of 50 episodes: the Wilson interval
    mean, lo, hi = rows["Monolithic"].row.interval()
    assert (mean, round(lo, 1), round(hi, 1)) == (94.0, 83.8, 97.9)
    assert rows["Teacher (reference)"].row.values == [90.0]


def test_summary_table_sentence_and_no_warning_above_the_level():
    md = "\n".join(summary_section(_context()))
    assert "| Graph, fine-tuned | 32.0 ± 2.0 | [27.0, 37.0] | 3 seeds | — |" in md
    assert "| Monolithic | 94.0 | [83.8, 97.9] | 1 seed, 50 episodes | — |" in md
    assert ("**What it shows**: Monolithic has the highest success, 94.0% [83.8, 97.9] over 50 episodes; "
            "Graph, fine-tuned (32.0%) is below it") in md
    assert "the teacher (90.0%) is level with it" in md
    assert "Warnings" not in md and "uninformative" not in md
    assert "- **Numerics**: profile `avx2` on AMD EPYC: AVX2 code paths, one thread." in md


def test_a_teacher_below_the_level_makes_every_row_below_it_uninformative():
    md = "\n".join(summary_section(_context(teacher_sampled=0.44)))
    assert ("- ⚠ **The teacher `teacher` reaches 44.0% sampled success (50 episodes), below the stated level of 80%: "
            "every row below it is uninformative** (Graph, fine-tuned, Monolithic)") in md
    assert "| Graph, fine-tuned | 32.0 ± 2.0 | [27.0, 37.0] | 3 seeds | ⚠ teacher under 80% |" in md
    assert "| Teacher (reference) | 44.0 | [31.2, 57.7] | 1 seed, 50 episodes | ⚠ under the stated 80% |" in md
    assert ("**What it shows**: nothing about the method, since the teacher is under the stated 80% sampled success "
            "(see the warning); as measured, Monolithic has the highest success") in md
    strict = "\n".join(summary_section(_context(teacher_sampled=0.9, settings={"teacher_level": 0.95})))
    # a weak teacher behind some rows only: the caveat names those, not the whole sentence (before, it
    # voided every row, the ones of a strong teacher too)
    mixed = "\n".join(summary_section(_context(teacher_sampled=0.44, mono_teacher=0.9)))
    assert "| Monolithic | 94.0 | [83.8, 97.9] | 1 seed, 50 episodes | — |" in mixed
    assert ("**What it shows**: the row marked ⚠ teacher under 80% (Graph, fine-tuned) says nothing about the "
            "method, since its teacher is under the stated 80% sampled success (see the warnings); the other row "
            "does not descend from such a teacher. As measured, Monolithic has the highest success") in mixed
    assert "every row below it is uninformative** (Graph, fine-tuned)." in mixed
    assert "below the stated level of 95%: every row below it is uninformative" in strict


def test_a_differing_numerics_profile_and_resumes_are_flagged():
    ctx = _context(numerics={"finetune_s2": NATIVE}, resumes=[{"update": 6, "env": "BrowserEnv"}])
    md = "\n".join(summary_section(ctx))
    assert "**Numerics profile differs**: `finetune_s2` ran under `native`, the other" in md
    assert "runs under `avx2`" in md
    assert ("† **Graph, fine-tuned** depends on runs resumed on an env that cannot be checkpointed, "
            "`finetune_s1` 1x (Chromium holds no checkpoint): not bit-identical") in md
    row = next(line for line in md.splitlines() if line.startswith("| Graph, fine-tuned |"))
    assert "† resumed" in row and "numerics `native`" not in row  # the evaluate row itself ran under avx2
    old = "\n".join(summary_section(_context(numerics={"teacher": None})))
    assert "**Numerics profile differs**: `teacher` recorded no numerics profile (made before profiles), the other" in old
    exact = _context(resumes=[{"update": 6, "exact": True}])
    assert "resumed" not in "\n".join(summary_section(exact))


def test_sentence_rules_by_hand():
    t = Headline("Teacher (reference)", Row("t", [44.0], [50], []), [], teacher=True)
    a = Headline("graph", Row("g", [40.0], [50], []), [])
    b = Headline("mono", Row("m", [46.0], [50], []), [])
    assert sentence([t, a, b]).startswith("No row can be told apart from another: mono has the highest mean")
    assert sentence([t]) == "No evaluation row has a run yet, so there is nothing to compare."


@pytest.mark.slow
def test_report_opens_with_the_summary(tiny_runs, tmp_path):
    from synth.report.core import build_report

    pipe, runs = tiny_runs
    text = build_report(pipe, tmp_path).read_text()
    assert text.index("## Summary") < text.index("## Teacher `teacher`")
    ev = runs["evaluate"].metrics
    assert f"| evaluate | {ev['success_pct']:.1f} |" in text
    assert "validate_shared" not in text.split("## About this report")[0]  # validation rows stay out of the headline
    sampled = runs["teacher"].metrics["success_sampled"]
    assert ("every row below it is uninformative" in text) == (sampled < 0.8)
    lenient = build_report(pipe, tmp_path / "lenient", teacher_level=0.0).read_text()
    assert "uninformative" not in lenient


@pytest.mark.slow
def test_summary_of_a_three_seed_row(tiny_runs, tmp_path):
    """tiny with its evaluation over a seeds matrix (the upstream runs are tiny's, cached)."""
    import yaml

    from synth.pipeline.runner import load_pipeline, run_pipeline
    from synth.report.core import build_report

    pipe, _ = tiny_runs
    raw = yaml.safe_load(Path(pipe.path).read_text())
    raw["stages"]["evaluate"]["matrix"] = {"seed": [0, 1, 2]}
    raw["stages"]["evaluate"]["stage"] = "evaluate"
    path = tmp_path / "tiny_seeds.yaml"
    path.write_text(yaml.safe_dump(raw))
    seeds = load_pipeline(str(path), root=str(pipe.store.root))
    runs = run_pipeline(seeds, ["evaluate_s0", "evaluate_s1", "evaluate_s2"], quiet=True)
    text = build_report(seeds, tmp_path).read_text()
    values = [runs[f"evaluate_s{s}"].metrics["success_pct"] for s in range(3)]
    row = next(line for line in text.splitlines() if line.startswith("| evaluate |"))
    assert f"| evaluate | {sum(values) / 3:.1f} ± " in row and "| 3 seeds |" in row
    shutil.rmtree(tmp_path / "tiny_seeds")


def test_provenance_gives_each_runs_profile_cpu_and_resumes():
    from synth.report.core import _provenance

    ctx = _context(numerics={"finetune_s2": NATIVE}, resumes=2)
    lines = _provenance(ctx)
    assert next(x for x in lines if x.startswith("| finetune_s1 |")).split(" | ")[3:6] == ["avx2", "AMD EPYC", "2"]
    assert next(x for x in lines if x.startswith("| finetune_s2 |")).split(" | ")[3:6] == ["native", "AMD EPYC", "—"]
    assert "Numerics profile `native`: the CPU's own code paths (`synth inspect KEY` prints what each run ran with)." in lines
