"""The synthesis chain on ViZDoom basic, a pixel env (issue 26): a teacher with the chapter's pixel CNN, rollouts,
saliency, masking, regimes, distillation, fine-tuning and evaluation through the CLI at budgets of a few hundred
steps, with the `vizdoom` family's plug-in (synth.envs.families): stacked frames as the saliency's channels,
success as the kill."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from synth.artifacts import load_npz

pytest.importorskip("vizdoom")
TINY = Path(__file__).parents[1] / "data" / "tiny_vizdoom.yaml"

pytestmark = pytest.mark.slow


def test_the_chain_runs_on_vizdoom_basic_to_evaluation(tmp_path):
    root = tmp_path / "runs"
    run = subprocess.run([sys.executable, "-m", "synth.cli", "run", "all", "-p", str(TINY), "--root", str(root),
                          "--quiet"], capture_output=True, text=True, timeout=900)
    assert run.returncode == 0, run.stderr
    status = subprocess.run([sys.executable, "-m", "synth.cli", "status", "-p", str(TINY), "--root", str(root),
                             "--json"], capture_output=True, text=True, check=True)
    nodes = json.loads(status.stdout)["nodes"]
    assert all(n["state"] == "cached" for n in nodes)
    runs = {n["node"]: root / n["stage"] / n["key"][:16] for n in nodes}
    metrics = {n: json.loads((p / "manifest.json").read_text())["metrics"] for n, p in runs.items()}
    d = load_npz(runs["rollouts"] / "rollouts.npz")
    assert d["obs"].dtype == np.float32 and d["obs"].shape[1:] == (4, 84, 84) and "carrying" not in d
    assert d["hidden"].shape[1] == 256  # the pixel CNN's fc 256
    # success is the kill: only the kill pays a positive reward, and it ends the episode
    episodes = pd.read_csv(runs["rollouts"] / "episodes.csv")
    ends = np.cumsum(d["episode_length"]) - 1
    assert (episodes["success"] == (d["rewards"][ends] > 0)).all()
    assert set(metrics["saliency"]["channel_share"]) == {"frame t-3", "frame t-2", "frame t-1", "frame t"}
    assert metrics["masking"]["components"] == 4 * 84 * 84
    assert "dominant_actions" in pd.read_csv(runs["regimes"] / "regimes.csv").columns
    student = json.loads((runs["distill"] / "student.json").read_text())
    assert student["architecture"] == "nature" and student["obs_shape"] == [4, 84, 84]
    assert metrics["evaluate"]["episodes"] == 2
