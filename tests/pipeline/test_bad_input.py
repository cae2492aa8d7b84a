"""Bad input is one line, and a failed run leaves nothing behind but its checkpoint (issue 24)."""

import subprocess
import sys
from contextlib import contextmanager

import pytest

from synth.errors import ArtifactError, ConfigError
from synth.pipeline.runner import load_pipeline, pipeline_status, run_pipeline

from tests.conftest import TINY


def _cli(*args, env=None):
    return subprocess.run([sys.executable, "-m", "synth.cli", *args], capture_output=True, text=True, env=env,
                          timeout=600)


def _one_line(out, text):
    assert out.returncode != 0 and out.stderr.strip().splitlines() == [text], out.stderr


@contextmanager
def immutable(path):
    """``chattr +i``: even root cannot write into (or remove) the folder while it is set."""
    subprocess.run(["chattr", "+i", str(path)], check=True)
    try:
        yield
    finally:
        subprocess.run(["chattr", "-i", str(path)], check=True)


def test_a_scalar_node_and_a_file_that_is_not_utf8_are_one_line(tmp_path):
    scalar = tmp_path / "scalar.yaml"
    scalar.write_text("stages:\n  teacher: 5\n")
    with pytest.raises(ConfigError, match=r"scalar.yaml: stage `teacher` expects a mapping of config values \(or \{\}\), got 5$"):
        load_pipeline(str(scalar))
    latin = tmp_path / "latin.yaml"
    text = "stages:\n  teacher: {env_id: caf\xe9}\n"
    latin.write_bytes(text.encode("latin-1"))
    with pytest.raises(ConfigError, match=rf"cannot read .*latin.yaml: not UTF-8 text \(byte {text.index(chr(0xe9))}\)"):
        load_pipeline(str(latin))


def test_a_runs_root_that_is_a_file_is_one_line(tmp_path):
    (tmp_path / "afile").write_text("x")
    out = _cli("status", "-p", str(TINY), "--root", str(tmp_path / "afile"))
    _one_line(out, f"synth: error: the runs root {tmp_path / 'afile'} is a file, not a folder; name a folder with "
                   "--root or $SYNTH_RUNS")


def test_an_unwritable_stage_folder_at_j1_is_one_line(toy_pipeline, tmp_path, cli_env):
    root = tmp_path / "runs"
    (root / "toy_count").mkdir(parents=True)
    with immutable(root / "toy_count"):
        out = _cli("run", "toy_count", "-p", str(toy_pipeline), "--root", str(root), env=cli_env)
    assert out.returncode == 2
    (line,) = out.stderr.strip().splitlines()
    assert line.startswith("synth: error: cannot write toy_count run ") and "Operation not permitted" in line


def test_force_and_clean_over_a_folder_that_cannot_be_written_are_one_line_and_lose_nothing(toy_pipeline, tmp_path,
                                                                                        cli_env):
    root = tmp_path / "runs"
    run = run_pipeline(load_pipeline(str(toy_pipeline), root=str(root)), quiet=True)["toy_count"]
    with immutable(run.path):
        forced = _cli("--quiet", "run", "toy_count", "-p", str(toy_pipeline), "--root", str(root), "--force", env=cli_env)
        cleaned = _cli("clean", "--all", "-p", str(toy_pipeline), "--root", str(root), env=cli_env)
    (line,) = forced.stderr.strip().splitlines()
    assert forced.returncode == 2 and line == f"synth: error: cannot replace {run.path}: Operation not permitted; the run there is left as it was"
    assert cleaned.returncode == 1
    assert f"synth: error: cannot remove {run.path}: Operation not permitted" in cleaned.stderr
    assert run.verify() == []  # the cached run is intact


def test_a_rejected_teacher_file_leaves_no_lock_and_no_work_folder(tmp_path):
    out = _cli("--quiet", "run", "teacher", "-p", str(TINY), "--root", str(tmp_path), "--set", f"teacher.load={TINY}")
    assert out.returncode == 2 and len(out.stderr.strip().splitlines()) == 1, out.stderr
    left = sorted(p.name for p in (tmp_path / "teacher").iterdir()) if (tmp_path / "teacher").exists() else []
    assert left == []


def test_a_folder_without_a_manifest_is_shown_and_cleaned(toy_pipeline, tmp_path):
    pipe = load_pipeline(str(toy_pipeline), root=str(tmp_path))
    stray = pipe.store.run_dir("toy_count", pipe.key("toy_count"))
    stray.mkdir(parents=True)
    (stray / "counts.npz").write_bytes(b"left by hand")
    row = next(r for r in pipeline_status(pipe) if r.node == "toy_count")
    assert row.state == "corrupted" and "has no manifest" in row.detail
    assert pipe.store.strays("toy_count") == [stray]
    assert run_pipeline(pipe, ["toy_count"], quiet=True)["toy_count"].verify() == []  # the next run replaces it


def test_a_report_of_a_pipeline_nothing_of_which_has_run_is_one_line(toy_pipeline, tmp_path, cli_env):
    root = tmp_path / "runs"
    out = _cli("report", "-p", str(toy_pipeline), "--root", str(root), "--out", str(tmp_path / "out"), env=cli_env)
    _one_line(out, f"synth: error: nothing of pipeline toy has run yet under {root}: run `synth run all -p toy` "
                   "first (or name the runs root with --root)")
    assert out.returncode == 2 and not (tmp_path / "out").exists()
    # one row run: the report is built, the other row "Not run yet"
    assert _cli("run", "toy_count", "-p", str(toy_pipeline), "--root", str(root), env=cli_env).returncode == 0
    out = _cli("report", "-p", str(toy_pipeline), "--root", str(root), "--out", str(tmp_path / "out"), env=cli_env)
    assert out.returncode == 0, out.stderr
    assert "**Not run yet**" in (tmp_path / "out" / "toy" / "REPORT.md").read_text()
