"""Resume equals no resume: a route-2 run (hard routing, learned returns, switching penalty) SIGKILLed
mid-training and resumed ends with the bytes of one never killed."""

from __future__ import annotations

import shutil
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.slow

#: 8 updates of 4 envs x 64 steps on Empty-5x5 (episodes and calls straddle the updates), checkpoints
#: after updates 3, 6 and 8, greedy evaluations every 512 steps.
PIPELINE = """\
seed: 3
stages:
  route_hard: {stage: route, method: hard, env_id: Empty-5x5, total_timesteps: 2048, n_envs: 4, n_steps: 64,
               batch_size: 64, horizon: 4, k_min: 2, switch_penalty: 0.05, eval_every: 512, eval_episodes: 2,
               checkpoint_every: 3}
"""
UPDATES = 8

#: Runs ``route_hard`` of ``argv[1]`` under ``argv[2]``; with ``argv[3]`` = u > 0 the process SIGKILLs
#: itself once GraphPPO's update u has run (before that update's checkpoint).
SCRIPT = textwrap.dedent("""
    import os, signal, sys
    try:
        from synth import numerics
        numerics.apply()
    except ImportError:
        pass
    from synth.ppo.trainer import GraphPPO
    from synth.pipeline.runner import load_pipeline, run_pipeline

    kill_at, done = int(sys.argv[3]), []
    update = GraphPPO.update

    def update_then_die(self, buf):
        stats = update(self, buf)
        done.append(1)
        if len(done) == kill_at:
            os.kill(os.getpid(), signal.SIGKILL)
        return stats

    GraphPPO.update = update_then_die
    run = run_pipeline(load_pipeline(sys.argv[1], root=sys.argv[2]), ["route_hard"], quiet=True)["route_hard"]
    print("PATH", run.path)
    print("FILES", sorted((f["path"], f["sha256"]) for f in run.manifest["files"]))
    print("UPDATES", run.metrics["updates"])
""")


def route(tmp_path: Path, kill_at: int = 0) -> subprocess.CompletedProcess:
    logs = sorted(tmp_path.glob("log-*.out"))
    return _run([sys.executable, "-c", SCRIPT, str(tmp_path / "route.yaml"), str(tmp_path / "runs"), str(kill_at)],
                tmp_path / f"log-{len(logs)}.log")


def _run(argv: list[str], log: Path) -> subprocess.CompletedProcess:
    """Run ``argv`` with its output in files, not pipes: a child it left running (an orphaned env worker)
    would hold a pipe open and keep the test waiting."""
    log.parent.mkdir(parents=True, exist_ok=True)
    with open(log.with_suffix(".out"), "w") as out, open(log.with_suffix(".err"), "w") as err:
        code = subprocess.run(argv, stdout=out, stderr=err).returncode
    return subprocess.CompletedProcess(argv, code, log.with_suffix(".out").read_text(), log.with_suffix(".err").read_text())


def finished(out: subprocess.CompletedProcess) -> dict[str, str]:
    assert out.returncode == 0, out.stderr[-3000:]
    return dict(line.split(" ", 1) for line in out.stdout.splitlines() if line.startswith(("PATH", "FILES", "UPDATES")))


def test_a_route_run_killed_at_a_random_update_resumes_to_the_bytes_of_an_uninterrupted_one(tmp_path):
    (tmp_path / "route.yaml").write_text(PIPELINE)
    kill_at = int(np.random.default_rng(23).integers(4, UPDATES))  # past the first checkpoint, before the end
    whole = finished(route(tmp_path))
    assert whole["UPDATES"] == str(UPDATES)
    shutil.move(whole["PATH"], tmp_path / "uninterrupted")  # the same key runs again, killed this time
    killed = route(tmp_path, kill_at)
    assert killed.returncode == -signal.SIGKILL, killed.stderr[-3000:]
    assert list((tmp_path / "runs" / "route").glob(".work-*/.ckpt/state.pt")), "no checkpoint to resume from"
    again = finished(route(tmp_path))
    assert again["PATH"] == whole["PATH"]
    assert again["FILES"] == whole["FILES"]  # every artifact in the file table, by sha256
