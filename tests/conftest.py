"""Shared fixtures: the tiny synthesis pipeline, run once per test session."""

import os
from pathlib import Path

from synth import numerics

# every test computes under the default numerics profile, as `synth` does; set before anything
# loads numpy (OpenBLAS reads its core type when it loads) or runs a torch kernel
numerics.apply()

import pytest  # noqa: E402

os.environ.setdefault("MPLBACKEND", "Agg")
TINY = Path(__file__).parent / "data" / "tiny.yaml"


@pytest.fixture(scope="session")
def tiny_runs(tmp_path_factory):
    """The tiny pipeline, run through evaluate, in a session-wide runs root."""
    from synth.pipeline.runner import load_pipeline, run_pipeline

    root = tmp_path_factory.mktemp("tiny_runs")
    pipe = load_pipeline(str(TINY), root=str(root))
    runs = run_pipeline(pipe, quiet=True)
    return pipe, runs
