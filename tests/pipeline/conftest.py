import os
import sys
from pathlib import Path

import pytest

HERE = Path(__file__).parent
os.environ["SYNTH_STAGE_MODULES"] = "toy_stages"
sys.path.insert(0, str(HERE))

import synth.pipeline.registry as registry  # noqa: E402

registry._loaded = False  # pick up the toy stages even if the registry was loaded earlier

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
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(HERE), env.get("PYTHONPATH", "")])
    env["SYNTH_STAGE_MODULES"] = "toy_stages"
    env["SYNTH_RUNS"] = str(tmp_path / "runs")
    return env
