"""The distill and monolithic stages on the tiny pipeline (real training, tiny budgets)."""


import pytest

from synth.artifacts import load_json
from synth.nets.student import load_student
from synth.nets.policy import param_count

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


def test_every_evaluation_states_both_parameter_counts_and_both_action_modes(tiny_runs):
    _, runs = tiny_runs
    shared, mono = runs["distill_shared"].metrics, runs["monolithic_pr"].metrics
    assert shared["router_encoder"] == "shared" and shared["router_frozen_params"] > shared["router_params"] > 0
    assert shared["student_params"] == shared["pool_params"] + shared["router_params"] + shared["router_frozen_params"]
    assert mono["match"] == "pool_router" and mono["matched_params"] == mono["pool_params"] + mono["router_params_matched"]
    assert abs(mono["params"] - mono["matched_params"]) / mono["matched_params"] < 0.05
    for name in ("evaluate", "evaluate_mono", "validate_shared"):
        m = runs[name].metrics
        assert {"success_pct_greedy", "success_pct_sampled", "return_greedy", "return_sampled"} <= set(m)
        assert m["pool_params"] > 0 and m["student_params"] >= 0.95 * m["pool_params"]
    assert runs["validate_shared"].metrics["split"] == "validation" and runs["evaluate"].metrics["split"] == "test"
    assert runs["validate_shared"].metrics["router_encoder"] == "shared"
