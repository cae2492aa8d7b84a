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
    """SIGKILL the Ray worker running a resumable stage ten steps in; what the retry finished with."""
    (tmp / "slow.yaml").write_text("stages:\n  toy_count: {n: 120, sleep: 0.05}\n  toy_scale: {}\n")
    pipe = load_pipeline(str(tmp / "slow.yaml"), root=str(tmp / "runs"))
    executor = RayExecutor(pipe)
    result = {}
    thread = threading.Thread(target=lambda: result.update(s=run_scheduled(pipe, None, executor=executor)))
    thread.start()
    ckpt = pipe.store.work_dir("toy_count", pipe.key("toy_count")) / ".ckpt" / "state.json"
    deadline = time.time() + 120
    while time.time() < deadline and not (ckpt.exists() and load_json(ckpt)["i"] >= 10):
        time.sleep(0.1)
    first = load_json(ckpt)
    os.kill(first["pid"], signal.SIGKILL)  # the Ray worker process running the stage
    thread.join(timeout=240)
    run = pipe.store.get("toy_count", pipe.key("toy_count"))
    return {"states": {n: s.state for n, s in result["s"].states.items()}, "killed_at": first["i"],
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
