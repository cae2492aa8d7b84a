"""The saliency and masking stages at the end of the tiny quick pipeline (real training, real captum)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from synth.artifacts import load_json, load_npz
from synth.saliency.core import saliency_maps
from synth.saliency.stage import render_observation
from synth.nets.sb3 import action_probs
from synth.teacher.loading import load_policy

pytestmark = pytest.mark.slow


def test_saliency_maps_every_frame_of_d(tiny_runs):
    _, runs = tiny_runs
    d = load_npz(runs["rollouts"].file("rollouts.npz"))
    s = load_npz(runs["saliency"].file("saliency.npz"))["saliency"]
    assert s.shape == d["obs"].shape and s.dtype == np.float32
    peaks = s.reshape(len(s), -1).max(axis=1)
    assert np.all((np.isclose(peaks, 1.0)) | (peaks == 0))  # per-frame max normalisation
    policy = load_policy(runs["teacher"].file("teacher.zip")).policy
    again = saliency_maps(lambda x: action_probs(policy, x), d["obs"][:64], d["actions"][:64])
    np.testing.assert_allclose(again, s[:64], atol=1e-5)
    m = runs["saliency"].metrics
    assert m["frames"] == len(s) and sum(m["channel_share"].values()) == pytest.approx(1.0)


def test_saliency_figure_shows_frames_from_different_phases(tiny_runs):
    _, runs = tiny_runs
    frames = load_json(runs["saliency"].file("figure_frames.json"))
    d = load_npz(runs["rollouts"].file("rollouts.npz"))
    if d["episode_success"].any():
        assert runs["saliency"].file("saliency_phases.png").stat().st_size > 10_000
        assert len(set(d["step_index"][frames])) == len(frames) or len(set(d["episode_index"][frames])) > 1
    picture = render_observation(d["obs"][0], tile_size=8)
    assert picture.shape == (56, 56, 3) and picture.dtype == np.uint8


def test_masking_reports_the_three_conditions_with_episode_counts(tiny_runs):
    _, runs = tiny_runs
    m = runs["masking"].metrics
    assert m["masked_components"] == 29 and m["components"] == 147
    for c in ("unmasked", "top", "random"):
        assert m[f"episodes_{c}"] == 6 and 0.0 <= m[f"success_{c}"] <= 1.0
    table = pd.read_csv(runs["masking"].file("masking.csv"))
    assert table.groupby("condition").size().to_dict() == {"random": 6, "top": 6, "unmasked": 6}
    assert table.groupby("condition")["success"].mean()["top"] == m["success_top"]
    # Same held-out seeds in every condition, disjoint from the rollouts' episodes.
    seeds = table.groupby("condition")["seed"].apply(sorted)
    assert seeds["top"] == seeds["random"] == seeds["unmasked"]
    assert not set(seeds["top"]) & set(load_npz(runs["rollouts"].file("rollouts.npz"))["episode_seed"])


def test_cli_runs_the_quick_chain_and_inspects_it(tmp_path):
    """`synth run masking -p quick` end to end in a subprocess, then `synth inspect`."""
    import subprocess
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "teacher"))
    from tiny_teacher import TINY

    synth = Path(sys.executable).with_name("synth")
    sets = [arg for s in TINY for arg in ("--set", s)]
    done = subprocess.run([str(synth), "--quiet", "run", "masking", "-p", "quick", "--root", str(tmp_path), *sets],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    for stage in ("teacher", "rollouts", "saliency", "masking"):
        assert list(tmp_path.glob(f"{stage}/*/manifest.json")), stage
    shown = subprocess.run([str(synth), "inspect", "masking", "-p", "quick", "--root", str(tmp_path), *sets],
                           capture_output=True, text=True, timeout=120)
    assert shown.returncode == 0, shown.stderr[-2000:]
    assert "top" in shown.stdout and "random" in shown.stdout and "29 of 147" in shown.stdout
    bad = subprocess.run([str(synth), "run", "teacher", "-p", "quick", "--root", str(tmp_path),
                          "--set", "teacher.load=nope/missing.zip"], capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and "Traceback" not in bad.stderr
    assert bad.stderr.strip() == "synth: error: teacher.load: no such file: nope/missing.zip"
