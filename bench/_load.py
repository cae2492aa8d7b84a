"""Load for bench/ rows measured on a busy machine: CPU-bound processes beside the measurement.

``--beside N`` in a bench starts N processes that spin on a core each for as long as the bench runs
(load 1 + N with the bench itself), so "at load 2" is one busy process beside, reproducibly; the
machine's own load average is printed beside every figure anyway, since other jobs add to it.
"""

from __future__ import annotations

import contextlib
import os
import platform
import subprocess
import sys

from synth import numerics  # loads neither numpy nor torch


@contextlib.contextmanager
def beside(n: int):
    """Run the body with ``n`` CPU-bound processes beside it (started before the body, killed after)."""
    procs = [subprocess.Popen([sys.executable, "-c", "import sys; print('go', flush=True)\nwhile True: pass"],
                              stdout=subprocess.PIPE, text=True) for _ in range(n)]
    try:
        for proc in procs:
            proc.stdout.readline()  # spinning from here on
        yield
    finally:
        for proc in procs:
            proc.kill()
            proc.wait()


def cpu_model() -> str:
    """``lscpu``'s model name (the platform's processor string where lscpu is missing)."""
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        return platform.processor() or "unknown CPU"
    return next((line.split(":", 1)[1].strip() for line in out.splitlines() if line.startswith("Model name")),
                "unknown CPU")


def machine(n_beside: int) -> str:
    """The CPU, the cores, the load and the numerics profile, for a header line."""
    profile = os.environ.get(numerics.PROFILE_VAR)
    paths = f"numerics profile {profile}" if profile else "native numerics (no profile: bench/profiled.py sets one)"
    return (f"{cpu_model()}, {len(os.sched_getaffinity(0))} usable cores, {n_beside} CPU-bound process(es) beside, "
            "load average %.2f %.2f %.2f, " % os.getloadavg() + paths)
