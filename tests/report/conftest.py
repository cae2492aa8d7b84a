"""A second tiny pipeline on KeyCorridorS3R3 (the chapter's env), run once per session up to regimes."""

from pathlib import Path

import pytest

S3R3 = Path(__file__).parents[1] / "data" / "tiny_s3r3.yaml"


@pytest.fixture(scope="session")
def s3r3_runs(tmp_path_factory):
    """Teacher, rollouts, saliency, masking and regimes of ``tiny_s3r3`` (distillation onwards not run)."""
    from synth.pipeline.runner import load_pipeline, run_pipeline

    root = tmp_path_factory.mktemp("s3r3_runs")
    pipe = load_pipeline(str(S3R3), root=str(root))
    return pipe, run_pipeline(pipe, ["masking", "regimes"], quiet=True)
