"""The cores a stage really has: what ``env_workers: auto`` resolves from.

A forked env worker pays off only where a second core is free for it: on a busy machine its
hand-offs wait for the scheduler and the default ends slower than stepping in-process (issue 27).
So ``auto`` looks at three things when the stage starts:

* the affinity mask (``os.sched_getaffinity``): the cores this process may run on;
* the scheduler's share: ``synth run -j N`` runs N stages at once, and tells each worker its share
  of the cores in :data:`SHARE_ENV` (the cores divided by N, at least 1);
* the load: how much of those cores other processes keep busy right now, from the kernel's CPU
  counters (``/proc/stat``) over a short window while this process sleeps, so neither this process
  nor an earlier stage of it (whose workers are gone) counts; where ``/proc/stat`` cannot be read,
  the one-minute load average.

``env_workers`` is an unkeyed setting (the forked and in-process paths compute the same bytes), so
whatever this resolves to changes no artifact; the manifest records what it resolved to.
"""

from __future__ import annotations

import os
import time

#: Environment variable the local scheduler sets in each of its ``-j N`` workers: that worker's share of the cores.
SHARE_ENV = "SYNTH_CPU_SHARE"
#: Seconds :func:`busy_cores` watches the CPU counters for.
WINDOW_S = 0.25
#: Cores (of the share) that must be free of other work for a forked env worker: this process's and
#: the worker's, less some slack for the odd short-lived process.
FREE_FOR_WORKER = 1.6


def share_of_cores() -> int:
    """Cores this process may use: its affinity mask, capped by the scheduler's share (:data:`SHARE_ENV`)."""
    cores = len(os.sched_getaffinity(0))
    share = os.environ.get(SHARE_ENV, "")
    return max(1, min(cores, int(share))) if share.isdigit() and int(share) > 0 else cores


def scheduler_share(jobs: int) -> int:
    """The share of this machine's cores (affinity mask) for each of ``jobs`` stages run at once.

    >>> import os; scheduler_share(1) == len(os.sched_getaffinity(0))
    True
    """
    return max(1, len(os.sched_getaffinity(0)) // max(1, jobs))


def _cpu_times(cpus: set[int]) -> tuple[float, float] | None:
    """(busy, total) jiffies over ``cpus`` from ``/proc/stat``; None where it cannot be read."""
    try:
        with open("/proc/stat") as handle:
            lines = handle.read().splitlines()
    except OSError:
        return None
    busy = total = 0.0
    for line in lines:
        name, *fields = line.split()
        if not name.startswith("cpu") or name == "cpu" or int(name[3:]) not in cpus:
            continue
        values = [float(v) for v in fields[:8]]  # user nice system idle iowait irq softirq steal
        total += sum(values)
        busy += sum(values) - values[3] - values[4]
    return busy, total


def busy_cores(window_s: float = WINDOW_S) -> float:
    """Cores of this process's affinity mask kept busy by other processes, measured over ``window_s``
    seconds while this one sleeps (the one-minute load average, scaled to the mask, where the
    kernel's counters cannot be read)."""
    cpus = os.sched_getaffinity(0)
    before = _cpu_times(cpus)
    if before is not None:
        time.sleep(window_s)
        after = _cpu_times(cpus)
        if after is not None and after[1] > before[1]:
            return len(cpus) * (after[0] - before[0]) / (after[1] - before[1])
    return os.getloadavg()[0] * len(cpus) / (os.cpu_count() or len(cpus))


def env_worker_pays() -> bool:
    """Whether a forked env worker has a free core beside this process (``env_workers: auto``): a share
    of two or more cores, of which other processes leave at least :data:`FREE_FOR_WORKER` free."""
    share = share_of_cores()
    if share < 2:
        return False
    free = len(os.sched_getaffinity(0)) - busy_cores()  # other stages of a -j run count as busy too
    return min(share, free) >= FREE_FOR_WORKER
