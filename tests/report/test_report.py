"""`synth report` writes numbers equal to the manifests', and the CLI runs the chain end to end."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from synth.report.core import build_report

pytestmark = pytest.mark.slow
TINY = Path(__file__).parents[1] / "data" / "tiny.yaml"


def test_report_numbers_equal_manifests(tiny_runs, tmp_path):
    pipe, runs = tiny_runs
    path = build_report(pipe, tmp_path)
    text = path.read_text()
    data = json.loads((path.parent / "report.json").read_text())
    assert data["missing"] == [] and "Every stage of the pipeline has a cached run" in text
    for node, run in runs.items():
        assert data["runs"][node] == run.key
        assert f"`{run.key[:12]}`" in text
    ev = runs["evaluate"].metrics
    assert data["evaluation"]["evaluate"]["success_pct"] == [ev["success_pct"]]
    assert data["evaluation"]["evaluate"]["return"] == [ev["return_mean"]]
    row = next(line for line in text.splitlines() if line.startswith("| evaluate |"))
    assert f"| {ev['return_mean']:.3f} | {ev['success_pct']:.1f} |" in row
    reg = runs["regimes"].metrics
    assert f"K={reg['k']}" in text and f"silhouette {reg['silhouette']:.3f}" in text
    for fig in ("regimes_pca.png", "evaluate_call_trace.png", "finetune_learning_curve.png"):
        assert (path.parent / fig).is_file()


def test_report_lists_what_has_not_run(tiny_runs, tmp_path):
    from synth.pipeline.runner import load_pipeline

    pipe, _ = tiny_runs
    changed = load_pipeline(str(TINY), ["evaluate.episodes=3"], root=str(pipe.store.root))
    text = build_report(changed, tmp_path).read_text()
    assert "**Not run yet**" in text and "`evaluate`" in text.split("**Not run yet**")[1].splitlines()[0]


def test_cli_end_to_end_teacher_to_report(tmp_path):
    env = dict(os.environ, SYNTH_RUNS=str(tmp_path / "runs"))
    run = subprocess.run([sys.executable, "-m", "synth.cli", "--quiet", "run", "all", "-p", str(TINY)],
                         env=env, capture_output=True, text=True, timeout=900, cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    report = subprocess.run([sys.executable, "-m", "synth.cli", "report", "-p", str(TINY)],
                            env=env, capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert report.returncode == 0, report.stderr
    text = (tmp_path / "reports" / "tiny" / "REPORT.md").read_text()
    assert "Table 5.4 analogue" in text and "Table 5.3 analogue" in text and "Provenance" in text
    status = subprocess.run([sys.executable, "-m", "synth.cli", "status", "-p", str(TINY)],
                            env=env, capture_output=True, text=True, timeout=120, cwd=tmp_path).stdout
    assert status.count("cached") == 9 and "missing" not in status and "stale" not in status


def test_report_table_names_its_paper_table_and_bad_specs_are_refused(tiny_runs, tmp_path):
    import yaml

    from synth.errors import ConfigError
    from synth.pipeline.runner import load_pipeline
    from synth.report.core import PAPER_TABLES

    pipe, runs = tiny_runs
    raw = yaml.safe_load(TINY.read_text())
    raw["report"] = {"labels": {"evaluate": "Saliency graph (ours)"},
                     "tables": {"Mine": {"rows": ["evaluate"], "teacher": "teacher", "paper": "5.4"}}}
    path = tmp_path / "tiny.yaml"
    path.write_text(yaml.safe_dump(raw))
    text = build_report(load_pipeline(str(path), root=str(pipe.store.root)), tmp_path / "out").read_text()
    row = next(line for line in text.splitlines() if line.startswith("| Saliency graph (ours) |"))
    assert row.endswith(f"`{runs['evaluate'].key[:12]}` | {PAPER_TABLES['5.4']['Saliency graph (ours)']} |")
    assert "| Teacher (reference) |" in text and "paper: return / SR (%) / collapse" in text

    raw["report"]["tables"]["Mine"] = {"rows": ["evaluate"], "papr": "5.4"}
    path.write_text(yaml.safe_dump(raw))
    with pytest.raises(ConfigError, match="report table 'Mine' expects"):
        load_pipeline(str(path), root=str(pipe.store.root))
