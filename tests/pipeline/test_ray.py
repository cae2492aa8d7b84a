"""--executor ray: stages as Ray tasks on a local instance; same keys and files as -j 1; lost workers retried."""

import os
import signal
import threading
import time
from pathlib import Path

import pytest

from synth.artifacts import load_json
from synth.pipeline.runner import load_pipeline, run_pipeline
from synth.pipeline.scheduler import run_scheduled

ray = pytest.importorskip("ray")
from synth.pipeline.ray_executor import RayExecutor  # noqa: E402

HERE = Path(__file__).parent
GRID = """\
seed: 0
stages:
  count: {stage: toy_count, matrix: {seed: [0, 1], n: [2, 3]}}
  scale: {stage: toy_scale, matrix: {seed: [0, 1], n: [2, 3]}, inputs: {toy_count: count}, factor: 3}
"""


@pytest.fixture(scope="module")
def local_ray():
    """A local Ray instance with 2 CPUs whose workers can import the toy stages."""
    old = os.environ.get("PYTHONPATH")
    os.environ["PYTHONPATH"] = os.pathsep.join(p for p in (str(HERE), old) if p)
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, configure_logging=False)
    yield
    ray.shutdown()
    if old is None:
        os.environ.pop("PYTHONPATH")
    else:
        os.environ["PYTHONPATH"] = old


def files(pipe):
    return {n: (pipe.key(n), [(f["path"], f["sha256"]) for f in
                              pipe.store.get(pipe.nodes[n].spec.name, pipe.key(n)).manifest["files"]]) for n in pipe.nodes}


def test_ray_makes_the_same_keys_and_files_as_one_worker(local_ray, tmp_path):
    (tmp_path / "grid.yaml").write_text(GRID)
    one = load_pipeline(str(tmp_path / "grid.yaml"), root=str(tmp_path / "j1"))
    run_pipeline(one, quiet=True)
    on_ray = load_pipeline(str(tmp_path / "grid.yaml"), root=str(tmp_path / "ray"))
    sched = run_scheduled(on_ray, None, executor=RayExecutor(on_ray))
    assert {s.state for s in sched.states.values()} == {"done"}, {n: s.error for n, s in sched.states.items()}
    assert files(one) == files(on_ray)


def test_a_worker_killed_mid_stage_is_retried_from_its_checkpoint(local_ray, tmp_path):
    (tmp_path / "slow.yaml").write_text("stages:\n  toy_count: {n: 120, sleep: 0.05}\n  toy_scale: {}\n")
    pipe = load_pipeline(str(tmp_path / "slow.yaml"), root=str(tmp_path / "runs"))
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
    states = result["s"].states
    assert states["toy_count"].state == "done" and states["toy_scale"].state == "done"
    run = pipe.store.get("toy_count", pipe.key("toy_count"))
    assert run.metrics["resumed_from"] >= first["i"]  # the retry went on from the checkpoint
    assert run.metrics["total"] == sum(range(120))
