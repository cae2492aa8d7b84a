"""``env_workers`` is how a teacher runs, not what it computes: in-process, forked and ``auto`` (at any
load) give one key and the same bytes in every file of the run."""

from __future__ import annotations

import pytest

from synth.teacher import config as teacher_config
from tiny_teacher import run_quick


def files(run) -> list[tuple[str, str]]:
    return sorted((f["path"], f["sha256"]) for f in run.manifest["files"])


@pytest.mark.slow
def test_in_process_forked_and_auto_teachers_write_the_same_bytes(tmp_path, monkeypatch):
    runs = {w: run_quick(tmp_path / f"w{w}", ["teacher"], [f"teacher.env_workers={w}"])["teacher"] for w in (0, 1)}
    monkeypatch.setattr(teacher_config, "env_worker_pays", lambda: False)  # auto on a busy machine
    runs["auto"] = run_quick(tmp_path / "auto", ["teacher"])["teacher"]
    assert runs[0].metrics["env_workers"] == 0 and runs[1].metrics["env_workers"] == 1
    assert runs["auto"].metrics["env_workers"] == 0
    assert runs[0].key == runs[1].key == runs["auto"].key
    assert files(runs[0]) == files(runs[1]) == files(runs["auto"])
    assert any(path == "teacher.zip" for path, _ in files(runs[0]))
