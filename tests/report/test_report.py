"""`synth report` writes numbers equal to the manifests', prints the chapter's numbers only beside
runs on the chapter's env, reports across pipelines, and the CLI runs the chain end to end."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from synth.errors import ConfigError
from synth.pipeline.runner import load_pipeline
from synth.report.core import build_report
from synth.report.paper import paper_entry

pytestmark = pytest.mark.slow
TINY = Path(__file__).parents[1] / "data" / "tiny.yaml"
S3R3 = "MiniGrid-KeyCorridorS3R3-v0"


def _with_report(path: Path, tmp_path: Path, report: dict, name: str) -> Path:
    """A copy of a pipeline file with another ``report`` block (same stages, so the same run keys)."""
    raw = yaml.safe_load(path.read_text())
    raw["report"] = report
    out = tmp_path / f"{name}.yaml"
    out.write_text(yaml.safe_dump(raw))
    return out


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
    row = next(line for line in text.split("## Evaluation")[1].splitlines() if line.startswith("| evaluate |"))
    assert f"| {ev['return_mean']:.3f} | {ev['success_pct']:.1f} |" in row
    reg = runs["regimes"].metrics
    assert f"K={reg['k']}" in text and f"silhouette {reg['silhouette']:.3f}" in text
    for fig in ("regimes_pca.png", "evaluate_call_trace.png", "finetune_learning_curve.png"):
        assert (path.parent / fig).is_file() and fig in data["files"]


def test_sections_come_in_pipeline_order(tiny_runs, tmp_path):
    pipe, _ = tiny_runs
    text = build_report(pipe, tmp_path).read_text()
    heads = [text.index(h) for h in ("## Teacher `teacher`", "## Regimes `regimes`", "## Fine-tuning `finetune`",
                                     "## Evaluation (Table 5.4 analogue)", "## Provenance")]
    assert heads == sorted(heads)


def test_rebuilding_removes_the_previous_reports_figures_only(tiny_runs, tmp_path):
    pipe, _ = tiny_runs
    dest = build_report(pipe, tmp_path).parent
    (dest / "bench_x.txt").write_text("kept: a benchmark output beside the report\n")
    stale = dest / "old_figure.png"
    stale.write_bytes(b"")
    data = json.loads((dest / "report.json").read_text())
    data["files"].append(stale.name)
    (dest / "report.json").write_text(json.dumps(data))
    text = build_report(pipe, tmp_path).read_text()
    assert not stale.exists() and (dest / "bench_x.txt").is_file()
    assert "`bench_x.txt`: no provenance recorded" in text and "kept: a benchmark output" in text


def test_report_lists_what_has_not_run(tiny_runs, tmp_path):
    pipe, _ = tiny_runs
    changed = load_pipeline(str(TINY), ["evaluate.episodes=3"], root=str(pipe.store.root))
    text = build_report(changed, tmp_path).read_text()
    assert "**Not run yet**" in text and "`evaluate`" in text.split("**Not run yet**")[1].splitlines()[0]


def test_no_paper_numbers_beside_runs_on_another_env(tiny_runs, tmp_path):
    """The quick-like chain is on KeyCorridorS3R1: a table naming Table 5.4 gets no paper column, no prose."""
    pipe, runs = tiny_runs
    report = {"labels": {"evaluate": "Saliency graph (ours)"},
              "tables": {"Mine": {"rows": ["evaluate"], "teacher": "teacher", "paper": "5.4"}}}
    path = _with_report(TINY, tmp_path, report, "tiny")
    text = build_report(load_pipeline(str(path), root=str(pipe.store.root)), tmp_path / "out").read_text()
    row = next(line for line in text.split("## Mine")[1].splitlines() if line.startswith("| Saliency graph (ours) |"))
    assert row.endswith(f"`{runs['evaluate'].key[:12]}` |")
    assert "| Teacher (reference) |" in text
    for chapter_only in ("paper:", "Paper", "0.295", "21.5", "FourRooms", "MemoryS13", "KeyCorridorS3R3"):
        assert chapter_only not in text, chapter_only


def test_paper_numbers_beside_runs_on_the_chapters_env(s3r3_runs, tmp_path):
    pipe, runs = s3r3_runs
    path = build_report(pipe, tmp_path)
    text = path.read_text()
    table = paper_entry("5.4", S3R3)
    teacher_row = next(line for line in text.split("## About this report")[1].splitlines()
                       if line.startswith("| Teacher (reference) |"))
    assert "paper: return / SR (%) / entropy / collapse |" in text
    assert teacher_row.endswith(f"`{runs['teacher'].key[:12]}` | {table.cell('Teacher (reference)')} |")
    assert "Not run yet in this table: evaluate." in text
    regimes = paper_entry("5.3", S3R3)
    assert f"silhouette {regimes.rows['1']['silhouette']}" in text and regimes.rows["5"]["interpretation"] in text
    assert paper_entry("masking", S3R3).note in text
    teacher = paper_entry("teacher", S3R3).rows["teacher"]
    assert f"teacher {teacher['success_pct']}% success over {teacher['episodes']} episodes" in text
    assert "FourRooms" not in text and "MemoryS13" not in text  # other envs' prose stays out
    assert paper_entry("5.4", "MiniGrid-KeyCorridorS3R1-v0") is None


def test_unknown_paper_table_and_bad_specs_are_refused(tiny_runs, tmp_path):
    pipe, _ = tiny_runs
    path = _with_report(TINY, tmp_path, {"tables": {"Mine": {"rows": ["evaluate"], "paper": "5.44"}}}, "tiny")
    with pytest.raises(ConfigError, match=r"no paper table `5.44` in paper.yaml. Did you mean: `5.4`\?"):
        build_report(load_pipeline(str(path), root=str(pipe.store.root)), tmp_path / "out")
    path = _with_report(TINY, tmp_path, {"tables": {"Mine": {"rows": ["evaluate"], "papr": "5.4"}}}, "tiny")
    with pytest.raises(ConfigError, match="report table 'Mine' expects"):
        load_pipeline(str(path), root=str(pipe.store.root))
    path = _with_report(TINY, tmp_path, {"notes": "one paragraph, not a list"}, "tiny")
    with pytest.raises(ConfigError, match="notes: \\[paragraph"):
        load_pipeline(str(path), root=str(pipe.store.root))
    with pytest.raises(ConfigError, match="needs a name: add `--name NAME`"):
        build_report([pipe, load_pipeline(str(TINY.with_name("tiny_s3r3.yaml")), root=str(tmp_path))], tmp_path)


def _kill_while_training(pipe_file: Path, root: Path, node: str) -> dict:
    """Start ``synth run NODE`` and SIGKILL it once its checkpoint state has a validation; return that state."""
    env = dict(os.environ, SYNTH_RUNS=str(root))
    proc = subprocess.Popen([sys.executable, "-m", "synth.cli", "--quiet", "run", node, "-p", str(pipe_file)],
                            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline, state = time.time() + 900, None  # waits on the event (two validations); the bound catches a hang
    while time.time() < deadline and proc.poll() is None:
        found = list(root.glob("teacher/.work-*/.ckpt/state.json"))
        if found:
            try:
                state = json.loads(found[0].read_text())
            except (OSError, ValueError):  # being replaced right now
                state = None
            if state and len(state["curve"]) >= 2:
                break
        time.sleep(0.05)
    assert proc.poll() is None, f"training ended before it could be killed: {proc.stderr.read().decode()[-500:]}"
    assert state and len(state["curve"]) >= 2, "no second validation within 15 minutes"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    return state


def test_report_across_pipelines(tiny_runs, s3r3_runs, tmp_path):
    """Every teacher run of both pipelines (one still training) and every masking run, numbers from manifests."""
    tiny, tiny_done = tiny_runs
    s3r3, s3r3_done = s3r3_runs
    state = _kill_while_training(s3r3.path, s3r3.store.root, "teacher_long")
    path = build_report([tiny, s3r3], tmp_path, name="teachers")
    assert path == tmp_path / "teachers" / "REPORT.md"
    text = path.read_text()
    lines = text.splitlines()
    for pipe, run in ((tiny, tiny_done["teacher"]), (s3r3, s3r3_done["teacher"])):
        m = run.metrics
        row = next(line for line in lines if line.startswith(f"| {m['env_id']} | `{pipe.name}.teacher` |"))
        assert f"| {m['success_greedy']:.1%} | {m['success_sampled']:.1%} |" in row and f"`{run.key[:12]}`" in row
    long_key = s3r3.key("teacher_long")[:12]
    training = next(line for line in lines if f"`{long_key}`" in line)
    assert "| training |" in training and f"{int(state['curve'][-1]['timesteps']):,}" in training
    masking = s3r3_done["masking"].metrics
    row = next(line for line in lines if line.startswith(f"| {S3R3} | `tiny_s3r3.masking` |"))
    assert (f"| {masking['success_unmasked']:.1%} | {masking['success_top']:.1%} | {masking['success_random']:.1%} |"
            in row and paper_entry("masking", S3R3).note in row)
    assert (path.parent / "learning_curves.png").is_file()
    assert "Paper (KeyCorridorS3R3" in text and "Paper (KeyCorridorS3R1" not in text
    assert "## Regimes" not in text and "Table 5.4 analogue" not in text  # per-pipeline sections stay out
    data = json.loads((path.parent / "report.json").read_text())
    assert data["pipelines"] == ["tiny", "tiny_s3r3"] and data["teacher"][long_key]["state"] == "training"


def test_cli_end_to_end_teacher_to_report(tmp_path):
    env = dict(os.environ, SYNTH_RUNS=str(tmp_path / "runs"))
    run = subprocess.run([sys.executable, "-m", "synth.cli", "--quiet", "run", "all", "-p", str(TINY)],
                         env=env, capture_output=True, text=True, timeout=900, cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    reference = subprocess.run([sys.executable, "-m", "synth.cli", "report", "-p", str(TINY), "--out", "committed"],
                               env=env, capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert reference.returncode == 0, reference.stderr
    report = subprocess.run([sys.executable, "-m", "synth.cli", "report", "-p", str(TINY), "--compare", "committed/tiny"],
                            env=env, capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert report.returncode == 0, report.stderr
    out = report.stdout.splitlines()
    assert out[0] == f"report: {tmp_path / 'runs' / 'reports' / 'tiny' / 'REPORT.md'} (and REPORT.html beside it)"
    assert out[1].startswith("reproduced: all ") and out[1].endswith(
        "numbers equal the committed reference (committed/tiny); run keys: all 12 equal the reference's")
    assert not (tmp_path / "reports").exists()  # nothing written beside the clone's committed reports
    text = (tmp_path / "runs" / "reports" / "tiny" / "REPORT.md").read_text()
    assert "Table 5.4 analogue" in text and "Table 5.3 analogue" in text and "Provenance" in text
    assert (tmp_path / "committed" / "tiny" / "numbers.json").is_file()
    missing = subprocess.run([sys.executable, "-m", "synth.cli", "report", "-p", str(TINY), "--compare", "nowhere"],
                             env=env, capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert missing.returncode == 2 and "no reference to compare with: nowhere/numbers.json does not exist" in missing.stderr
    status = subprocess.run([sys.executable, "-m", "synth.cli", "status", "-p", str(TINY)],
                            env=env, capture_output=True, text=True, timeout=120, cwd=tmp_path).stdout
    assert status.count("cached") == 12 and "missing" not in status and "stale" not in status
    (tmp_path / "other.yaml").write_text(TINY.read_text())  # a pipeline with no runs of its own
    across = subprocess.run([sys.executable, "-m", "synth.cli", "report", "-p", str(TINY), "-p", str(TINY),
                             "-p", "other.yaml", "--name", "twice"], env=env, capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert across.returncode == 0, across.stderr
    text = (tmp_path / "runs" / "reports" / "twice" / "REPORT.md").read_text()
    assert "## Teacher references" in text and text.count("| `tiny.teacher` |") == 2  # references, time to success
    assert "`other`:" in text and "other.teacher" not in text
    unnamed = subprocess.run([sys.executable, "-m", "synth.cli", "report", "-p", str(TINY), "-p", "other.yaml"],
                             env=env, capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert unnamed.returncode == 2 and unnamed.stderr.count("\n") == 1 and "--name NAME" in unnamed.stderr


def test_a_report_names_the_commit_of_the_code_that_made_it():
    import re
    import subprocess
    from pathlib import Path

    from synth.report.core import code_commit

    repo = Path(__file__).resolve().parents[2]
    head = subprocess.run(["git", "-C", str(repo), "rev-parse", "--short=12", "HEAD"], capture_output=True, text=True,
                          check=True).stdout.strip()
    assert re.fullmatch(rf"commit {head}( \+ uncommitted changes)?", code_commit())
