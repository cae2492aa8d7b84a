"""--executor ray: stages as Ray tasks on a local instance; same keys and files as -j 1; lost workers retried.

Each scenario (tests/pipeline/ray_scenarios.py) runs in a child process with its own local Ray
instance, so a Ray failure that ends its host process fails one test instead of the whole run.
"""

import json
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("ray")  # the `ray` extra; `make test` installs it

HERE = Path(__file__).parent


def scenario(name: str, tmp_path: Path, cli_env: dict) -> dict:
    out = subprocess.run([sys.executable, str(HERE / "ray_scenarios.py"), name, str(tmp_path)], env=cli_env,
                         capture_output=True, text=True, timeout=420)
    assert out.returncode == 0, f"{name} exited {out.returncode}:\n{out.stderr[-4000:]}"
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_ray_makes_the_same_keys_and_files_as_one_worker(tmp_path, cli_env):
    found = scenario("same_keys", tmp_path, cli_env)
    assert {state for state, _ in found["states"].values()} == {"done"}, found["states"]
    assert found["one"] == found["ray"]
    assert len(found["ray"]) == 8


def test_a_worker_killed_mid_stage_is_retried_from_its_checkpoint(tmp_path, cli_env):
    found = scenario("killed_worker", tmp_path, cli_env)
    assert found["states"] == {"toy_count": "done", "toy_scale": "done"}
    assert found["resumed_from"] >= found["killed_at"] >= 10  # the retry went on from the checkpoint
    assert found["total"] == sum(range(120))
