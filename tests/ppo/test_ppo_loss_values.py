"""Every loss GraphPPO trains with, pinned by value on hand-made batches (issue #25).

The pattern is SB3's ``tests/test_gae.py``: a batch small enough to work the number out in the test
from the formula, quoted beside it, and compared with what the code computes. "Finite", "zero at the
teacher" or "positive elsewhere" hold for ``min`` and ``max`` of PPO's surrogate alike and for both
directions of a KL; a value does not.

Then the wiring: on one minibatch per module (``n_epochs=1``, a minibatch larger than the rollout),
the loss each module back-propagates (captured where :meth:`GraphPPO._step` receives it) equals the
sum of the terms the config enables, each worked out here from the formula on the rollout's own
rows, and the log-probabilities stored at collection equal those the update recomputes before any
step (ratio 1, approx KL 0), the return heads' included.

References quoted below:

* [PPO] Schulman et al. 2017, "Proximal Policy Optimization Algorithms", eq. (7) and (9).
* [Switch] Fedus et al. 2021, "Switch Transformers", eq. (4)-(6).
* [OC] Bacon et al. 2017, "The Option-Critic Architecture", Theorem 2 (termination gradient).
* The chapter, Section 5.6 ("Training schedule"): "The full graph is then fine-tuned with PPO, using
  an auxiliary imitation term and a small router load-balancing penalty adapted from mixture-of-experts
  training."
"""

import copy
import math

import numpy as np
import pytest
import torch

from synth.nets.policy import PolicyNet, RouterNet
from synth.envs.minigrid import make_teacher_env
from synth.ppo import update as update_module  # where the trainer computes its PPO terms
from synth.ppo.config import PPOConfig
from synth.ppo.core import balance_loss, bernoulli_logp, imitation_kl, joint_ppo_terms, normalise, ppo_terms
from synth.ppo.trainer import GraphPPO

ENV, SHAPE, N_ACTIONS = "MiniGrid-KeyCorridorS3R1-v0", (7, 7, 3), 7

# four rows of a 3-action policy whose probabilities are exact: logits = log p
PROBS = np.array([[0.5, 0.25, 0.25], [0.2, 0.3, 0.5], [0.1, 0.6, 0.3], [0.25, 0.25, 0.5]])
ACTIONS = np.array([0, 2, 1, 2])
# the ratios pi/pi_old and advantages of the four rows, chosen so that each case of the clipped
# surrogate occurs once at eps = 0.2 (A > 0 clipped above, A < 0 clipped below, inside the band, and
# A > 0 with the ratio below the band, where min keeps the unclipped r * A):
RATIOS = np.array([1.5, 0.5, 1.1, 0.7])
ADV = np.array([1.0, -1.0, 2.0, 1.0])
# min(r A, clip(r, 0.8, 1.2) A) = [min(1.5, 1.2), min(-0.5, -0.8), min(2.2, 2.2), min(0.7, 0.8)]
#                               = [1.2, -0.8, 2.2, 0.7]        (max would give [1.5, -0.5, 2.2, 0.8];
#                                                              eps 0.4 would give [1.4, -0.6, 2.2, 0.7])
SURROGATE = -(1.2 - 0.8 + 2.2 + 0.7) / 4  # = -0.825
VALUES, RETURNS = np.array([0.5, -1.0, 2.0, 0.0]), np.array([1.0, 1.0, 1.0, 1.0])
VALUE_LOSS = (0.25 + 4.0 + 1.0 + 1.0) / 4  # mean (V - R)^2 = 1.5625


def t(a, dtype=torch.float32):
    return torch.as_tensor(np.asarray(a), dtype=dtype)


def entropy_of(p):
    return float(-(p * np.log(p)).sum(-1).mean())


# -- the pure functions, by hand ------------------------------------------------------------------

def test_ppo_terms_clipped_surrogate_value_and_entropy_by_hand():
    """[PPO] eq. (7): ``L^CLIP = E_t[min(r_t A_t, clip(r_t, 1 - eps, 1 + eps) A_t)]``, ``r_t =
    pi(a_t|s_t) / pi_old(a_t|s_t)``; eq. (9): maximise ``L^CLIP - c1 L^VF + c2 S``, i.e. minimise
    ``-L^CLIP + c1 (V - R)^2 - c2 H[pi]``. Diagnostics: approx KL is Schulman's k3 estimator
    ``E[(r - 1) - log r]``; the clip fraction the share of ``|r - 1| > eps``."""
    logp = np.log(PROBS[np.arange(4), ACTIONS])
    old = logp - np.log(RATIOS)
    out = ppo_terms(t(np.log(PROBS)), t(VALUES), t(ACTIONS, torch.long), t(old), t(ADV), t(RETURNS),
                    clip_range=0.2, vf_coef=0.5, ent_coef=0.01)
    entropy = entropy_of(PROBS)
    assert out.policy_loss == pytest.approx(SURROGATE, abs=1e-6)
    assert out.value_loss == pytest.approx(VALUE_LOSS, abs=1e-6)
    assert out.entropy == pytest.approx(entropy, abs=1e-6)
    assert out.loss.item() == pytest.approx(SURROGATE + 0.5 * VALUE_LOSS - 0.01 * entropy, abs=1e-6)
    assert out.clip_fraction == 0.75  # 1.5, 0.5 and 0.7 lie outside [0.8, 1.2]
    assert out.approx_kl == pytest.approx(float(np.mean((RATIOS - 1) - np.log(RATIOS))), abs=1e-6)


def test_ppo_terms_gradient_is_zero_where_the_clip_binds():
    """[PPO]: "we only ignore the change in probability ratio when it would make the objective
    improve, and we include it when it makes the objective worse". Rows 0 and 1 are clipped: no
    gradient; rows 2 and 3 are not: ``d(-L^CLIP)/d logits_t = -(r_t A_t / N) (onehot(a_t) - p_t)``."""
    logits = torch.tensor(np.log(PROBS), dtype=torch.float32, requires_grad=True)
    old = t(np.log(PROBS[np.arange(4), ACTIONS]) - np.log(RATIOS))
    out = ppo_terms(logits, t(VALUES), t(ACTIONS, torch.long), old, t(ADV), t(RETURNS), 0.2, 0.0, 0.0)
    out.loss.backward()
    g = np.array([0.0, 0.0, -1.1 * 2.0 / 4, -0.7 * 1.0 / 4])
    expected = g[:, None] * (np.eye(3)[ACTIONS] - PROBS)
    np.testing.assert_allclose(logits.grad.numpy(), expected, atol=1e-6)


def test_normalise_is_zero_mean_unit_std_per_minibatch():
    """``A <- (A - mean A) / (std A + 1e-8)`` (CleanRL's ``norm_adv``, SB3's ``normalize_advantage``,
    the unbiased std as torch's default); a single sample is left as it is (SB3 #325)."""
    adv = torch.tensor([1.0, 2.0, 3.0, 6.0])  # mean 3, unbiased variance (4 + 1 + 0 + 9) / 3
    expected = (np.array([1.0, 2.0, 3.0, 6.0]) - 3.0) / math.sqrt(14 / 3)
    np.testing.assert_allclose(normalise(adv).numpy(), expected, rtol=1e-6)
    assert normalise(torch.tensor([5.0])).tolist() == [5.0]


def test_bernoulli_logp_is_log_beta_then_log_one_minus_beta():
    """The return head: ``beta = sigmoid(x)``; a return has log-prob ``log beta``, going on ``log(1 - beta)``."""
    log_beta, log_stay = bernoulli_logp(np.array([math.log(3.0), 0.0, -math.log(3.0)]))
    np.testing.assert_allclose(log_beta, np.log([0.75, 0.5, 0.25]), rtol=1e-12)
    np.testing.assert_allclose(log_stay, np.log([0.25, 0.5, 0.75]), rtol=1e-12)


def test_joint_ppo_terms_by_hand():
    """A unit with a return head decides (return now?, action) per row. Row 0 acts before k_min (no
    head decision): ``log pi(a)``; rows 1 and 3 went on: ``log pi(a) + log(1 - beta)``; row 2 is a return
    row: ``log beta``, no action, no value target. Entropy: ``H[pi]`` on acting rows plus the Bernoulli
    ``H[beta]`` where the head decided, averaged over all rows; the value loss over acting rows only."""
    x = np.array([5.0, math.log(3.0), -math.log(3.0), 0.0])  # beta = [., 0.75, 0.25, 0.5]
    beta = 1 / (1 + np.exp(-x))
    is_action, decided = np.array([True, True, False, True]), np.array([False, True, True, True])
    actions = np.where(is_action, ACTIONS, 0)
    logp = (is_action * np.log(PROBS[np.arange(4), actions])
            + decided * np.where(is_action, np.log(1 - beta), np.log(beta)))
    # by hand: [log .5, log .5 + log .25, log .25, log .5 + log .5]
    np.testing.assert_allclose(logp, np.log([0.5, 0.5 * 0.25, 0.25, 0.25]), rtol=1e-12)
    old = logp - np.log(RATIOS)
    out = joint_ppo_terms(t(np.log(PROBS)), t(VALUES), t(x), t(actions, torch.long), t(is_action, torch.bool),
                          t(decided, torch.bool), t(old), t(ADV), t(RETURNS), 0.2, 0.5, 0.01)
    value = (0.25 + 4.0 + 1.0) / 3  # rows 0, 1, 3
    h_pi = -(PROBS * np.log(PROBS)).sum(-1)
    h_beta = -(beta * np.log(beta) + (1 - beta) * np.log(1 - beta))
    entropy = float(np.mean(is_action * h_pi + decided * h_beta))
    assert out.policy_loss == pytest.approx(SURROGATE, abs=1e-6)
    assert out.value_loss == pytest.approx(value, abs=1e-6)
    assert out.entropy == pytest.approx(entropy, abs=1e-6)
    assert out.loss.item() == pytest.approx(SURROGATE + 0.5 * value - 0.01 * entropy, abs=1e-6)
    assert out.return_prob == pytest.approx((0.75 + 0.25 + 0.5) / 3)
    assert out.approx_kl == pytest.approx(float(np.mean((RATIOS - 1) - np.log(RATIOS))), abs=1e-6)


def test_balance_loss_by_hand():
    """[Switch] eq. (4): ``loss = alpha * N * sum_i f_i * P_i``, ``f_i`` the fraction of tokens (calls)
    dispatched to expert ``i``, ``P_i`` the mean router probability of ``i`` (the coefficient is
    ``balance_coef``, applied by the trainer)."""
    choices = torch.tensor([0, 0, 1, 0])  # f = [0.75, 0.25]
    probs = torch.tensor([[0.9, 0.1], [0.6, 0.4], [0.3, 0.7], [0.8, 0.2]])  # P = [0.65, 0.35]
    assert balance_loss(choices, probs, 2).item() == pytest.approx(2 * (0.75 * 0.65 + 0.25 * 0.35))  # 1.15
    # the gradient flows through P only (f is a count): d/dP_i = N f_i / n_rows per row
    probs.requires_grad_(True)
    balance_loss(choices, probs, 2).backward()
    np.testing.assert_allclose(probs.grad.numpy(), np.tile([2 * 0.75 / 4, 2 * 0.25 / 4], (4, 1)), rtol=1e-6)


def test_imitation_kl_is_teacher_to_unit_by_hand():
    """Section 5.6's imitation term: ``KL(pi_T || pi_unit) = sum_a pi_T(a) (log pi_T(a) - log pi_unit(a))``,
    mean over the batch. The reverse direction gives another number on the same rows."""
    p_t = np.array([[0.9, 0.05, 0.05], [0.5, 0.25, 0.25]])
    q = np.array([[0.2, 0.4, 0.4], [0.5, 0.25, 0.25]])
    forward = (0.9 * math.log(0.9 / 0.2) + 2 * 0.05 * math.log(0.05 / 0.4) + 0.0) / 2  # 0.573
    reverse = (0.2 * math.log(0.2 / 0.9) + 2 * 0.4 * math.log(0.4 / 0.05) + 0.0) / 2  # 0.681
    assert abs(forward - reverse) > 0.05
    assert imitation_kl(t(p_t), t(np.log(q))).item() == pytest.approx(forward, abs=1e-6)


# -- the wiring: what one minibatch back-propagates ------------------------------------------------

def teacher_probs(obs: np.ndarray) -> np.ndarray:
    """A fixed teacher that depends on the state: softmax of a few of its cells."""
    z = 0.3 * obs.reshape(len(obs), -1)[:, :N_ACTIONS].astype(np.float64)
    e = np.exp(z - z.max(1, keepdims=True))
    return (e / e.sum(1, keepdims=True)).astype(np.float32)


def make_trainer(k=2, horizon=4, k_min=None, n_envs=2, n_steps=12, t_max=200, **cfg):
    torch.manual_seed(0)
    config = PPOConfig(total_timesteps=n_envs * n_steps * 4, n_envs=n_envs, n_steps=n_steps, n_epochs=1,
                            batch_size=4096, env_workers=0, k_min=k_min, **cfg)
    units = [PolicyNet("cnn", SHAPE, N_ACTIONS) for _ in range(k)]
    router = RouterNet("cnn", SHAPE, k) if k > 1 else None
    return GraphPPO(router, units, lambda i: make_teacher_env(ENV, t_max), config, horizon, teacher_probs=teacher_probs)


def capture_losses(tr):
    """Record ``(loss, modules)`` wherever the trainer back-propagates (and still step)."""
    seen, step = [], tr._step

    def spy(loss, modules, optimizers):
        seen.append((loss.item(), modules))
        step(loss, modules, optimizers)

    tr._step = spy
    return seen


def expected_unit_loss(cfg, logits, values, actions, old_logp, adv, returns, teacher, ret_logit=None,
                       is_action=None, decided=None):
    """The unit's loss on one minibatch, from the formulas, in float64 (differentiable in the nets' outputs):
    ``-L^CLIP(normalised A) + vf * (V - R)^2 - ent * H + imitation * KL(pi_T || pi)``, with the return
    head's ``log beta`` / ``log(1 - beta)`` joined to the row's log-prob (``ret_logit`` given)."""
    logits, values = logits.double(), values.double()
    n = len(logits)
    actions = torch.as_tensor(np.asarray(actions), dtype=torch.long)
    old, adv, returns = (torch.as_tensor(np.asarray(x, np.float64)) for x in (old_logp, adv, returns))
    is_action = torch.ones(n, dtype=torch.bool) if is_action is None else torch.as_tensor(is_action)
    decided = torch.zeros(n, dtype=torch.bool) if decided is None else torch.as_tensor(decided)
    act, dec = is_action.double(), decided.double()
    logp_all = logits - logits.logsumexp(-1, keepdim=True)
    logp = act * logp_all.gather(1, actions[:, None]).squeeze(1)
    h = act * -(logp_all.exp() * logp_all).sum(-1)
    if ret_logit is not None:
        beta = torch.sigmoid(ret_logit.double())
        logp = logp + dec * torch.where(is_action, torch.log(1 - beta), torch.log(beta))
        h = h + dec * -(beta * torch.log(beta) + (1 - beta) * torch.log(1 - beta))
    a = (adv - adv.mean()) / (adv.std() + 1e-8)  # the unbiased std
    r = torch.exp(logp - old)
    eps = cfg.clip_range
    terms = {"policy_loss": -torch.min(r * a, r.clamp(1 - eps, 1 + eps) * a).mean(),
             "value_loss": ((values - returns) ** 2)[is_action].mean(), "entropy": h.mean()}
    p_t = torch.as_tensor(teacher, dtype=torch.float64)
    terms["imitation_kl"] = (p_t * (p_t.log() - logp_all)).sum(-1)[is_action].mean()
    terms["loss"] = (terms["policy_loss"] + cfg.vf_coef * terms["value_loss"] - cfg.ent_coef * terms["entropy"]
                     + cfg.imitation_coef * terms["imitation_kl"])
    return terms


def reference_gradients(terms, modules, max_grad_norm):
    """Back-propagate the formula's loss into copies of the modules, clipped as one (as ``_step`` does)."""
    terms["loss"].backward()
    params = [p for m in modules for p in m.parameters()]
    assert torch.nn.utils.clip_grad_norm_(params, max_grad_norm) > 2 * max_grad_norm  # the clip binds
    return [p.grad.clone() for p in params]


def assert_gradients(modules, expected):
    got = [p.grad for m in modules for p in m.parameters()]
    assert len(got) == len(expected)
    for g, e in zip(got, expected):
        np.testing.assert_allclose(g.numpy(), e.numpy(), rtol=1e-4, atol=1e-7)


# log-prob offsets subtracted from the stored log-probs, so that ratios exp(offset) fall inside and
# outside the clip band of either sign (0.61, 1.65, 1.11, 0.74): the surrogate's min and its clip range
# then show in the loss
OFFSETS = np.array([-0.5, 0.5, 0.1, -0.3, 0.05])


@pytest.mark.parametrize("k", [2, 1])  # a graph of two units, and the monolithic student (no router)
def test_unit_loss_is_the_sum_of_its_terms(k):
    """Each unit's loss on its one minibatch, term by term, and the gradient it leaves on the unit's
    parameters (clipped to ``max_grad_norm``, set small enough to bind)."""
    tr = make_trainer(k=k, imitation_coef=0.5, max_grad_norm=0.01)
    buf = tr.collect()
    adv, returns = (a.reshape(-1) for a in tr._unit_targets(buf))  # unit-local GAE, pinned in test_finetune_core
    buf["logp"] = (buf["logp"] - np.resize(OFFSETS, buf["logp"].shape)).astype(np.float32)
    obs, units = buf["obs"].reshape(-1, *SHAPE), buf["units"].reshape(-1)
    actions, old = buf["actions"].reshape(-1), buf["logp"].reshape(-1).astype(np.float64)
    expected, grads = [], []
    for unit, net in enumerate(tr.specialists):
        rows = np.flatnonzero(units == unit)
        assert len(rows) >= 4
        ref = copy.deepcopy(net)
        logits, values = ref.logits_and_value(torch.as_tensor(obs[rows]))
        expected.append(expected_unit_loss(tr.cfg, logits, values, actions[rows], old[rows], adv[rows],
                                           returns[rows], teacher_probs(obs[rows])))
        grads.append(reference_gradients(expected[-1], [ref], tr.cfg.max_grad_norm))
    seen = capture_losses(tr)
    stats = tr.update(buf)
    assert [m for _, m in seen[:k]] == [[net] for net in tr.specialists]
    for unit, terms in enumerate(expected):
        assert seen[unit][0] == pytest.approx(terms["loss"].item(), rel=1e-5, abs=1e-6)
        for name in ("policy_loss", "value_loss", "entropy", "imitation_kl"):
            assert stats[f"unit{unit}/{name}"] == pytest.approx(terms[name].item(), rel=1e-5, abs=1e-6), name
        assert_gradients([tr.specialists[unit]], grads[unit])
    assert len(seen) == k + (k > 1)  # one minibatch per unit, and one of the router


@pytest.mark.parametrize("termination", [{}, {"deliberation_cost": 0.3, "centre_return_gap": True},
                                         {"deliberation_cost": 0.3, "unit_bootstrap": "router"}])
def test_unit_loss_with_return_heads_is_the_sum_of_its_terms(termination):
    """Learned returns (k_min < k_max): a unit's minibatch holds its acting rows (log-prob of the action
    plus ``log(1 - beta)`` where its head decided to go on) and its return rows (``log beta``), whose
    advantage is the termination advantage ``V_router(s) - V_unit(s) - centre - xi``
    (:func:`test_termination_advantage_by_hand`; tests/ppo/test_termination.py): xi the
    ``deliberation_cost``, the centre the mean gap over the rollout's decision states (return rows and
    the states where a head went on) with ``centre_return_gap``, else 0. The gradient reaches the unit
    and its head, clipped as one module."""
    tr = make_trainer(k=2, horizon=4, k_min=2, imitation_coef=0.5, max_grad_norm=0.01, **termination)
    buf = tr.collect()
    assert len(buf["return_rows"]) >= 2 and buf["decided"].any()
    adv, returns = (a.reshape(-1) for a in tr._unit_targets(buf))
    buf["logp"] = (buf["logp"] - np.resize(OFFSETS, buf["logp"].shape)).astype(np.float32)
    for j, row in enumerate(buf["return_rows"]):
        row["logp"] -= float(OFFSETS[j % len(OFFSETS)])
    obs, units = buf["obs"].reshape(-1, *SHAPE), buf["units"].reshape(-1)
    actions, old, decided = buf["actions"].reshape(-1), buf["logp"].reshape(-1), buf["decided"].reshape(-1)
    with torch.no_grad():
        router_v = lambda o: tr.router.logits_and_value(torch.as_tensor(o))[1].double().numpy()  # noqa: E731
        gaps = np.concatenate([router_v(np.stack([r["obs"] for r in buf["return_rows"]]))
                               - np.array([r["value"] for r in buf["return_rows"]]),
                               router_v(obs[decided]) - buf["values"].reshape(-1)[decided]])
    centre = gaps.mean() if termination.get("centre_return_gap") else 0.0
    margin = centre + termination.get("deliberation_cost", 0.0)
    expected, grads = [], []
    for unit in range(2):
        rows = np.flatnonzero(units == unit)
        back = [r for r in buf["return_rows"] if r["unit"] == unit]
        r_obs = np.stack([r["obs"] for r in back]) if back else obs[:0]
        with torch.no_grad():
            v_router = tr.router.logits_and_value(torch.as_tensor(r_obs))[1].double().numpy() if back else np.zeros(0)
        all_obs = np.concatenate([obs[rows], r_obs])
        net, head = copy.deepcopy(tr.specialists[unit]), copy.deepcopy(tr.return_heads[unit])
        h = net.encoder(torch.as_tensor(all_obs))
        logits, values, ret = net.pi(h), net.v(h).squeeze(-1), head(h).squeeze(-1)
        n_act = len(rows)
        expected.append(expected_unit_loss(
            tr.cfg, logits, values, np.concatenate([actions[rows], np.zeros(len(back), np.int64)]),
            np.concatenate([old[rows], [r["logp"] for r in back]]).astype(np.float64),
            np.concatenate([adv[rows], v_router - np.array([r["value"] for r in back]) - margin]),
            np.concatenate([returns[rows], np.zeros(len(back))]), teacher_probs(all_obs), ret,
            is_action=np.arange(len(all_obs)) < n_act, decided=np.concatenate([decided[rows], np.ones(len(back), bool)])))
        grads.append(reference_gradients(expected[-1], [net, head], tr.cfg.max_grad_norm))
    seen = capture_losses(tr)
    stats = tr.update(buf)
    for unit, terms in enumerate(expected):
        assert seen[unit][1] == [tr.specialists[unit], tr.return_heads[unit]]
        assert seen[unit][0] == pytest.approx(terms["loss"].item(), rel=1e-5, abs=1e-6)
        for name in ("policy_loss", "value_loss", "entropy", "imitation_kl"):
            assert stats[f"unit{unit}/{name}"] == pytest.approx(terms[name].item(), rel=1e-5, abs=1e-6), name
        assert_gradients([tr.specialists[unit], tr.return_heads[unit]], grads[unit])


def test_termination_advantage_by_hand():
    """[OC] Theorem 2: the termination gradient is ``-E[d beta(s', w) / d theta * A_Omega(s', w)]`` with
    ``A_Omega(s, w) = Q_Omega(s, w) - V_Omega(s)``: terminate where the option is worth less than the
    policy over options. A unit's return row has advantage ``V_router(s) - V_unit(s)``: a return is
    reinforced where the router expects more from ``s`` than the unit does."""
    tr = make_trainer(k=2, horizon=4, k_min=2)
    with torch.no_grad():
        tr.router.v.weight.zero_()
        tr.router.v.bias.fill_(2.0)  # V_router = 2 everywhere
    obs = np.zeros((2, *SHAPE), np.uint8)
    rows = [{"unit": 0, "obs": obs[0], "logp": -0.5, "value": 0.5}, {"unit": 1, "obs": obs[1], "logp": -1.0, "value": 3.0}]
    out = tr._return_targets(rows)
    np.testing.assert_allclose(out["adv"], [2.0 - 0.5, 2.0 - 3.0], rtol=1e-6)
    assert out["unit"].tolist() == [0, 1] and out["logp"].tolist() == [-0.5, -1.0]


def recorded_terms(monkeypatch):
    """Wrap the trainer's ``ppo_terms`` / ``joint_ppo_terms``: each call's arguments and terms."""
    calls = []
    for name in ("ppo_terms", "joint_ppo_terms"):
        original = getattr(update_module, name)

        def spy(*args, _original=original, _name=name, **kwargs):
            out = _original(*args, **kwargs)
            calls.append((_name, args, out))
            return out

        monkeypatch.setattr(update_module, name, spy)
    return calls


@pytest.mark.parametrize("k_min", [None, 2])  # fixed commitment; learned returns (k_min < k_max = 4)
def test_stored_log_probs_equal_the_updates_before_any_step(monkeypatch, k_min):
    """The ratio ``pi / pi_old`` of the first minibatch of the first epoch is 1 on every row (approx KL
    0, nothing clipped, the surrogate ``-mean(A)``): collection stores the log-probs the update would
    compute, the return heads' ``log beta`` / ``log(1 - beta)`` included."""
    tr = make_trainer(k=2, horizon=4, k_min=k_min, imitation_coef=0.0)
    buf = tr.collect()
    if k_min is not None:
        assert buf["return_rows"] and buf["decided"].any() and not buf["decided"].all()
    calls = recorded_terms(monkeypatch)
    tr.update(buf)
    names = [name for name, _, _ in calls]
    assert names == (["joint_ppo_terms"] * 2 if k_min else ["ppo_terms"] * 2) + ["ppo_terms"]  # units, router
    for name, args, out in calls:
        if name == "ppo_terms":
            logits, _, actions, old, adv = args[:5]
            logp = torch.log_softmax(logits, -1).gather(1, actions[:, None]).squeeze(1)
        else:
            logits, _, ret, actions, is_action, decided, old, adv = args[:8]
            logp = (is_action * torch.log_softmax(logits, -1).gather(1, actions[:, None]).squeeze(1)
                    + decided * torch.where(is_action, torch.nn.functional.logsigmoid(-ret),
                                            torch.nn.functional.logsigmoid(ret)))
        np.testing.assert_allclose(logp.detach().numpy(), old.numpy(), atol=2e-5)
        assert out.approx_kl == pytest.approx(0.0, abs=1e-9) and out.clip_fraction == 0.0
        assert out.policy_loss == pytest.approx(-adv.mean().item(), abs=1e-5)


def test_router_loss_and_its_gradient_are_the_sum_of_its_terms():
    """The router's loss on one minibatch of calls: ``-L^CLIP(normalised A) + vf (V - R)^2 - ent H[pi] +
    balance_coef * K sum_i f_i P_i + router_loss(P, choices)`` ([Switch] eq. (4) for the balance; the hook
    here a stand-in for route 2's penalty, ``2 mean(P_0^2)``), with stored log-probs moved off the router's
    so that the clip shows. The gradient left on the router's parameters is that of this sum, clipped to
    ``max_grad_norm`` (set small enough to bind): every term is back-propagated, none detached."""
    from synth.ppo.update import _Stats

    tr = make_trainer(k=2, horizon=2, balance_coef=0.3, imitation_coef=0.0, max_grad_norm=0.01)  # a clip that binds
    tr.router_loss = lambda probs, choices: 2.0 * (probs[:, 0] ** 2).mean()
    buf = tr.collect()
    route = tr._router_targets(buf["calls"])
    assert len(route["choices"]) >= 6 and len(set(route["choices"].tolist())) == 2
    route["logp"] = (route["logp"] - np.resize(OFFSETS, len(route["logp"]))).astype(np.float32)
    cfg, k = tr.cfg, tr.k
    reference = copy.deepcopy(tr.router)  # float32, as the trainer's (the encoder casts to float)
    logits, values = reference.logits_and_value(torch.as_tensor(route["obs"]))
    lp = torch.log_softmax(logits, -1)
    choices = torch.as_tensor(route["choices"])
    a = torch.as_tensor(route["adv"])
    a = (a - a.mean()) / (a.std() + 1e-8)
    r = torch.exp(lp.gather(1, choices[:, None]).squeeze(1) - torch.as_tensor(route["logp"]))
    eps = cfg.clip_range
    p = lp.exp()
    f = torch.bincount(choices, minlength=k).float() / len(choices)
    terms = {"policy_loss": -torch.min(r * a, r.clamp(1 - eps, 1 + eps) * a).mean(),
             "value_loss": ((values - torch.as_tensor(route["returns"])) ** 2).mean(),
             "entropy": -(p * lp).sum(-1).mean(), "balance": k * (f * p.mean(0)).sum(),
             "router_extra_loss": 2.0 * (p[:, 0] ** 2).mean()}
    loss = (terms["policy_loss"] + cfg.vf_coef * terms["value_loss"] - cfg.ent_coef * terms["entropy"]
            + cfg.balance_coef * terms["balance"] + terms["router_extra_loss"])
    loss.backward()
    assert torch.nn.utils.clip_grad_norm_(reference.parameters(), cfg.max_grad_norm) > 2 * cfg.max_grad_norm
    seen = capture_losses(tr)
    stats = _Stats()
    tr._router_epoch(route, stats)
    assert len(seen) == 1 and seen[0][1] == [tr.router]
    assert seen[0][0] == pytest.approx(loss.item(), rel=1e-5)
    for name, value in terms.items():
        got = stats.mean(name if name in ("balance", "router_extra_loss") else f"router/{name}")
        assert got == pytest.approx(value.item(), rel=1e-5, abs=1e-6), name
    for mine, ref in zip(tr.router.parameters(), reference.parameters()):
        np.testing.assert_allclose(mine.grad.numpy(), ref.grad.numpy(), rtol=1e-4, atol=1e-6)
