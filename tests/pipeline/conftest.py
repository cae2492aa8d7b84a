import os
import sys
from pathlib import Path

import pytest

HERE = Path(__file__).parent
sys.path.insert(0, str(HERE))

import toy_stages  # noqa: E402,F401  (registers the toy stages in this process only)

PIPELINE = """\
seed: 0
stages:
  toy_count: {n: 5}
  toy_scale: {factor: 3}
"""


@pytest.fixture
def toy_pipeline(tmp_path):
    path = tmp_path / "toy.yaml"
    path.write_text(PIPELINE)
    return path


@pytest.fixture
def cli_env(tmp_path):
    """Environment for `synth` subprocesses that need the toy stages (loaded as plugins)."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(HERE), env.get("PYTHONPATH", "")])
    env["SYNTH_STAGE_MODULES"] = "toy_stages"
    env["SYNTH_RUNS"] = str(tmp_path / "runs")
    return env
