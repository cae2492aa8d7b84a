"""Resume equals no resume: a teacher SIGKILLed mid-training and resumed ends with the bytes of one never killed."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.slow

HERE = Path(__file__).parent
#: Two curriculum phases of three 1024-step updates each, checkpoints at 0, 2048, 4096 and 6144 steps.
BUDGET = ["teacher.curriculum=[{env_id: KeyCorridorS3R1, steps: 3072}, {env_id: KeyCorridorS3R2, steps: 3072}]",
          "teacher.validate_every=2048", "teacher.env_workers=1"]
UPDATES = 6

#: Runs the tiny teacher under ``argv[1]``; with ``argv[2]`` = u > 0 the process SIGKILLs itself right
#: after PPO update u (the forked env worker sees its parent vanish, as in a real kill).
SCRIPT = textwrap.dedent("""
    import os, signal, sys
    try:
        from synth import numerics
        numerics.apply()
    except ImportError:
        pass
    sys.path.insert(0, {here!r})
    from tiny_teacher import run_quick
    from synth.teacher import training

    kill_at, done = int(sys.argv[2]), []
    train = training.TeacherPPO.train

    def train_then_die(self):
        train(self)
        done.append(1)
        if len(done) == kill_at:
            os.kill(os.getpid(), signal.SIGKILL)

    training.TeacherPPO.train = train_then_die
    run = run_quick(sys.argv[1], ["teacher"], {budget!r})["teacher"]
    print("FILES", sorted((f["path"], f["sha256"]) for f in run.manifest["files"]))
    print("RESUMES", run.metrics["resumes"])
""").format(here=str(HERE), budget=BUDGET)


def teacher(root: Path, kill_at: int = 0) -> subprocess.CompletedProcess:
    return _run([sys.executable, "-c", SCRIPT, str(root), str(kill_at)], root.parent / f"{root.name}-{kill_at}.log")


def _run(argv: list[str], log: Path) -> subprocess.CompletedProcess:
    """Run ``argv`` with its output in files, not pipes: a child it left running (an orphaned env worker)
    would hold a pipe open and keep the test waiting."""
    log.parent.mkdir(parents=True, exist_ok=True)
    with open(log.with_suffix(".out"), "w") as out, open(log.with_suffix(".err"), "w") as err:
        code = subprocess.run(argv, stdout=out, stderr=err).returncode
    return subprocess.CompletedProcess(argv, code, log.with_suffix(".out").read_text(), log.with_suffix(".err").read_text())


def _of_run(root: Path) -> list[int]:
    """The processes whose command line names ``root``: a run's script and the env worker it forked."""
    pids = []
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            with open(f"/proc/{pid}/cmdline", "rb") as fh:
                argv = fh.read().split(b"\0")
            with open(f"/proc/{pid}/stat", "rb") as fh:
                ended = fh.read().rsplit(b")", 1)[-1].split()[0] in (b"Z", b"X")
        except OSError:
            continue
        if str(root).encode() in argv and not ended:
            pids.append(int(pid))
    return pids


def finished(out: subprocess.CompletedProcess) -> tuple[str, str]:
    assert out.returncode == 0, out.stderr[-3000:]
    lines = dict(line.split(" ", 1) for line in out.stdout.splitlines() if line.startswith(("FILES", "RESUMES")))
    return lines["FILES"], lines["RESUMES"]


def test_a_teacher_killed_at_a_random_update_resumes_to_the_bytes_of_an_uninterrupted_one(tmp_path):
    kill_at = int(np.random.default_rng(23).integers(3, UPDATES))  # past the checkpoint at 2048, before the end
    whole, resumes = finished(teacher(tmp_path / "whole"))
    assert resumes == "0"
    killed = teacher(tmp_path / "killed", kill_at)
    assert killed.returncode == -signal.SIGKILL, killed.stderr[-3000:]
    end = time.monotonic() + 60  # the event: its forked env worker ended too (the kernel kills it with its owner)
    while (left := _of_run(tmp_path / "killed")) and time.monotonic() < end:
        time.sleep(0.05)
    assert not left, f"left running by the killed teacher: {left}"
    assert list((tmp_path / "killed" / "teacher").glob(".work-*/.ckpt/state.json")), "no checkpoint to resume"
    again, resumes = finished(teacher(tmp_path / "killed"))
    assert resumes == "1"
    assert again == whole  # every artifact in the file table, by sha256
