"""--executor ray: stages as Ray tasks on a local instance; same keys and files as -j 1; lost workers retried.

Each scenario (tests/pipeline/ray_scenarios.py) runs in a child process with its own local Ray
instance, so a Ray failure that ends its host process fails one test instead of the whole run.
"""

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("ray")  # the `ray` extra; `make test` installs it

HERE = Path(__file__).parent


def run_in_session(argv: list[str], log: Path, env: dict | None = None, timeout: float = 600) -> tuple[int | None, str, str]:
    """Run ``argv`` in a session of its own (Ray makes its driver a process group of its own, with its GCS,
    raylet and workers in it) with its output in files, not pipes (a Ray process left running would hold a
    pipe open); ``(exit status or None if it ran past timeout, stdout, stderr)``. Whatever happened, nothing
    of its group is left running. The timeout only ends a hung Ray."""
    out_path, err_path = log.with_suffix(".out"), log.with_suffix(".err")
    with open(out_path, "w") as out, open(err_path, "w") as err:
        proc = subprocess.Popen(argv, env=env, stdout=out, stderr=err, start_new_session=True)
        try:
            code = proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            code = None
        finally:
            try:
                os.killpg(proc.pid, signal.SIGKILL)  # what Ray's reaper did not end
            except ProcessLookupError:
                pass
            proc.wait()
    return code, out_path.read_text(), err_path.read_text()


def scenario(name: str, tmp_path: Path, cli_env: dict) -> dict:
    code, out, err = run_in_session([sys.executable, str(HERE / "ray_scenarios.py"), name, str(tmp_path)],
                                    tmp_path / name, cli_env)
    assert code == 0, f"{name} exited {code} (None: still running after 600 s):\n{err[-4000:]}"
    return json.loads(out.strip().splitlines()[-1])


def test_ray_makes_the_same_keys_and_files_as_one_worker(tmp_path, cli_env):
    found = scenario("same_keys", tmp_path, cli_env)
    assert {state for state, _ in found["states"].values()} == {"done"}, found["states"]
    assert found["one"] == found["ray"]
    assert len(found["ray"]) == 8


def test_a_worker_killed_mid_stage_is_retried_from_its_checkpoint(tmp_path, cli_env):
    found = scenario("killed_worker", tmp_path, cli_env)
    assert found["states"] == {"toy_hold": "done", "toy_scale": "done"}
    assert found["killed_at"] == found["resumed_from"] == 10  # the retry went on from the checkpoint
    assert found["total"] == sum(range(120))
