"""The --executor ray scenarios, each run in a child process by test_ray.py.

A Ray driver whose GCS stops answering (seen once on a saturated machine) is ended by Ray's
core worker with the whole process: in a child process that fails one test with its log,
instead of killing the pytest run. Usage: ``python ray_scenarios.py NAME TMPDIR``; prints one
JSON object (the scenario's findings) on its last line.
"""

import json
import os
import signal
import sys
import threading
import time
from pathlib import Path

import ray

from synth.artifacts import load_json
from synth.pipeline.ray_executor import RayExecutor
from synth.pipeline.runner import load_pipeline, run_pipeline
from synth.pipeline.scheduler import run_scheduled

GRID = """\
seed: 0
stages:
  count: {stage: toy_count, matrix: {seed: [0, 1], n: [2, 3]}}
  scale: {stage: toy_scale, matrix: {seed: [0, 1], n: [2, 3]}, inputs: {toy_count: count}, factor: 3}
"""


def files(pipe):
    return {n: [pipe.key(n), [[f["path"], f["sha256"]] for f in
                              pipe.store.get(pipe.nodes[n].spec.name, pipe.key(n)).manifest["files"]]] for n in pipe.nodes}


def same_keys(tmp: Path) -> dict:
    """The grid on one in-process worker and on Ray: states, and both stores' keys and file hashes."""
    (tmp / "grid.yaml").write_text(GRID)
    one = load_pipeline(str(tmp / "grid.yaml"), root=str(tmp / "j1"))
    run_pipeline(one, quiet=True)
    on_ray = load_pipeline(str(tmp / "grid.yaml"), root=str(tmp / "ray"))
    sched = run_scheduled(on_ray, None, executor=RayExecutor(on_ray))
    return {"states": {n: [s.state, s.error] for n, s in sched.states.items()}, "one": files(one),
            "ray": files(on_ray)}


def killed_worker(tmp: Path) -> dict:
    """SIGKILL the Ray worker running a resumable stage while it is held at step 10 (toy_hold, released once
    the worker is dead); what the retry finished with. Waits on events only: the subprocess's timeout in
    test_ray.py ends a hung Ray."""
    hold = tmp / "go"
    (tmp / "slow.yaml").write_text(f"stages:\n  toy_hold: {{n: 120, sleep: 0.01, hold: {hold}, hold_at: 10}}\n"
                                   "  toy_scale: {inputs: {toy_count: toy_hold}}\n")
    pipe = load_pipeline(str(tmp / "slow.yaml"), root=str(tmp / "runs"))
    executor = RayExecutor(pipe)
    result = {}
    thread = threading.Thread(target=lambda: result.update(s=run_scheduled(pipe, None, executor=executor)))
    thread.start()
    ckpt = pipe.store.work_dir("toy_hold", pipe.key("toy_hold")) / ".ckpt" / "state.json"
    while not (ckpt.exists() and load_json(ckpt)["i"] == 10):  # replaced atomically: never half-written
        if not thread.is_alive():
            raise SystemExit(f"the pipeline ended before its stage was held: {result}")
        time.sleep(0.05)
    held = load_json(ckpt)
    os.kill(held["pid"], signal.SIGKILL)  # the Ray worker process running the stage
    hold.touch()  # the retry goes on past step 10
    thread.join()
    run = pipe.store.get("toy_hold", pipe.key("toy_hold"))
    return {"states": {n: s.state for n, s in result["s"].states.items()}, "killed_at": held["i"],
            "resumed_from": run.metrics["resumed_from"], "total": run.metrics["total"]}


if __name__ == "__main__":
    name, tmp = sys.argv[1], Path(sys.argv[2])
    here = str(Path(__file__).parent)
    os.environ["PYTHONPATH"] = os.pathsep.join(p for p in (here, os.environ.get("PYTHONPATH")) if p)
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, configure_logging=False)
    try:
        out = {"same_keys": same_keys, "killed_worker": killed_worker}[name](tmp)
    finally:
        ray.shutdown()
    print(json.dumps(out))
