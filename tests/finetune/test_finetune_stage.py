"""The finetune and evaluate stages on the tiny pipeline (real training, tiny budgets)."""

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from synth.artifacts import load_json
from synth.pipeline.runner import load_pipeline, pipeline_status

from pathlib import Path

TINY = Path(__file__).parents[1] / "data" / "tiny.yaml"

pytestmark = pytest.mark.slow


def test_distilled_graph_respects_horizon_in_evaluation(tiny_runs):
    _, runs = tiny_runs
    traces = load_json(runs["evaluate"].file("traces.json"))
    h = runs["evaluate"].metrics["horizon"]
    assert h == 5
    for ep in traces:
        calls = [c for c in ep["calls"] if c["caller"] == "router"]
        assert all(c["duration"] == h and c["ended"] == "forced" for c in calls[:-1])
        assert calls[-1]["ended"] == "episode_end" and 1 <= calls[-1]["duration"] <= h
    assert runs["evaluate"].metrics["forced_return_pct"] == 100.0


def test_finetune_checkpoints_and_resumes_after_sigkill(tiny_runs, tmp_path):
    pipe, _ = tiny_runs
    sets = ["finetune.total_timesteps=6000", "finetune.n_steps=100"]
    env = dict(os.environ, SYNTH_RUNS=str(pipe.store.root))
    cmd = [sys.executable, "-m", "synth.cli", "run", "finetune", "-p", str(TINY)]
    for s in sets:
        cmd += ["--set", s]
    big = load_pipeline(str(TINY), sets, root=str(pipe.store.root))
    ckpt = big.store.work_dir("finetune", big.key("finetune")) / ".ckpt" / "state.pt"
    proc = subprocess.Popen(cmd + ["--quiet"], env=env, start_new_session=True)
    # the event is the first checkpoint (30 updates, one every checkpoint_every): killed at once, the run is
    # mid-stage however busy the machine; the bound only catches a real hang
    deadline = time.time() + 900
    while not ckpt.exists() and proc.poll() is None and time.time() < deadline:
        time.sleep(0.05)
    assert ckpt.exists(), "no checkpoint was written"
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(timeout=10)
    assert {r.node: r.state for r in pipeline_status(big)}["finetune"] == "interrupted"
    done = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert "resumed at update" in done.stderr
    run = big.store.get("finetune", big.key("finetune"))
    assert run.metrics["steps"] == 6000 // 200 * 200 + (200 if 6000 % 200 else 0)
    import pandas as pd

    curve = pd.read_csv(run.file("curve.csv"))
    assert list(curve["update"]) == list(range(1, len(curve) + 1))
    assert np.isfinite(curve["loss_units"]).all()


def test_tensorboard_logs_for_teacher_and_finetune(tiny_runs):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    _, runs = tiny_runs
    ft = EventAccumulator(str(runs["finetune"].path / "tb" / "finetune"))  # tb/<node>
    ft.Reload()
    scalars = ft.Tags()["scalars"]
    assert {"router/approx_kl", "unit0/explained_variance", "train/train_success"} <= set(scalars)
    updates = runs["finetune"].metrics["updates"]
    assert len(ft.Scalars("router/approx_kl")) == updates  # one point per update
    (teacher_dir,) = (runs["teacher"].path / "tb" / "teacher").iterdir()
    te = EventAccumulator(str(teacher_dir))
    te.Reload()
    assert "validation/success" in te.Tags()["scalars"] and "train/approx_kl" in te.Tags()["scalars"]
    listed = [f["path"] for f in runs["finetune"].manifest["files"]]
    assert not any(p.startswith("tb/") for p in listed)  # logs, not hashed artifacts
