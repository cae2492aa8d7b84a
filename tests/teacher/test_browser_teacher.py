"""Route 1 on BrowserEnv: behaviour cloning by hand, and the whole chain at a tiny budget on a real Chromium
(teacher, rollouts with info labels, saliency on the zoomed frames, regimes, descriptors, distillation,
fine-tuning, evaluation)."""

import numpy as np
import pytest
import torch

from synth.artifacts import load_npz
from synth.nets.policy import PolicyNet
from synth.pipeline.runner import load_pipeline, run_pipeline
from synth.teacher.browser import behaviour_clone


def test_behaviour_clone_fits_a_separable_rule():
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    obs = rng.random((64, 3, 36, 36), dtype=np.float32)
    actions = (obs[:, 0, :18].mean(axis=(1, 2)) > obs[:, 0, 18:].mean(axis=(1, 2))).astype(np.int64)
    net = PolicyNet("nature", (3, 36, 36), 2)
    before = float((net(torch.as_tensor(obs)).argmax(-1).numpy() == actions).mean())
    after = behaviour_clone(net, obs, actions, epochs=60, batch_size=16, lr=1e-3, seed=0)
    assert after >= 0.95 and after > before


CHAIN = """\
seed: 0
stages:
  teacher: {stage: browser_teacher, env_id: synth/BrowserEnv-Form-L0-Frames-v0, demo_episodes: 2, bc_epochs: 2,
    dagger_iterations: 1, dagger_episodes: 1, dagger_epochs: 1, total_timesteps: 16, n_envs: 1, n_steps: 16, batch_size: 8, n_epochs: 1, eval_episodes: 1}
  rollouts: {stage: browser_rollouts, frames: 20}
  saliency: {stage: browser_saliency, pool: 8, figure_frames: 2}
  regimes: {feature: saliency, ks: [2], random_segment_mean: 4.0}
  regime_labels: {stage: browser_regime_labels, inputs: {regimes: regimes}}
  distill: {specialist_steps: 2, router_steps: 2, batch_size: 8}
  finetune: {inputs: {student: distill}, total_timesteps: 16, n_envs: 1, n_steps: 16, batch_size: 8, n_epochs: 1,
    imitation_coef: 0.0, checkpoint_every: 1}
  evaluate: {inputs: {student: finetune}, episodes: 1, mode: sampled, strip_frames: 0}
"""


@pytest.mark.slow
@pytest.mark.browser
def test_tiny_synthesis_chain_on_browserenv(tmp_path):
    path = tmp_path / "chain.yaml"
    path.write_text(CHAIN)
    runs = run_pipeline(load_pipeline(str(path), root=str(tmp_path / "runs")), quiet=True)
    t = runs["teacher"].metrics
    assert t["demo_success"] == 1.0 and t["demo_frames"] > 0 and t["ppo_timesteps"] == 16
    assert 0.0 <= t["success_sampled"] <= 1.0 and t["env_id"] == "synth/BrowserEnv-Form-L0-Frames-v0"
    (dagger,) = t["dagger"]  # one DAgger iteration: the learner's episode, labelled by the expert, joins the data
    assert dagger["new_frames"] > 0 and dagger["frames"] == t["demo_frames"] + dagger["new_frames"] == t["labelled_frames"]
    d = load_npz(runs["rollouts"].file("rollouts.npz"))
    n = len(d["obs"])
    assert n >= 20 and d["obs"].shape[1:] == (3, 96, 96) and d["probs"].shape == (n, 17)  # 13 pointer actions + 1 token + Tab, Enter, Backspace
    assert d["episode_starts"][0] and d["text_focus"][0]  # level 0 autofocuses the field at the start
    np.testing.assert_allclose(d["probs"].sum(1), 1.0, atol=1e-5)
    maps = load_npz(runs["saliency"].file("saliency.npz"))["saliency"]
    assert maps.shape == (n, 12, 12) and np.allclose(maps.reshape(n, -1).max(1), 1.0)
    assert runs["regimes"].metrics["k"] == 2
    labels = runs["regime_labels"].metrics
    assert 0.0 <= labels["phase_nmi"] <= 1.0 and sum(labels["phase_share_pct"]) == pytest.approx(100.0)
    e = runs["evaluate"].metrics
    assert e["kind"] == "graph" and e["k"] == 2 and e["episodes"] == 1


@pytest.mark.parametrize("field, value, message", [
    ("dagger_beta", 1.5, "dagger_beta: expected a value in [0, 1], got 1.5"),
    ("dagger_iterations", -1, "dagger_iterations: expected a value >= 0, got -1"),
    ("dagger_episodes", 0, "dagger_episodes"),
])
def test_bad_dagger_settings_are_refused_in_one_line(field, value, message):
    from synth.errors import ConfigError
    from synth.teacher.browser_config import BrowserTeacherConfig

    with pytest.raises(ConfigError, match=message.replace("[", r"\[").replace("]", r"\]")):
        BrowserTeacherConfig(**{field: value})
