"""The regimes stage on the tiny pipeline (real training, tiny budgets)."""


import pytest

from synth.artifacts import load_npz

from pathlib import Path

TINY = Path(__file__).parents[1] / "data" / "tiny.yaml"

pytestmark = pytest.mark.slow


def test_regimes_labels_and_tables(tiny_runs):
    pipe, runs = tiny_runs
    reg = runs["regimes"]
    labels = load_npz(reg.file("labels.npz"))
    frames = runs["rollouts"].metrics["frames"]
    assert labels["labels"].shape == labels["raw_labels"].shape == (frames,)
    assert reg.metrics["k"] in (2, 3) and reg.metrics["selected_k"] == reg.metrics["k"]
    assert reg.metrics["pca_variance_kept"] >= 0.95
    assert abs(sum(reg.metrics["sizes_pct"]) - 100) < 1e-6
    assert reg.metrics["mean_segment_smoothed"] >= reg.metrics["mean_segment_raw"]
    for fig in ("pca.png", "timelines.png"):
        assert reg.file(fig).stat().st_size > 1000
