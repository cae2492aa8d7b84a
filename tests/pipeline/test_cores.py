"""What ``env_workers: auto`` resolves from (synth/pipeline/cores.py): the -j share, the affinity
mask and the load when the stage starts."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from synth.finetune.config import FinetuneConfig
from synth.pipeline import cores
from synth.teacher.config import TeacherConfig


def test_the_share_is_the_affinity_mask_capped_by_the_schedulers(monkeypatch):
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0, 1, 2, 3})
    monkeypatch.delenv(cores.SHARE_ENV, raising=False)
    assert cores.share_of_cores() == 4
    assert cores.scheduler_share(1) == 4 and cores.scheduler_share(2) == 2 and cores.scheduler_share(8) == 1
    for share, expected in (("2", 2), ("1", 1), ("16", 4), ("0", 4), ("many", 4)):
        monkeypatch.setenv(cores.SHARE_ENV, share)
        assert cores.share_of_cores() == expected


@pytest.mark.parametrize("cpus, busy, share, pays", [
    (1, 0.0, None, False),   # one core: no room for a worker
    (2, 0.0, None, True),    # an idle 2-core machine
    (2, 0.3, None, True),    # ... with a little noise beside
    (2, 1.0, None, False),   # a CPU-bound job on the second core (load 2 once this stage runs)
    (2, 0.0, "1", False),    # synth run -j 2 on two cores
    (16, 0.0, "2", True),    # -j 8 on 16 idle cores
    (16, 15.0, "2", False),  # -j 8 on 16 cores, the other stages busy
])
def test_a_worker_pays_where_its_core_is_free(monkeypatch, cpus, busy, share, pays):
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: set(range(cpus)))
    monkeypatch.setattr(cores, "busy_cores", lambda: busy)
    if share is None:
        monkeypatch.delenv(cores.SHARE_ENV, raising=False)
    else:
        monkeypatch.setenv(cores.SHARE_ENV, share)
    assert cores.env_worker_pays() is pays
    assert TeacherConfig().workers() == int(pays) and FinetuneConfig(env_workers="auto").workers() == int(pays)
    assert FinetuneConfig().workers() == 0  # the fine-tuner steps in-process unless asked (its default)
    resolved = TeacherConfig().resolved()
    assert resolved.env_workers == int(pays) and resolved.workers() == int(pays)
    assert TeacherConfig(n_envs=1).workers() == 0 and TeacherConfig(env_workers=1).workers() == 1
    # what Ray reserves does not depend on the load
    assert TeacherConfig().workers(load=False) == int(min(cpus, int(share or cpus)) >= 2)


def test_busy_cores_sees_a_cpu_bound_process_beside():
    burner = subprocess.Popen([sys.executable, "-c", "import sys; sys.stdout.write('go\\n'); sys.stdout.flush()\n"
                               "while True: pass"], stdout=subprocess.PIPE, text=True)
    try:
        assert burner.stdout.readline() == "go\n"
        assert cores.busy_cores(0.3) >= 0.5
    finally:
        burner.kill()
        burner.wait()
