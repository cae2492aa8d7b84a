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


def test_evaluate_one_unit_alone_equals_that_unit_acting_by_hand(tiny_runs):
    """``evaluate.unit``: unit 1 of the fine-tuned graph alone, greedy, takes the actions its own argmax
    takes on the same episode seeds (checked step by step by hand here), with no router in its traces;
    an index outside the graph is refused in one line."""
    import torch

    from synth.envs.families import make_stage_env
    from synth.errors import ConfigError
    from synth.finetune.stage import EVAL_SEED
    from synth.nets.student import load_student
    from synth.pipeline.runner import run_pipeline

    pipe, runs = tiny_runs
    sets = ["evaluate.unit=1", "evaluate.mode=greedy", "evaluate.both_modes=false", "evaluate.strip_frames=0"]
    one = load_pipeline(str(TINY), sets, root=str(pipe.store.root))
    run = run_pipeline(one, ["evaluate"], quiet=True)["evaluate"]
    m = run.metrics
    _, units, meta = load_student(runs["finetune"])
    assert (m["kind"], m["unit"], m["k"], m["env_id"]) == ("unit", 1, 1, "MiniGrid-KeyCorridorS3R1-v0")
    assert m["student_params"] == sum(p.numel() for p in units[1].parameters())
    env = make_stage_env(meta["env_id"], meta["t_max"])
    returns, lengths = [], []
    for i in range(4):
        obs, _ = env.reset(seed=EVAL_SEED + i)
        total, steps, done = 0.0, 0, False
        while not done:
            with torch.no_grad():
                logits, _ = units[1].logits_and_value(torch.as_tensor(np.asarray(obs)[None]))
            obs, reward, terminated, truncated, _ = env.step(int(logits[0].argmax()))
            total, steps, done = total + float(reward), steps + 1, terminated or truncated
        returns.append(total)
        lengths.append(steps)
    episodes = __import__("pandas").read_csv(run.file("episodes.csv"))
    assert episodes["length"].tolist() == lengths
    assert np.allclose(episodes["return"], returns)
    for ep in load_json(run.file("traces.json")):
        assert set(ep["acting"]) == {"s0"} and {c["unit"] for c in ep["calls"] if c["caller"] is not None} == {"s0"}
    from synth.finetune.stage import _one_unit

    router, picked, heads, unit_meta = _one_unit(1, units, meta)
    assert router is None and heads is None and picked[0] is units[1] and unit_meta["kind"] == "unit"
    bad = load_pipeline(str(TINY), ["evaluate.unit=7"], root=str(pipe.store.root))
    with pytest.raises(ConfigError, match=r"unit: expected a unit of a graph student \(0 <= unit < \d\), got 7"):
        run_pipeline(bad, ["evaluate"], quiet=True)
