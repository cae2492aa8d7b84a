"""Resume equals no resume through a Ray retry: the Ray worker training a teacher is SIGKILLed mid-stage,
Ray retries the task, the retry resumes from the checkpoint and ends with the bytes of an uninterrupted run.

The scenario runs in a child process with its own local Ray instance (as tests/pipeline/test_ray.py's do), in a
session of its own: nothing of it is left running afterwards.
"""

from __future__ import annotations

import json
import sys
import textwrap
from pathlib import Path

import pytest

pytest.importorskip("ray")  # the `ray` extra; `make test` installs it
from test_ray import run_in_session  # noqa: E402
pytestmark = pytest.mark.slow

TEACHER_TESTS = Path(__file__).parents[1] / "teacher"
#: Two curriculum phases, checkpoints at 0, 2048, 4096 and 6144 steps, half the envs in a forked worker.
BUDGET = ["teacher.curriculum=[{env_id: KeyCorridorS3R1, steps: 3072}, {env_id: KeyCorridorS3R2, steps: 3072}]",
          "teacher.validate_every=2048", "teacher.env_workers=1"]

SCENARIO = textwrap.dedent("""
    import json, os, signal, sys, threading, time
    from pathlib import Path
    try:
        from synth import numerics
        numerics.apply()  # before Ray starts: its workers inherit the profile
    except ImportError:
        pass
    import ray
    sys.path.insert(0, {teacher_tests!r})
    from tiny_teacher import TINY
    from synth.artifacts import load_json
    from synth.pipeline.ray_executor import RayExecutor
    from synth.pipeline.runner import load_pipeline, run_pipeline
    from synth.pipeline.scheduler import run_scheduled

    tmp, budget = Path(sys.argv[1]), {budget!r}

    def files(run):
        return sorted([f["path"], f["sha256"]] for f in run.manifest["files"])

    def holder(lock):
        # the process holding the run's lock: the Ray worker running the stage (its env worker closes its copy)
        for pid in filter(str.isdigit, os.listdir("/proc")):
            if int(pid) == os.getpid():  # the scheduler opens the lock for a moment to ask whether it runs
                continue
            try:
                if any(os.readlink(f"/proc/{{pid}}/fd/{{fd}}") == str(lock) for fd in os.listdir(f"/proc/{{pid}}/fd")):
                    return int(pid)
            except OSError:
                pass
        return None

    whole = run_pipeline(load_pipeline("quick", overrides=[*TINY, *budget], root=str(tmp / "whole")), ["teacher"],
                         quiet=True)["teacher"]
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, configure_logging=False)
    try:
        pipe = load_pipeline("quick", overrides=[*TINY, *budget], root=str(tmp / "ray"))
        key = pipe.key("teacher")
        result = {{}}
        thread = threading.Thread(target=lambda: result.update(s=run_scheduled(pipe, ["teacher"], executor=RayExecutor(pipe))))
        thread.start()
        state = pipe.store.work_dir("teacher", key) / ".ckpt" / "state.json"

        def checkpointed():
            try:
                return load_json(state)["curve"][-1]["timesteps"] >= 2048
            except Exception:  # not written yet (or being replaced)
                return False

        while thread.is_alive() and not checkpointed():  # a checkpoint mid-training
            time.sleep(0.05)
        pid = None
        while thread.is_alive() and pid is None:
            pid = holder(pipe.store.lock_path("teacher", key).resolve())
        if pid is None:
            raise SystemExit("the teacher finished before its Ray worker could be killed")
        os.kill(pid, signal.SIGKILL)
        thread.join()
        states = {{n: s.state for n, s in result["s"].states.items()}}
        run = pipe.store.get("teacher", key)
    finally:
        ray.shutdown()
    print(json.dumps({{"states": states, "resumes": run.metrics["resumes"], "whole": files(whole),
                      "retried": files(run)}}))
""").format(teacher_tests=str(TEACHER_TESTS), budget=BUDGET)


def test_a_teacher_whose_ray_worker_is_killed_is_retried_to_the_bytes_of_an_uninterrupted_run(tmp_path):
    code, out, err = run_in_session([sys.executable, "-c", SCENARIO, str(tmp_path)], tmp_path / "scenario",
                                    timeout=900)
    assert code == 0, f"exited {code} (None: still running after 900 s):\n{err[-4000:]}"
    found = json.loads(out.strip().splitlines()[-1])
    assert found["states"] == {"teacher": "done"}
    assert found["resumes"] == 1  # the retry went on from the checkpoint
    assert found["retried"] == found["whole"]  # every artifact in the file table, by sha256
