"""The teacher's PPO update pinned by value on one minibatch of a tiny rollout (issue #25).

``TeacherPPO.train`` writes SB3's ``PPO.train`` out minibatch for minibatch; the test against SB3
(test_teacher_ppo.py) holds it to SB3's parameters, here the loss it back-propagates is worked out
from the formulas themselves, term by term, with stored log-probabilities moved off the policy's so
that the clipped surrogate's ``min`` and clip range show.

[PPO] Schulman et al. 2017, eq. (7): ``L^CLIP = E_t[min(r_t A_t, clip(r_t, 1 - eps, 1 + eps) A_t)]``;
eq. (9): maximise ``L^CLIP - c1 L^VF + c2 S[pi]``. SB3 minimises ``policy_loss + ent_coef *
entropy_loss + vf_coef * value_loss`` with ``policy_loss = -L^CLIP`` on advantages normalised per
minibatch, ``entropy_loss = -mean(H)``, ``value_loss = MSE(R, V)``; approx KL is SB3 #417's ``mean((r - 1)
- log r)``.
"""

import copy

import numpy as np
import pytest
import torch
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.logger import Logger

from synth.envs.minigrid import make_teacher_env
from synth.teacher.config import TeacherConfig
from synth.teacher.training import new_model

ENV = "MiniGrid-KeyCorridorS3R1-v0"
CFG = dict(env_id=ENV, n_envs=2, n_steps=8, batch_size=16, n_epochs=1, clip_range=0.2, ent_coef=0.05, vf_coef=0.5,
           max_grad_norm=0.01, learning_rate=1e-3, gamma=0.9, gae_lambda=0.8, t_max=24)


def collected(**overrides):
    """A teacher as the stage builds it (:func:`new_model`), after one rollout of 2 x 8 steps."""
    cfg = TeacherConfig(**{**CFG, **overrides})
    env = make_vec_env(make_teacher_env, n_envs=cfg.n_envs, seed=0, env_kwargs={"env_id": ENV, "t_max": cfg.t_max})
    model = new_model(cfg, env)
    model.set_logger(Logger(folder=None, output_formats=[]))
    _, callback = model._setup_learn(cfg.n_envs * cfg.n_steps, None)
    callback.on_training_start(locals(), globals())
    assert model.collect_rollouts(model.env, callback, model.rollout_buffer, n_rollout_steps=model.n_steps)
    return model, cfg


def flat(buffer, name):
    x = getattr(buffer, name)
    return torch.as_tensor(x.reshape(-1, *x.shape[2:]))


def test_new_model_takes_the_configs_hyperparameters():
    model, cfg = collected()
    assert (model.clip_range(1.0), model.ent_coef, model.vf_coef, model.max_grad_norm) == (0.2, 0.05, 0.5, 0.01)
    assert (model.gamma, model.gae_lambda, model.n_epochs, model.batch_size, model.n_steps) == (0.9, 0.8, 1, 16, 8)
    assert model.learning_rate == 1e-3 and model.normalize_advantage and model.clip_range_vf is None
    model.get_env().close()


def test_stored_log_probs_equal_the_updates_before_any_step():
    """Collection stores ``log pi(a|s)`` and ``V(s)`` of the policy it sampled with: the update's first
    minibatch sees ratio 1 on every row (approx KL 0, nothing clipped)."""
    model, _ = collected()
    buf = model.rollout_buffer
    with torch.no_grad():
        values, logp, _ = model.policy.evaluate_actions(flat(buf, "observations"), flat(buf, "actions").long().flatten())
    np.testing.assert_allclose(logp.numpy(), buf.log_probs.reshape(-1), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(values.flatten().numpy(), buf.values.reshape(-1), rtol=1e-5, atol=1e-6)
    model.train()
    logged = model.logger.name_to_value
    assert logged["train/approx_kl"] == pytest.approx(0.0, abs=1e-9) and logged["train/clip_fraction"] == 0.0
    model.get_env().close()


def test_teacher_update_loss_is_the_sum_of_its_terms():
    """One minibatch (the whole 16-row rollout), stored log-probs moved by hand-picked offsets (ratios
    0.61, 1.65, 1.11, 0.74, 1.05): the logged terms and the loss equal the formulas, and the gradient
    left on the policy's parameters is that of the formula's loss, clipped to ``max_grad_norm`` (0.01: it binds)."""
    model, cfg = collected()
    buf = model.rollout_buffer
    buf.log_probs = (buf.log_probs - np.resize([-0.5, 0.5, 0.1, -0.3, 0.05], buf.log_probs.shape)).astype(np.float32)
    obs, actions = flat(buf, "observations"), flat(buf, "actions").long().flatten()
    old, adv, returns = flat(buf, "log_probs").flatten(), flat(buf, "advantages").flatten(), flat(buf, "returns").flatten()
    reference = copy.deepcopy(model.policy)  # SB3's own ActorCriticPolicy, at the parameters before the step
    values, logp, entropy = reference.evaluate_actions(obs, actions)
    a = (adv - adv.mean()) / (adv.std() + 1e-8)
    r = torch.exp(logp - old)
    eps = cfg.clip_range
    policy_loss = -torch.min(a * r, a * torch.clamp(r, 1 - eps, 1 + eps)).mean()
    value_loss = ((returns - values.flatten()) ** 2).mean()
    entropy_loss = -entropy.mean()
    loss = policy_loss + cfg.ent_coef * entropy_loss + cfg.vf_coef * value_loss
    loss.backward()
    assert torch.nn.utils.clip_grad_norm_(reference.parameters(), cfg.max_grad_norm) > 2 * cfg.max_grad_norm
    with torch.no_grad():
        expected_kl = ((r - 1) - (logp - old)).mean().item()
        expected_clip = ((r - 1).abs() > eps).float().mean().item()
    assert 0.2 < expected_clip < 1.0
    model.train()
    logged = model.logger.name_to_value
    assert logged["train/policy_gradient_loss"] == pytest.approx(policy_loss.item(), rel=1e-5, abs=1e-6)
    assert logged["train/value_loss"] == pytest.approx(value_loss.item(), rel=1e-5)
    assert logged["train/entropy_loss"] == pytest.approx(entropy_loss.item(), rel=1e-5)
    assert logged["train/loss"] == pytest.approx(loss.item(), rel=1e-5, abs=1e-6)
    assert logged["train/approx_kl"] == pytest.approx(expected_kl, rel=1e-4)
    assert logged["train/clip_fraction"] == pytest.approx(expected_clip)
    for p, q in zip(model.policy.parameters(), reference.parameters()):
        torch.testing.assert_close(p.grad, q.grad, rtol=1e-4, atol=1e-6)
    model.get_env().close()
