"""Resume equals no resume: a fine-tuning run SIGKILLed mid-training and resumed ends with the bytes of one
never killed (the forked env stepper, episodes and calls open across the kill)."""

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

TINY = Path(__file__).parents[1] / "data" / "tiny.yaml"
#: 8 updates of 2 envs x 64 steps (episodes of up to 60 steps and calls of 5 straddle the updates),
#: checkpoints after updates 3, 6 and 8, the envs stepped in a forked child.
SETS = ["finetune.checkpoint_every=3", "finetune.env_workers=1"]
UPDATES = 8

#: Runs the tiny pipeline to ``argv[2]`` under ``argv[1]``; with ``argv[3]`` = u > 0 the process
#: SIGKILLs itself once GraphPPO's update u has run (before that update's checkpoint).
SCRIPT = textwrap.dedent("""
    import os, signal, sys
    try:
        from synth import numerics
        numerics.apply()
    except ImportError:
        pass
    from synth.ppo.trainer import GraphPPO
    from synth.pipeline.runner import load_pipeline, run_pipeline

    root, target, kill_at, done = sys.argv[1], sys.argv[2], int(sys.argv[3]), []
    update = GraphPPO.update

    def update_then_die(self, buf):
        stats = update(self, buf)
        done.append(1)
        if len(done) == kill_at:
            os.kill(os.getpid(), signal.SIGKILL)
        return stats

    GraphPPO.update = update_then_die
    run = run_pipeline(load_pipeline({tiny!r}, {sets!r}, root=root), [target], quiet=True)[target]
    print("PATH", run.path)
    print("FILES", sorted((f["path"], f["sha256"]) for f in run.manifest["files"]))
    print("UPDATES", run.metrics.get("updates"))
""").format(tiny=str(TINY), sets=SETS)


def pipeline(root: Path, target: str, kill_at: int = 0) -> subprocess.CompletedProcess:
    logs = sorted(root.glob("log-*.out"))
    return _run([sys.executable, "-c", SCRIPT, str(root), target, str(kill_at)], root / f"log-{len(logs)}-{target}.log")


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


def test_finetuning_killed_at_a_random_update_resumes_to_the_bytes_of_an_uninterrupted_run(tmp_path):
    kill_at = int(np.random.default_rng(23).integers(4, UPDATES))  # past the first checkpoint, before the end
    finished(pipeline(tmp_path, "distill"))  # the inputs, once
    whole = finished(pipeline(tmp_path, "finetune"))
    assert whole["UPDATES"] == str(UPDATES)
    shutil.move(whole["PATH"], tmp_path / "uninterrupted")  # the same key runs again, killed this time
    killed = pipeline(tmp_path, "finetune", kill_at)
    assert killed.returncode == -signal.SIGKILL, killed.stderr[-3000:]
    assert list((tmp_path / "finetune").glob(".work-*/.ckpt/state.pt")), "no checkpoint to resume from"
    again = finished(pipeline(tmp_path, "finetune"))
    assert again["PATH"] == whole["PATH"]
    assert again["FILES"] == whole["FILES"]  # every artifact in the file table, by sha256
