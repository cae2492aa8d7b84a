import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from synth.artifacts import load_json, load_npz
from synth.errors import ArtifactError, ConfigError
from synth.pipeline.runner import load_pipeline, pipeline_status, run_pipeline


def states(pipe):
    return {row.node: row.state for row in pipeline_status(pipe)}


def test_cache_hit_and_miss_after_config_change(toy_pipeline, tmp_path, caplog):
    root = tmp_path / "runs"
    pipe = load_pipeline(str(toy_pipeline), root=str(root))
    assert states(pipe) == {"toy_count": "missing", "toy_scale": "missing"}
    first = run_pipeline(pipe, quiet=True)
    assert first["toy_scale"].metrics["total"] == 30
    assert states(pipe) == {"toy_count": "cached", "toy_scale": "cached"}
    manifest = first["toy_count"].manifest
    assert {f["path"] for f in manifest["files"]} == {"counts.npz"}
    assert manifest["inputs"] == {} and manifest["config"] == {"n": 5, "sleep": 0.0, "seed": 0}
    assert "numpy" in manifest["packages"] and manifest["duration_s"] >= 0

    caplog.set_level("INFO", logger="synth")
    again = run_pipeline(load_pipeline(str(toy_pipeline), root=str(root)), quiet=True)
    assert again["toy_count"].key == first["toy_count"].key
    assert "didn't change, skipping" in caplog.text

    changed = load_pipeline(str(toy_pipeline), ["toy_count.n=6"], root=str(root))
    assert changed.key("toy_count") != pipe.key("toy_count")
    assert changed.key("toy_scale") != pipe.key("toy_scale")  # upstream changed
    assert states(changed) == {"toy_count": "stale", "toy_scale": "stale"}
    detail = {r.node: r.detail for r in pipeline_status(changed)}
    assert detail["toy_count"] == "config changed: toy_count.n"
    assert detail["toy_scale"] == "input changed: toy_count"
    run_pipeline(changed, quiet=True)
    assert states(changed) == {"toy_count": "cached", "toy_scale": "cached"}


def test_unkeyed_field_is_recorded_but_never_rekeys(toy_pipeline, tmp_path):
    """A field marked UNKEYED (how a stage runs, e.g. a worker count) stays out of the key and of the
    manifest's config, and is recorded in its settings: setting it hits the cache."""
    root = str(tmp_path / "runs")
    pipe = load_pipeline(str(toy_pipeline), root=root)
    first = run_pipeline(pipe, quiet=True)["toy_scale"]
    assert first.manifest["config"] == {"factor": 3} and first.manifest["settings"] == {"workers": 0}
    assert "settings" not in run_pipeline(pipe, quiet=True)["toy_count"].manifest  # a config without any
    other = load_pipeline(str(toy_pipeline), ["toy_scale.workers=2"], root=root)
    assert other.nodes["toy_scale"].config.workers == 2 and other.nodes["toy_scale"].settings == {"workers": 2}
    assert other.key("toy_scale") == pipe.key("toy_scale")
    assert states(other) == {"toy_count": "cached", "toy_scale": "cached"}
    assert run_pipeline(other, quiet=True)["toy_scale"].path == first.path
    assert load_pipeline(str(toy_pipeline), ["toy_scale.factor=4"], root=root).key("toy_scale") != pipe.key("toy_scale")


def test_same_seed_same_artifacts(toy_pipeline, tmp_path):
    a = run_pipeline(load_pipeline(str(toy_pipeline), root=str(tmp_path / "a")), quiet=True)
    b = run_pipeline(load_pipeline(str(toy_pipeline), root=str(tmp_path / "b")), quiet=True)
    sha = lambda run: [f["sha256"] for f in run.manifest["files"]]  # noqa: E731
    assert a["toy_count"].key == b["toy_count"].key
    np.testing.assert_array_equal(load_npz(a["toy_count"].file("counts.npz"))["noise"],
                                  load_npz(b["toy_count"].file("counts.npz"))["noise"])
    c = run_pipeline(load_pipeline(str(toy_pipeline), ["toy_count.seed=1"], root=str(tmp_path / "c")), quiet=True)
    assert c["toy_count"].key != a["toy_count"].key
    assert not np.array_equal(load_npz(a["toy_count"].file("counts.npz"))["noise"],
                              load_npz(c["toy_count"].file("counts.npz"))["noise"])
    assert sha(a["toy_scale"]) == sha(b["toy_scale"])


def test_corrupted_artifact_is_reported_not_used(toy_pipeline, tmp_path):
    pipe = load_pipeline(str(toy_pipeline), root=str(tmp_path / "runs"))
    runs = run_pipeline(pipe, quiet=True)
    target = runs["toy_count"].path / "counts.npz"
    target.write_bytes(target.read_bytes()[:-3] + b"xyz")
    assert states(pipe)["toy_count"] == "corrupted"
    with pytest.raises(ArtifactError, match="toy_count run .* is corrupted .*sha256 mismatch.*--force"):
        run_pipeline(pipe, quiet=True)
    fixed = run_pipeline(pipe, ["toy_count"], force=["toy_count"], quiet=True)
    assert fixed["toy_count"].verify() == []


def test_bad_override_and_key_errors(toy_pipeline, tmp_path):
    with pytest.raises(ConfigError, match=r"unknown key `toy_count.sleeep`. Did you mean: `sleep`\?"):
        load_pipeline(str(toy_pipeline), ["toy_count.sleeep=3"])
    with pytest.raises(ConfigError, match="toy_count.n: expected an integer, got 'x'"):
        load_pipeline(str(toy_pipeline), ["toy_count.n=x"])
    with pytest.raises(ConfigError, match="toy_count: n: expected a positive integer, got 0"):
        load_pipeline(str(toy_pipeline), ["toy_count.n=0"])
    with pytest.raises(ConfigError, match="has no stage `toy_cont`. Did you mean: `toy_count`"):
        load_pipeline(str(toy_pipeline), ["toy_cont.n=3"])
    with pytest.raises(ConfigError, match="--set expects node.key=value"):
        load_pipeline(str(toy_pipeline), ["n=3"])
    with pytest.raises(ConfigError, match="unknown pipeline `nope`"):
        load_pipeline("nope")


def test_sigkill_leaves_nothing_done_and_rerun_resumes(tmp_path, cli_env):
    # the count is held at step 5 until the file `go` exists: the kill finds it mid-run however busy the machine
    hold = tmp_path / "go"
    (tmp_path / "held.yaml").write_text(f"stages:\n  toy_hold: {{n: 40, hold: {hold}, hold_at: 5}}\n")
    cmd = [sys.executable, "-m", "synth.cli", "--quiet", "run", "toy_hold", "-p", str(tmp_path / "held.yaml")]
    proc = subprocess.Popen(cmd, env=cli_env, start_new_session=True)
    pipe = load_pipeline(str(tmp_path / "held.yaml"), root=cli_env["SYNTH_RUNS"])
    ckpt = pipe.store.work_dir("toy_hold", pipe.key("toy_hold")) / ".ckpt" / "state.json"
    try:
        end = time.monotonic() + 300  # the bound only ends a hung run
        while not (ckpt.exists() and load_json(ckpt)["i"] == 5):  # replaced atomically: never half-written
            assert proc.poll() is None and time.monotonic() < end, "the stage never got to its step 5"
            time.sleep(0.05)
        assert states(pipe)["toy_hold"] == "running"
    finally:  # a held stage waits forever: killed however the test went
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=60)
    assert states(pipe)["toy_hold"] == "interrupted"
    assert pipe.store.get("toy_hold", pipe.key("toy_hold")) is None
    hold.touch()
    done = subprocess.run(cmd, env=cli_env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    run = pipe.store.get("toy_hold", pipe.key("toy_hold"))
    assert run is not None and run.verify() == []
    assert run.metrics["resumed_from"] == 5
    assert not (run.path / ".ckpt").exists()
    assert states(pipe)["toy_hold"] == "cached"


def test_glob_override_sets_every_matching_stage(toy_pipeline):
    pipe = load_pipeline(str(toy_pipeline), ["toy_c*.n=7"])
    assert pipe.nodes["toy_count"].config.n == 7
    with pytest.raises(ConfigError, match="the pattern matches no stage"):
        load_pipeline(str(toy_pipeline), ["nothing*.n=7"])
