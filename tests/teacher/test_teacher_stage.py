"""The teacher and rollouts stages on real (tiny) PPO training."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pandas as pd
import pytest
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env

from synth.artifacts import load_json, load_npz
from synth.errors import StageError
from synth.teacher.loading import load_policy

from tiny_teacher import run_quick

pytestmark = pytest.mark.slow


def test_teacher_freezes_best_checkpoint_and_evaluates_both_modes(tiny_runs):
    _, runs = tiny_runs
    teacher = runs["teacher"]
    m = teacher.metrics
    assert m["total_timesteps"] >= 4096 and m["eval_episodes"] == 6
    for mode in ("greedy", "sampled"):
        assert 0.0 <= m[f"success_{mode}"] <= 1.0
    assert m["success_reference"] == m["success_sampled"] and m["reference_mode"] == "sampled"
    evaluation = load_json(teacher.file("evaluation.json"))
    assert len(evaluation["greedy"]["success"]) == 6
    assert np.mean(evaluation["sampled"]["success"]) == m["success_sampled"]
    for name in ("teacher.zip", "curve.csv", "learning_curve.png"):
        assert teacher.file(name).stat().st_size > 0
    assert not (teacher.path / ".ckpt").exists()
    curve = pd.read_csv(teacher.path / "curve.csv")
    assert len(curve) >= 3 and curve["timesteps"].iloc[0] == 0
    best = curve[curve["timesteps"] == m["best_timesteps"]]
    assert len(best) == 1 and best["val_success"].iloc[0] == m["best_val_success"] == curve["val_success"].max()


def test_same_config_and_seed_give_the_same_teacher(tiny_runs, tmp_path):
    _, runs = tiny_runs
    again = run_quick(tmp_path, ["rollouts"])
    a = load_policy(runs["teacher"].file("teacher.zip")).policy.state_dict()
    b = load_policy(again["teacher"].file("teacher.zip")).policy.state_dict()
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    assert runs["teacher"].metrics["success_sampled"] == again["teacher"].metrics["success_sampled"]
    da, db = load_npz(runs["rollouts"].file("rollouts.npz")), load_npz(again["rollouts"].file("rollouts.npz"))
    assert da.keys() == db.keys() and all(np.array_equal(da[k], db[k]) for k in da)


def test_env_workers_change_nothing_but_how_the_envs_are_stepped(tiny_runs, tmp_path):
    """env_workers 0 (one process) and 1 (half the envs in a forked worker): the same key, teacher and
    evaluation; the manifest records the setting, the metrics what it resolved to."""
    _, runs = tiny_runs
    in_process = run_quick(tmp_path, ["teacher"], ["teacher.env_workers=0"])["teacher"]
    assert in_process.key == runs["teacher"].key
    assert in_process.path != runs["teacher"].path  # a run of its own, under tmp_path
    forked = run_quick(tmp_path / "forked", ["teacher"], ["teacher.env_workers=1"])["teacher"]
    assert (in_process.manifest["settings"], forked.manifest["settings"]) == ({"env_workers": 0}, {"env_workers": 1})
    assert (in_process.metrics["env_workers"], forked.metrics["env_workers"]) == (0, 1)
    a = load_policy(in_process.file("teacher.zip")).policy.state_dict()
    b = load_policy(forked.file("teacher.zip")).policy.state_dict()
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert load_json(in_process.file("evaluation.json")) == load_json(forked.file("evaluation.json"))


def test_rollouts_store_the_dataset_d(tiny_runs):
    _, runs = tiny_runs
    d = load_npz(runs["rollouts"].file("rollouts.npz"))
    n, e = len(d["obs"]), len(d["episode_success"])
    assert n >= 600 and runs["rollouts"].metrics["frames"] == n
    assert d["obs"].shape == (n, 7, 7, 3) and d["obs"].dtype == np.uint8
    assert d["probs"].shape == (n, 7) and d["hidden"].shape == (n, 64)
    np.testing.assert_allclose(d["probs"].sum(axis=1), 1.0, atol=1e-5)
    assert d["episode_starts"].sum() == e and d["episode_length"].sum() == n
    assert np.array_equal(np.flatnonzero(d["episode_starts"]), np.r_[0, np.cumsum(d["episode_length"])[:-1]])
    # Rewards: a success is an episode whose last reward is positive.
    last = np.cumsum(d["episode_length"]) - 1
    assert np.array_equal(d["rewards"][last] > 0, d["episode_success"])
    # The stored probabilities and hidden units are the frozen teacher's on the stored obs.
    from synth.teacher.core import probs_and_hidden

    policy = load_policy(runs["teacher"].file("teacher.zip")).policy
    probs, hidden = probs_and_hidden(policy, d["obs"][:50])
    np.testing.assert_allclose(probs, d["probs"][:50], rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(hidden, d["hidden"][:50], rtol=1e-5, atol=1e-5)


def test_load_takes_an_existing_zip_and_reproduces_its_evaluation(tiny_runs, tmp_path):
    _, runs = tiny_runs
    path = runs["teacher"].file("teacher.zip")
    loaded = run_quick(tmp_path, ["teacher"], [f"teacher.load={path}"])["teacher"]
    for mode in ("greedy", "sampled"):
        assert loaded.metrics[f"success_{mode}"] == runs["teacher"].metrics[f"success_{mode}"]
    assert loaded.metrics["loaded_from"] == str(path)


def test_a_teacher_with_mismatched_spaces_is_refused(tmp_path):
    cartpole = PPO("MlpPolicy", make_vec_env("CartPole-v1", 1), n_steps=32, batch_size=32, device="cpu")
    cartpole.save(tmp_path / "cartpole.zip")
    with pytest.raises(StageError, match=r"does not fit MiniGrid-KeyCorridorS3R1-v0: observation space \(4,\)"):
        run_quick(tmp_path / "runs", ["teacher"], [f"teacher.load={tmp_path / 'cartpole.zip'}"])
    with pytest.raises(StageError, match="does not fit"):
        load_policy(tmp_path / "cartpole.zip", "KeyCorridorS3R3")


def test_missing_teacher_file_is_an_artifact_error(tmp_path):
    from synth.errors import ArtifactError

    with pytest.raises(ArtifactError, match="no such file"):
        load_policy(tmp_path / "nope.zip")


def test_teacher_resumes_from_its_last_checkpoint_after_sigkill(tmp_path):
    budget = ["teacher.curriculum=[{env_id: KeyCorridorS3R1, steps: 6144}, {env_id: KeyCorridorS3R2, steps: 6144}]",
              "teacher.validate_every=1024"]
    script = textwrap.dedent(f"""
        import sys
        sys.path.insert(0, {os.path.dirname(os.path.dirname(__file__))!r})
        from teacher.tiny_teacher import run_quick
        run_quick({str(tmp_path)!r}, ["teacher"], {budget!r})
    """)
    err = tmp_path / "teacher.err"  # a file, not a pipe: a pipe nobody reads while it trains could fill up
    with open(err, "w") as stderr:
        proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.DEVNULL, stderr=stderr)
    state = None
    end = time.monotonic() + 600  # the event is the checkpoint at 4096 steps; the bound only ends a hung run
    while not (state and state["curve"] and state["curve"][-1]["timesteps"] >= 4096):
        assert proc.poll() is None, f"training ended before it could be killed: {err.read_text()[-500:]}"
        assert time.monotonic() < end, "no checkpoint at 4096 steps within 600 s"
        time.sleep(0.05)
        found = list(tmp_path.glob("teacher/.work-*/.ckpt/state.json"))
        try:
            state = load_json(found[0]) if found else None
        except Exception:  # being replaced right now
            state = None
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    killed_at = state["curve"][-1]["timesteps"]
    assert killed_at < 12288
    run = run_quick(tmp_path, ["teacher"], budget)["teacher"]
    assert run.metrics["resumes"] == 1
    assert run.metrics["total_timesteps"] >= 12288
    steps = pd.read_csv(run.path / "curve.csv")["timesteps"].tolist()
    assert steps == sorted(steps) and steps[0] == 0 and killed_at in steps  # the curve carries on


def test_stopping_rule_freezes_the_first_checkpoint_reaching_the_strength(tmp_path):
    budget = ["teacher.env_id=MiniGrid-Empty-5x5-v0", "teacher.curriculum=[{env_id: MiniGrid-Empty-5x5-v0, steps: 4096}]",
              "teacher.t_max=60", "teacher.validate_every=1024", "teacher.validate_episodes=8"]
    stopped = run_quick(tmp_path / "a", ["teacher"], [*budget, "teacher.stop_at_success=0.25"])["teacher"].metrics
    full = run_quick(tmp_path / "b", ["teacher"], budget)["teacher"].metrics
    assert stopped["stopped_at"] is not None and stopped["best_timesteps"] == stopped["stopped_at"]
    assert stopped["total_timesteps"] < 4096 <= full["total_timesteps"] and full["stopped_at"] is None
    curve = pd.read_csv(tmp_path / "a" / "teacher" / stopped_key(tmp_path / "a") / "curve.csv")
    assert curve["val_success"].iloc[-1] >= 0.25 and (curve["val_success"].iloc[:-1] < 0.25).all()


def stopped_key(root):
    (run,) = [p.name for p in (root / "teacher").iterdir() if not p.name.startswith(".")]
    return run
