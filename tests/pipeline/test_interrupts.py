"""Crash-only ``synth run -j 2`` (issue #24): SIGTERM or Ctrl-C while fine-tuning runs exits with
nothing left running, and an interrupted chain resumes to the same keys.

Real stages (the tiny chain of tests/data/tiny.yaml), real forked env steppers, real worker
processes. Every wait is for an event (a line printed, a checkpoint written, a process ended);
the bounds only end a failing test.
"""

from __future__ import annotations

import json
import os
import queue
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import yaml

from synth.pipeline.children import process_tree, running, wait_gone

TINY = Path(__file__).parents[1] / "data" / "tiny.yaml"


def _pipeline(folder: Path, finetunes: int, timesteps: int) -> Path:
    """The tiny chain up to fine-tuning, with ``finetunes`` fine-tuning seeds (forked env steppers)."""
    spec = yaml.safe_load(TINY.read_text())
    keep = ("teacher", "rollouts", "saliency", "regimes", "distill", "finetune")
    spec["stages"] = {k: v for k, v in spec["stages"].items() if k in keep}
    spec["stages"]["finetune"].update(stage="finetune", matrix={"seed": list(range(finetunes))}, total_timesteps=timesteps,
                                      env_workers=1)
    path = folder / "chain.yaml"
    path.write_text(yaml.safe_dump(spec))
    return path


def _synth(*args, root: Path, timeout: float = 600) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "synth.cli", "--quiet", *args, "--root", str(root)],
                          capture_output=True, text=True, timeout=timeout)


def _ctrl_c_default() -> None:
    """As in a terminal: a test run in the background (nohup, a shell's `&`) would hand synth SIGINT ignored."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


class Run:
    """``synth --quiet run all -j 2`` in a session of its own, its stderr lines read as they come."""

    def __init__(self, pipeline: Path, root: Path):
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "synth.cli", "--quiet", "run", "all", "-j", "2", "-p", str(pipeline),
             "--root", str(root)], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
            start_new_session=True, preexec_fn=_ctrl_c_default)
        self.lines: queue.Queue[str | None] = queue.Queue()
        self.seen: list[str] = []
        self.tree: dict[int, int] = {}
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        for line in self.proc.stderr:
            self.lines.put(line.rstrip("\n"))
        self.lines.put(None)

    def wait_for(self, pred, timeout: float = 300) -> str | None:
        """The first line (from now) for which ``pred`` holds; None once the run has ended."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            try:
                line = self.lines.get(timeout=1)
            except queue.Empty:
                continue
            if line is None:
                return None
            self.seen.append(line)
            if pred(line):
                return line
        raise AssertionError(f"no such line within {timeout} s; seen: {self.seen[-10:]}")

    def rest(self, timeout: float = 60) -> list[str]:
        """The lines still to come, up to the end of stderr (which the resource tracker, the last of
        synth's processes to exit, also writes to)."""
        before = len(self.seen)
        self.wait_for(lambda line: False, timeout)
        return self.seen[before:]

    def interrupt(self, sig: int) -> tuple[float, list[int]]:
        """Send ``sig`` as a terminal would (Ctrl-C: to the whole process group; SIGTERM: to synth);
        ``(seconds until synth exited, processes of its tree still running after that)``."""
        self.tree = tree = process_tree(self.proc.pid)
        t0 = time.monotonic()
        if sig == signal.SIGINT:
            os.killpg(self.proc.pid, sig)
        else:
            self.proc.send_signal(sig)
        try:
            self.proc.wait(timeout=120)  # the bound only ends a hung run
        except subprocess.TimeoutExpired:
            pass
        took = time.monotonic() - t0
        left = wait_gone(tree, 30)
        return took, left

    def kill(self) -> None:
        """Nothing left running, whatever the test saw."""
        for pid in running({**self.tree, **process_tree(self.proc.pid)}):
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        try:
            os.killpg(self.proc.pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass
        self.proc.wait()


@pytest.fixture(scope="module")
def distilled(tmp_path_factory) -> tuple[Path, Path]:
    """The chain up to distill, run once: ``(pipeline file, runs root)`` to copy."""
    folder = tmp_path_factory.mktemp("chain")
    pipeline = _pipeline(folder, finetunes=3, timesteps=20480)
    out = _synth("run", "distill", "-p", str(pipeline), root=folder / "runs")
    assert out.returncode == 0, out.stderr
    return pipeline, folder / "runs"


def _grandchildren(pid: int) -> list[int]:
    """The children of ``pid``'s children: under ``synth run -j 2`` while fine-tuning runs, the env
    steppers the workers forked."""
    tree = process_tree(pid)
    parent = {p: int(open(f"/proc/{p}/stat").read().rsplit(")", 1)[1].split()[1]) for p in tree}
    return sorted(p for p in tree if parent.get(parent[p]) == pid)


def _ckpts(root: Path) -> int:
    return len(list((root / "finetune").glob(".work-*/.ckpt/state.pt")))


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT], ids=["sigterm", "ctrl-c"])
def test_interrupt_while_two_finetunes_run_exits_with_nothing_left(distilled, tmp_path, sig):
    """Two fine-tuning runs, each with its forked env stepper stuck (stopped), and a third queued: SIGTERM
    or Ctrl-C exits 130 with no worker and no stepper left, both checkpoints kept. Before, the scheduler
    hung in the pool's shutdown: the interrupted worker left its stepper open, and its exit waited on the
    stuck stepper (or, through os._exit, orphaned it holding the worker's pipes open)."""
    pipeline, base = distilled
    root = tmp_path / "runs"
    shutil.copytree(base, root)
    run = Run(pipeline, root)
    try:
        run.wait_for(lambda line: line.startswith("synth: finetune_s1: running"))
        while _ckpts(root) < 2:  # both steppers started, both runs past their first update
            time.sleep(0.1)
            assert run.proc.poll() is None, run.seen
        steppers = _grandchildren(run.proc.pid)
        assert len(steppers) == 2, steppers
        for pid in steppers:  # stuck, as in an env step that does not return: it reads no EOF, no SIGTERM
            os.kill(pid, signal.SIGSTOP)
        took, left = run.interrupt(sig)
    finally:
        run.kill()
    assert run.proc.returncode == 130, (run.proc.returncode, run.seen)
    assert not left, f"left running after synth exited: {left}"
    print(f"{signal.Signals(sig).name}: synth exited {took:.1f} s after the signal")
    # nothing a stage made is left for the resource tracker to clean up (before: a worker's progress
    # bars took a multiprocessing lock, a named semaphore that its os._exit or SIGKILL never unlinked)
    assert not [line for line in run.rest() if "leaked" in line], run.seen[-5:]
    # both kept their checkpoints, neither finished, the queued third never started (read off the runs
    # folder, not `synth status`: its keys follow the working tree, which may change under a test)
    assert _ckpts(root) == 2 and len(list((root / "finetune").glob(".work-*"))) == 2
    assert not list((root / "finetune").glob("*/manifest.json"))


@pytest.mark.slow
def test_drill_interrupt_at_every_stage_boundary_resumes_to_the_same_keys(tmp_path):
    """The issue's drill on the tiny chain: ``-j 2`` interrupted as each stage starts (SIGTERM and Ctrl-C
    in turn) exits with nothing left each time, and the run resumed after the last interrupt ends with
    every node cached under the keys an uninterrupted pipeline has."""
    pipeline = _pipeline(tmp_path, finetunes=2, timesteps=1024)
    root = tmp_path / "runs"
    expected = {n["node"]: n["key"] for n in json.loads(_synth("status", "--json", "-p", str(pipeline),
                                                                      root=root).stdout)["nodes"]}
    interrupted: list[str] = []
    sigs = [signal.SIGTERM, signal.SIGINT]
    timings = []
    for attempt in range(3 * len(expected)):
        run = Run(pipeline, root)
        try:
            started = run.wait_for(lambda line: line.endswith(": running")
                                   and line.split(":")[1].strip() not in interrupted)
            if started is None:  # every stage had its interrupt: this run went to the end
                run.proc.wait(timeout=300)
                break
            node = started.split(":")[1].strip()
            sig = sigs[len(interrupted) % 2]
            took, left = run.interrupt(sig)
        finally:
            run.kill()
        interrupted.append(node)
        timings.append((node, signal.Signals(sig).name, round(took, 1)))
        assert run.proc.returncode in (130, 0), (node, run.proc.returncode, run.seen)
        assert not left, f"interrupted at {node}: left running {left}"
    print("interrupted at", timings)
    assert run.proc.returncode == 0, run.seen
    assert set(interrupted) == set(expected)
    status = json.loads(_synth("status", "--json", "-p", str(pipeline), root=root).stdout)
    assert {n["node"]: (n["state"], n["key"]) for n in status["nodes"]} == {
        n: ("cached", k) for n, k in expected.items()}


def test_sigkill_of_the_scheduler_leaves_no_worker_running_its_stage(tmp_path):
    """A SIGKILLed ``synth run -j 2`` takes its workers with it (before, each went on running its stage,
    orphaned, to the end)."""
    (tmp_path / "slow.yaml").write_text("stages:\n  c1: {stage: toy_count, n: 3000, sleep: 0.05}\n"
                                        "  c2: {stage: toy_count, n: 3000, sleep: 0.05, seed: 1}\n")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(Path(__file__).parent), os.environ.get("PYTHONPATH", "")]),
               SYNTH_STAGE_MODULES="toy_stages")
    proc = subprocess.Popen([sys.executable, "-m", "synth.cli", "--quiet", "run", "-j", "2", "-p",
                             str(tmp_path / "slow.yaml"), "--root", str(tmp_path / "runs")], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    tree = {}
    try:
        while len(list((tmp_path / "runs" / "toy_count").glob(".work-*/.ckpt/state.json"))) < 2:
            time.sleep(0.1)  # both workers in their stage
            assert proc.poll() is None
        tree = process_tree(proc.pid)
        proc.kill()
        proc.wait()
        assert wait_gone(tree, 60) == []  # the bound only ends a failing test
    finally:
        for pid in running({**tree, **process_tree(proc.pid)}):
            os.kill(pid, signal.SIGKILL)
