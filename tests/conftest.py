"""Shared fixtures: the tiny synthesis pipeline, run once per test session."""

import os
from pathlib import Path

from synth import numerics

# every test computes under the default numerics profile, as `synth` does; set before anything
# loads numpy (OpenBLAS reads its core type when it loads) or runs a torch kernel
numerics.apply()

import pytest  # noqa: E402

os.environ.setdefault("MPLBACKEND", "Agg")
TINY = Path(__file__).parent / "data" / "tiny.yaml"


@pytest.fixture(scope="session")
def tiny_runs(tmp_path_factory):
    """The tiny pipeline, run through evaluate, in a session-wide runs root."""
    from synth.pipeline.runner import load_pipeline, run_pipeline

    root = tmp_path_factory.mktemp("tiny_runs")
    pipe = load_pipeline(str(TINY), root=str(root))
    runs = run_pipeline(pipe, quiet=True)
    return pipe, runs


def kill_owner_of_stuck_child(script: str, sig: int) -> list[int]:
    """Run ``script`` (it forks one child, gets it stuck in an env step and prints ``stuck``), send the
    owner ``sig``, and return the pids of its process tree still running once the owner is gone (``[]``
    is the pass). Whatever happens, nothing of it is left running afterwards."""
    import signal
    import subprocess
    import sys

    from synth.pipeline.children import process_tree, running, wait_gone

    proc = subprocess.Popen([sys.executable, "-W", "ignore", "-c", script], stdout=subprocess.PIPE, text=True,
                            start_new_session=True)
    tree = {}
    try:
        assert proc.stdout.readline().strip() == "stuck"
        tree = process_tree(proc.pid)
        assert len(tree) == 2, tree  # the owner and its child
        proc.send_signal(sig)
        assert proc.wait(timeout=60) == -sig
        return wait_gone(tree, 60)  # the bound only ends a failing test
    finally:
        for pid in running({**tree, **process_tree(proc.pid)}):
            os.kill(pid, signal.SIGKILL)
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
