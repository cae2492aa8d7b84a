"""The distill and monolithic stages on the tiny pipeline (real training, tiny budgets)."""


import pytest

from synth.artifacts import load_json
from synth.distill.loading import load_student
from synth.distill.nets import param_count

from pathlib import Path

TINY = Path(__file__).parents[1] / "data" / "tiny.yaml"

pytestmark = pytest.mark.slow


def test_monolithic_matches_pool_parameters(tiny_runs):
    _, runs = tiny_runs
    _, specialists, meta = load_student(runs["distill"])
    pool = sum(param_count(s) for s in specialists)
    _, (mono,), mono_meta = load_student(runs["monolithic"])
    assert abs(param_count(mono) - pool) / pool < 0.05
    assert runs["monolithic"].metrics["pool_params"] == pool
    assert runs["evaluate_mono"].metrics["kind"] == "monolithic"


def test_distillation_reduced_kl(tiny_runs):
    _, runs = tiny_runs
    rows = load_json(runs["distill"].file("distill.json"))["specialists"]
    trained = [r for r in rows if r["val_frames"] > 0]
    assert trained and all(r["kl_after"] < r["kl_before"] for r in trained)
