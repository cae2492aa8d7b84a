"""The synthesis chain on CartPole-v1, a vector observation (issue 26): teacher (an MLP), rollouts, saliency,
masking, regimes, distillation, fine-tuning and evaluation through the CLI, at budgets of a few hundred steps,
with CartPole's plug-in (synth.envs.families) deciding what the stages record and count as success."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from synth.artifacts import load_npz

TINY = Path(__file__).parents[1] / "data" / "tiny_cartpole.yaml"

pytestmark = pytest.mark.slow


def _runs(root: Path) -> dict[str, Path]:
    status = subprocess.run([sys.executable, "-m", "synth.cli", "status", "-p", str(TINY), "--root", str(root),
                             "--json"], capture_output=True, text=True, check=True)
    nodes = json.loads(status.stdout)["nodes"]
    return {n["node"]: root / n["stage"] / n["key"][:16] for n in nodes if n["state"] == "cached"}


def test_the_chain_runs_on_cartpole_to_evaluation(tmp_path):
    root = tmp_path / "runs"
    run = subprocess.run([sys.executable, "-m", "synth.cli", "run", "all", "-p", str(TINY), "--root", str(root),
                          "--quiet"], capture_output=True, text=True, timeout=900)
    assert run.returncode == 0, run.stderr
    runs = _runs(root)
    assert set(runs) == {"teacher", "rollouts", "saliency", "masking", "regimes", "distill", "monolithic",
                         "finetune", "finetune_mono", "evaluate", "evaluate_mono"}
    metrics = {n: json.loads((p / "manifest.json").read_text())["metrics"] for n, p in runs.items()}
    assert metrics["teacher"]["env_id"] == "CartPole-v1" and metrics["teacher"]["t_max"] == 100
    d = load_npz(runs["rollouts"] / "rollouts.npz")
    assert d["obs"].dtype == np.float32 and d["obs"].shape[1:] == (4,) and "carrying" not in d  # no MiniGrid probe
    assert d["episode_length"].max() <= 100  # T_max cuts CartPole's episodes
    # success is a return of 475 (CartPole's reward_threshold): out of reach in 100 steps, though every step pays
    # +1 (MiniGrid's rule, a positive last reward, would count every episode)
    assert metrics["rollouts"]["success_rate"] == 0.0 and metrics["teacher"]["success_sampled"] == 0.0
    for node in ("finetune", "finetune_mono"):
        curve = pd.read_csv(runs[node] / "curve.csv")
        assert (curve["train_success"] == 0).all() and (curve["train_return"] > 0).all()
    for node in ("evaluate", "evaluate_mono"):
        episodes = pd.read_csv(runs[node] / "episodes.csv")
        assert len(episodes) == 4 and not episodes["success"].any() and (episodes["return"] > 0).all()
    assert set(metrics["saliency"]["channel_share"]) == {"cart position", "cart velocity", "pole angle",
                                                         "pole angular velocity"}
    assert sum(metrics["saliency"]["channel_share"].values()) == pytest.approx(1.0)
    assert metrics["masking"]["components"] == 4 and metrics["masking"]["masked_components"] == 1
    table = pd.read_csv(runs["regimes"] / "regimes.csv")
    assert {"dominant_actions", "pole_angle_z", "episode_phase_mean"} <= set(table.columns)
    assert "key_visible_pct" not in table.columns  # MiniGrid's descriptors stay MiniGrid's
    student = json.loads((runs["distill"] / "student.json").read_text())
    assert student["architecture"] == "mlp" and student["obs_shape"] == [4] and student["n_actions"] == 2
    assert (runs["evaluate"] / "call_trace.png").stat().st_size > 1000
