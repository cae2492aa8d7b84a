"""The replication verdict table (issue 16): its rules by hand, then on the tiny pipeline's real runs."""

import math

import pytest

from synth.report.replication import Row, difference, verdict_compare, verdict_level


def test_one_seed_interval_is_wilsons_over_its_episodes():
    mean, lo, hi = Row("r", [20.0], [100]).interval()
    # Wilson, p = 0.2, n = 100: centre (0.2 + 1.92/100) / 1.0384, half 1.96 sqrt(0.0016 + 0.96/10^4) / 1.0384
    z = 1.959964
    centre = (0.2 + z * z / 200) / (1 + z * z / 100)
    half = z * math.sqrt(0.2 * 0.8 / 100 + z * z / 40000) / (1 + z * z / 100)
    assert mean == 20.0 and lo == pytest.approx(100 * (centre - half)) and hi == pytest.approx(100 * (centre + half))
    assert lo == pytest.approx(13.3, abs=0.1) and hi == pytest.approx(28.9, abs=0.1)


def test_seed_interval_is_the_t_interval_and_difference_welch():
    mean, lo, hi = Row("r", [1.0, 2.0, 3.0], [10] * 3).interval()
    assert (mean, round(lo, 3), round(hi, 3)) == (2.0, -0.484, 4.484)
    d, lo, hi = difference(Row("a", [10.0, 12.0], [1, 1]), Row("b", [0.0, 0.0], [1, 1]))
    # se = sqrt(2/2 + 0) = 1, dof = 1, t(0.975, 1) = 12.706
    assert d == 11.0 and lo == pytest.approx(11 - 12.706, abs=1e-3) and hi == pytest.approx(11 + 12.706, abs=1e-3)
    # one seed each: Agresti-Caffo, p~ = (50 + 1) / 102 = 0.5 on each side, var p~(1 - p~) / 102 each
    d, lo, hi = difference(Row("a", [50.0], [100]), Row("b", [50.0], [100]))
    assert d == 0 and hi == pytest.approx(100 * 1.959964 * math.sqrt(2 * 0.25 / 102), abs=1e-9) == -lo
    # a row at 100% still has a spread: p~ = 51/52
    d, lo, hi = difference(Row("a", [100.0], [50]), Row("b", [100.0], [50]))
    assert d == 0 and hi == pytest.approx(100 * 1.959964 * math.sqrt(2 * (51 / 52) * (1 / 52) / 52), abs=1e-9)
    # three seeds against one: the seeds' variance of the mean plus the single row's, t with 2 dof
    # (the three seeds' 150 episodes pooled as one policy's put 97.3 vs 100 "below": [-5.3, -0.1])
    d, lo, hi = difference(Row("ft", [96.0, 100.0, 96.0], [50] * 3), Row("d", [100.0], [50]))
    se = math.sqrt((16 / 3) / 3 + 1e4 * (51 / 52) * (1 / 52) / 52)
    assert d == pytest.approx(-8 / 3) and hi == pytest.approx(-8 / 3 + 4.302653 * se, abs=1e-4)
    assert lo == pytest.approx(-8 / 3 - 4.302653 * se, abs=1e-4) and lo < 0 < hi


def test_verdict_rules():
    assert verdict_compare(7.0, 6.0, 2.0, 10.0) == "holds"
    assert verdict_compare(7.0, 20.0, 15.0, 25.0) == "direction only"
    assert verdict_compare(7.0, 1.0, -3.0, 5.0) == "not reproduced"
    assert verdict_compare(28.5, -5.0, -9.0, -1.0) == "reversed"
    assert verdict_compare(0.0, 1.0, -2.0, 4.0) == "holds" and verdict_compare(0.0, 5.0, 1.0, 9.0) == "not reproduced"
    assert verdict_level(21.5, 18.0, 30.0, 24.0) == "holds"
    assert verdict_level(0.0, 90.0, 97.0, 94.0) == "not reproduced (ours higher)"


@pytest.mark.slow
def test_replication_section_reads_the_runs_and_writes_replication_md(tiny_runs, tmp_path):
    from synth.report.core import build_report

    pipe, runs = tiny_runs
    pipe.report = {**pipe.report, "replication": {"claims": [
        {"claim": "graph level", "kind": "level", "paper": 28.5, "paper_text": "28.5%", "rows": ["evaluate"]},
        {"claim": "graph vs mono", "kind": "compare", "paper": 28.5, "paper_text": "+28.5", "rows": ["evaluate", "evaluate_mono"]},
        {"claim": "teacher", "kind": "level", "paper": 21.5, "rows": ["teacher:teacher"]},
        {"claim": "silhouette", "kind": "select", "paper": 5, "rows": ["regimes:regimes"]},
        {"claim": "nothing", "kind": "level", "paper": 1.0, "rows": ["evaluate_never"]},
    ]}}
    try:
        md = build_report(pipe, tmp_path).read_text()
    finally:
        pipe.report = {k: v for k, v in pipe.report.items() if k != "replication"}
    verdicts = (tmp_path / "tiny" / "REPLICATION.md").read_text()
    assert "## Replication verdicts" in md and "| graph level | 28.5% |" in verdicts
    graph, mono = runs["evaluate"].metrics, runs["evaluate_mono"].metrics
    assert f"{graph['success_pct']:.1f}% [" in verdicts and f"{mono['success_pct']:.1f}% [" in verdicts
    assert f"K = {runs['regimes'].metrics['k']} (n=1)" in verdicts
    assert f"{graph['pool_params']}" in verdicts  # the parameter counts are the row's evidence
    assert "| nothing |" in verdicts and "not run" in verdicts.split("| nothing |")[1].split("\n")[0]
    assert runs["evaluate"].key[:12] in verdicts
    ran = [run for name, run in runs.items() if name in pipe.nodes]  # every node ran: all count as spent
    hours = sum(float(r.manifest.get("duration_total_s") or r.manifest["duration_s"]) for r in ran) / 3600
    assert f"Run at the pipeline's budgets: {hours:.1f} h of run time ({len(ran)} stage runs)" in verdicts
    assert verdicts.count("## The chapter's internal inconsistencies") == 1 and "4. **74.2M parameters" in verdicts


def test_the_run_time_spent_counts_every_segment_of_a_resumed_run():
    from types import SimpleNamespace

    from synth.report.costs import run_seconds, time_spent

    resumed = {"duration_s": 600.0, "duration_total_s": 5400.0}  # its last segment, and all three of its segments
    assert run_seconds(resumed) == 5400.0 and run_seconds({"duration_s": 1800.0}) == 1800.0 and run_seconds({}) == 0.0
    runs = [SimpleNamespace(manifest=m) for m in (resumed, {"duration_s": 1800.0}, {"duration_s": 0.0})]
    assert time_spent(runs) == "2.0 h of run time (3 stage runs)"  # (5400 + 1800 + 0) / 3600


def test_a_teacher_whose_stopping_rule_never_fired_is_left_out_of_the_reached_row():
    """``teacher:NODE:reached`` averages the teachers frozen at the reference by the stopping rule; a seed
    that trained its whole budget without reaching it is named in the evidence, not averaged."""
    from types import SimpleNamespace

    from synth.report.replication import Reader

    def teacher(success, stopped_at):
        return SimpleNamespace(stage="teacher", manifest={"config": {"stop_at_success": 0.215, "eval_episodes": 200}},
                               metrics={"success_sampled": success, "success_greedy": 0.0, "stopped_at": stopped_at,
                                        "reference_mode": "sampled", "eval_episodes": 200, "total_timesteps": 3000})
    runs = {"t_s0": teacher(0.2, 1000), "t_s1": teacher(0.3, 2000), "t_s2": teacher(0.005, None)}
    reader = Reader(SimpleNamespace(runs=runs), {})
    every, reached = reader.row("teacher:t"), reader.row("teacher:t:reached")
    assert every.values == pytest.approx([20.0, 30.0, 0.5]) and reached.values == pytest.approx([20.0, 30.0])
    assert reached.nodes == ["t_s0", "t_s1"] and any("t_s2: left out" in e for e in reached.evidence)


@pytest.mark.parametrize("ran_key, qualifier", [("0123456789abcdef", "interim"), ("fedcba9876543210", "reduced")])
def test_a_verdict_on_part_of_the_evidence_is_never_plain(ran_key, qualifier):
    """A row some of whose seeds or stages have not run at the chapter's budgets says so in the verdict
    column: "reduced" where its runs' keys are not those of the chapter-budget pipeline's nodes (another
    budget), "interim" where they are (seeds or stages still to run); with every node run the verdict
    stands alone, in bold."""
    from types import SimpleNamespace

    from synth.report.replication import Row, _claim

    run = SimpleNamespace(key=ran_key)
    row = Row("evaluate_g", values=[30.0, 27.0], episodes=[200, 200], nodes=["evaluate_g_s0", "evaluate_g_s1"])
    ctx = SimpleNamespace(runs={"evaluate_g_s0": run, "evaluate_g_s1": run}, pipe=SimpleNamespace(overrides=()))
    reader = SimpleNamespace(row=lambda ref, mode=None: row, spec={}, ctx=ctx)
    claim = {"claim": "graph level", "kind": "level", "paper": 28.5, "paper_text": "28.5%", "rows": ["evaluate_g"]}
    full = SimpleNamespace(nodes={"evaluate_g_s0": None, "evaluate_g_s1": None}, key=lambda node: "0123456789abcdef")
    for missing, plain in ((["evaluate_g_s3"], False), ([], True)):
        costs = SimpleNamespace(missing=lambda bases, m=missing: m, text=lambda nodes: "0.1 CPU h (1 stage runs)", full=full)
        line, record = _claim(claim, reader, costs)
        verdict_cell = line.split(" | ")[3]
        assert record["verdict"] == "holds"
        assert verdict_cell == "**holds**" if plain else (verdict_cell.startswith("holds (") and qualifier in verdict_cell)


def test_route_rows_and_the_ratio_claim_by_hand():
    """``route:NAME[:METRIC]`` reads route_evaluate seeds; a ratio claim is 100 mean(a)/mean(b) with the
    delta-method interval worked out here; one seed of returns has no interval and no verdict."""
    from types import SimpleNamespace

    from scipy import stats

    from synth.report.replication import Reader, _claim

    def ev(ret, entropy):
        return SimpleNamespace(stage="route_evaluate", key="k" * 16, manifest={}, metrics={
            "return_mean": ret, "usage_entropy": entropy, "episodes": 50, "method": "hard", "k": 6, "horizon": 10,
            "trained_steps": 1000, "mode": "sampled"})
    runs = {"eval_h_s1": ev(0.5, 1.0), "eval_h_s2": ev(0.6, 1.2), "eval_h_s3": ev(0.7, 1.4),
            "eval_s_s1": ev(0.8, 1.7), "eval_s_s2": ev(0.8, 1.7), "eval_s_s3": ev(0.9, 1.7), "eval_one_s1": ev(0.4, 0.3),
            "eval_z_s1": ev(0.0, 0.0), "eval_z_s2": ev(0.0, 0.0)}
    ctx = SimpleNamespace(runs=runs, pipe=SimpleNamespace(overrides=()))
    reader = Reader(ctx, {})
    hard, ent = reader.row("route:eval_h"), reader.row("route:eval_h:usage_entropy")
    assert hard.values == pytest.approx([0.5, 0.6, 0.7]) and ent.values == pytest.approx([1.0, 1.2, 1.4]) and hard.unit == ""
    ma, mb = 0.6, (0.8 + 0.8 + 0.9) / 3
    va, vb = 0.01 / (3 * ma ** 2), (0.1 ** 2 / 3) / (3 * mb ** 2)  # sample variances 0.01 and 0.00333
    dof = (va + vb) ** 2 / (va ** 2 / 2 + vb ** 2 / 2)
    r = 100 * ma / mb
    half = stats.t.ppf(0.975, dof) * r * (va + vb) ** 0.5
    full = SimpleNamespace(nodes={}, key=lambda node: "")
    costs = SimpleNamespace(missing=lambda bases: [], text=lambda nodes: "", full=full)
    claim = {"claim": "hard vs soft", "kind": "ratio", "paper": 94.3, "paper_text": "94.3%", "rows": ["route:eval_h", "route:eval_s"]}
    line, record = _claim(claim, reader, costs)
    assert f"{r:.1f}% [{r - half:.1f}, {r + half:.1f}]" in record["ours"]
    assert record["verdict"] == ("holds" if r - half <= 94.3 <= r + half else "not reproduced (ours lower)")
    one = {**claim, "rows": ["route:eval_one", "route:eval_s"]}
    assert _claim(one, reader, costs)[1]["verdict"] == "—"
    zero = {**claim, "rows": ["route:eval_h", "route:eval_z"]}  # a soft MoE that never reached the goal: no ratio
    record = _claim(zero, reader, costs)[1]
    assert record["verdict"] == "—" and "no ratio (the second's mean is 0)" in record["ours"]
    level = {"claim": "entropy", "kind": "level", "paper": 0.34, "rows": ["route:eval_one:usage_entropy"]}
    line, record = _claim(level, reader, costs)
    assert record["verdict"] == "—" and "no interval" in record["ours"]


def test_a_report_from_receipts_alone_counts_their_runs_as_run(tiny_runs, tmp_path):
    """A fresh clone has the committed receipts and an empty runs root: every node a receipt stands for
    has run at the pipeline's budgets, so a verdict over them stands alone (no "interim", nothing "not
    run"), as it does from the runs root that made them."""
    from synth.pipeline.receipts import export_receipts
    from synth.pipeline.runner import load_pipeline
    from synth.report.core import build_report

    pipe, _ = tiny_runs
    export_receipts(pipe, tmp_path / "receipts")
    claims = {"claims": [{"claim": "graph level", "kind": "level", "paper": 28.5, "paper_text": "28.5%",
                          "rows": ["evaluate"]}]}
    verdicts = {}
    for where, (root, receipts) in {"runs": (pipe.store.root, None),
                                    "receipts": (tmp_path / "empty", tmp_path / "receipts")}.items():
        p = load_pipeline(str(pipe.path), root=str(root), receipts=str(receipts) if receipts else None)
        p.report = {**p.report, "replication": claims}
        build_report(p, tmp_path / where)
        verdicts[where] = (tmp_path / where / "tiny" / "REPLICATION.md").read_text()
    row = lambda text: text.split("| graph level |")[1].split("\n")[0]  # noqa: E731
    assert "interim" not in row(verdicts["runs"]) and "not run" not in row(verdicts["runs"])
    assert row(verdicts["receipts"]) == row(verdicts["runs"])
    # the figures a receipt cannot redraw (no arrays) are the runs' own, and the report says so
    reports = {where: (tmp_path / where / "tiny" / "REPORT.md").read_text() for where in verdicts}
    said = "its receipt holds no labels"  # the regimes figures (tiny's saliency draws none)
    assert said in reports["receipts"] and said not in reports["runs"]


@pytest.mark.parametrize("held, said", [({"saliency.npz", "figure_frames.json"}, False), ({"figure_frames.json"}, True)])
def test_the_saliency_section_says_when_it_shows_a_receipts_own_figure(held, said):
    """A run whose maps are there but whose rollouts input is not is drawn from its own PNG either way; the
    note names the receipt's case only (its maps missing)."""
    from types import SimpleNamespace

    from synth.saliency.report import saliency_section

    run = SimpleNamespace(held=held, manifest={"inputs": {}})
    ctx = SimpleNamespace(nodes=lambda stage: ["sal"], runs={"sal": run}, figure=lambda r, name, node: f"{node}_{name}")
    text = "\n".join(saliency_section(ctx))
    assert "![saliency](sal_saliency_phases.png)" in text
    assert ("its receipt holds no maps" in text) == said
