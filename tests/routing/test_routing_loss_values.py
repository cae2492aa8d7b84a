"""Route 2's losses pinned by value on hand-made batches, and their wiring into the router's loss
(issue #25).

The chapter, Section 5.7 ("Training objectives and anti-collapse"): "This chapter uses a
usage-threshold penalty on the router's action distribution (minimum usage 0.10, maximum usage 0.40;
underuse weight 5.0, overuse weight 10.0, coefficient 5.0) plus an optional switching penalty at
delegation boundaries (ablated). The soft MoE comparator replaces discrete delegation with per-step
mixture weights ``w(s) = softmax(g_theta(s))``, sampling from ``pi_mix(a|s) = sum_i w_i(s)
pi_phi_i(a|s)``; a compute-matched soft-top-k variant (with k = 2) isolates the effect of softness
from compute cost." And: "The router is trained with PPO on macro-transitions".
"""

import dataclasses

import numpy as np
import pytest
import torch
from torch import nn

from synth.nets.policy import PolicyNet, RouterNet
from synth.ppo.config import PPOConfig
from synth.ppo.trainer import Call, GraphPPO
from synth.ppo.update import _Stats
from synth.routing.config import RouteConfig
from synth.ppo.pools import MixturePolicy
from synth.routing.core import fit_router, usage_penalty
from synth.ppo.pools import RoutedPolicy
from synth.envs.makers import make_task_env
from synth.routing.stage import _agent, apply_switch_penalty

ENV, SHAPE, N_ACTIONS = "MiniGrid-KeyCorridorS3R1-v0", (7, 7, 3), 7


def log_softmax(z):
    z = np.asarray(z, np.float64)
    return z - np.log(np.exp(z - z.max(-1, keepdims=True)).sum(-1, keepdims=True)) - z.max(-1, keepdims=True)


# -- the pure functions, by hand ------------------------------------------------------------------

def test_usage_penalty_by_hand_both_sides_of_the_band():
    """``coef * sum_i (w_under * max(0, 0.10 - u_i) + w_over * max(0, u_i - 0.40))`` with the chapter's
    0.10 / 0.40 / 5.0 / 10.0 / 5.0: unit 0 is 0.05 under, unit 1 0.10 over."""
    value = usage_penalty(torch.tensor([0.05, 0.5, 0.25, 0.2])).item()
    assert value == pytest.approx(5.0 * (5.0 * 0.05 + 10.0 * 0.10))  # 6.25
    custom = usage_penalty(torch.tensor([0.0, 1.0]), min_usage=0.2, max_usage=0.6, underuse_weight=2.0,
                           overuse_weight=3.0, coef=0.5)
    assert custom.item() == pytest.approx(0.5 * (2.0 * 0.2 + 3.0 * 0.4))  # 0.8


def test_switch_penalty_is_subtracted_from_switching_calls_across_rollouts():
    """A call that delegates to another unit than the call before it in the same episode pays
    ``switch_penalty`` out of its reward; the previous choice carries across rollouts and is forgotten at
    an episode's end."""
    calls = [Call(0, None, 1, reward=1.0), Call(1, None, 0, reward=0.0), Call(0, None, 1, reward=0.5),
             Call(0, None, 2, reward=0.0, episode_end=True), Call(1, None, 1, reward=2.0)]
    last: dict[int, int] = {}
    apply_switch_penalty(calls, last, 0.25)
    # env 0: 1 (first), 1 (same), 2 (switch); env 1: 0 (first), 1 (switch)
    assert [c.reward for c in calls] == [1.0, 0.0, 0.5, -0.25, 1.75]
    assert last == {0: -1, 1: 1}
    nxt = [Call(0, None, 0, reward=0.0), Call(1, None, 1, reward=0.0), Call(1, None, 0, reward=1.0)]
    apply_switch_penalty(nxt, last, 0.25)  # the next rollout: env 0 starts an episode, env 1 goes on
    assert [c.reward for c in nxt] == [0.0, 0.0, 0.75]


class Fixed(nn.Module):
    """A unit (or router) with fixed outputs per row: ``logits_and_value`` and ``forward``."""

    def __init__(self, logits, values=None):
        super().__init__()
        self.logits = torch.tensor(np.array(logits), dtype=torch.float32)
        self.values = None if values is None else torch.tensor(np.array(values), dtype=torch.float32)
        self.w = nn.Parameter(torch.zeros(()))

    def forward(self, obs):
        return self.logits[obs.long()] + 0 * self.w

    def logits_and_value(self, obs):
        return self.forward(obs), self.values[obs.long()] + 0 * self.w


@pytest.mark.parametrize("top_k", [None, 2, 1])
def test_mixture_log_probs_and_value_by_hand(top_k):
    """``pi_mix(a|s) = sum_i w_i(s) pi_i(a|s)``, ``V = sum_i w_i V_i``; ``w = softmax(g(s))`` over all K
    (soft MoE) or over the k highest-scored units, renormalised (soft top-k)."""
    g = [[np.log(0.5), np.log(0.3), np.log(0.2)]]  # one state: w = [0.5, 0.3, 0.2]
    pis = [[0.7, 0.2, 0.1], [0.1, 0.8, 0.1], [1 / 3, 1 / 3, 1 / 3]]
    values = [1.0, -2.0, 4.0]
    units = [Fixed([np.log(p)], [v]) for p, v in zip(pis, values)]
    mix = MixturePolicy(Fixed(g), units, top_k)
    with torch.no_grad():
        logp, v = mix.logits_and_value(torch.zeros(1))
    w = {None: [0.5, 0.3, 0.2], 2: [0.5 / 0.8, 0.3 / 0.8, 0.0], 1: [1.0, 0.0, 0.0]}[top_k]
    expected = sum(wi * np.array(p) for wi, p in zip(w, pis))
    # soft MoE by hand: [0.35 + 0.03 + 0.0667, 0.1 + 0.24 + 0.0667, 0.05 + 0.03 + 0.0667]
    np.testing.assert_allclose(logp.exp()[0].numpy(), expected, rtol=1e-5)
    assert v.item() == pytest.approx(sum(wi * vi for wi, vi in zip(w, values)), rel=1e-5)


# -- the wiring: the router's loss on one minibatch -------------------------------------------------

def route_trainer(k=2, **cfg):
    """Route 2's hard-routing trainer as the `route` stage builds it (:func:`synth.routing.stage._agent`)."""
    cfg = RouteConfig(**{"k": k, "horizon": 2, "n_envs": 2, "n_steps": 12, "n_epochs": 1, "batch_size": 4096,
                         "total_timesteps": 96, "t_max": 200, "env_id": ENV, **cfg})
    torch.manual_seed(0)
    router, units = RouterNet("cnn", SHAPE, k), [PolicyNet("cnn", SHAPE, N_ACTIONS) for _ in range(k)]
    meta = {"env_id": ENV, "t_max": cfg.t_max}
    return _agent(cfg, RoutedPolicy(router, units, cfg.method, cfg.horizon, None, meta), meta).trainer, cfg


def test_route_two_attaches_the_usage_penalty_to_the_router_loss():
    """The hook route 2 gives the trainer is the usage penalty of the router's mean probabilities over
    the minibatch (the "usage" of its action distribution), with the config's band, weights and coefficient."""
    tr, cfg = route_trainer(k=4, min_usage=0.1, max_usage=0.4, underuse_weight=5.0, overuse_weight=10.0,
                            usage_coef=2.0)
    assert tr.router_loss is not None and tr.cfg.balance_coef == 0.0  # the usage penalty replaces balancing
    probs = torch.tensor([[0.1, 0.9, 0.0, 0.0], [0.0, 0.5, 0.3, 0.2]])  # usage [0.05, 0.7, 0.15, 0.1]
    value = tr.router_loss(probs, torch.tensor([1, 1])).item()
    assert value == pytest.approx(2.0 * (5.0 * 0.05 + 10.0 * 0.3))  # 6.5
    off, _ = route_trainer(k=4, usage_coef=0.0)
    assert off.router_loss is None
    soft, _ = route_trainer(k=4, method="soft")
    assert soft.router is None and soft.router_loss is None and soft.k == 1


def test_route_two_trains_with_the_chapters_ppo_hyperparameters_of_its_config():
    """Section 5.7's "Training Methodology": Adam 3e-4, gradient clipping 0.5, gamma 0.99, GAE 0.95, clip range
    0.2, value coefficient 0.5, entropy coefficient 0.01, 4 epochs, minibatch 32: the route config's values
    (here all moved off the defaults) reach the trainer that computes the losses."""
    values = dict(learning_rate=1e-4, max_grad_norm=0.3, gamma=0.9, gae_lambda=0.8, clip_range=0.15, vf_coef=0.4,
                  ent_coef=0.02, n_epochs=3, batch_size=16)
    tr, _ = route_trainer(k=2, **values)
    assert {name: getattr(tr.cfg, name) for name in values} == values
    assert (tr.cfg.imitation_coef, tr.cfg.balance_coef, tr.horizon) == (0.0, 0.0, 2)
    assert RouteConfig().ppo_config().clip_range == 0.2 and RouteConfig().ppo_config().batch_size == 32


def router_terms(tr, route, penalty):
    """The router's minibatch loss from the formulas, in float64: ``-L^CLIP(normalised A) + vf (V - R)^2
    - ent H[pi] + balance_coef * K sum_i f_i P_i + penalty(P)``."""
    cfg = tr.cfg
    with torch.no_grad():
        logits, values = tr.router.logits_and_value(torch.as_tensor(route["obs"]))
    lp = log_softmax(logits.double().numpy())
    choices = route["choices"]
    a = route["adv"].astype(np.float64)
    a = (a - a.mean()) / (a.std(ddof=1) + 1e-8)
    r = np.exp(lp[np.arange(len(lp)), choices] - route["logp"])
    eps = cfg.clip_range
    probs = np.exp(lp)
    f = np.bincount(choices, minlength=tr.k) / len(choices)
    terms = {"policy_loss": -np.mean(np.minimum(r * a, np.clip(r, 1 - eps, 1 + eps) * a)),
             "value_loss": np.mean((values.double().numpy() - route["returns"]) ** 2),
             "entropy": np.mean(-(probs * lp).sum(-1)), "balance": tr.k * (f * probs.mean(0)).sum(),
             "penalty": penalty(probs.mean(0))}
    terms["loss"] = (terms["policy_loss"] + cfg.vf_coef * terms["value_loss"] - cfg.ent_coef * terms["entropy"]
                     + cfg.balance_coef * terms["balance"] + terms["penalty"])
    return terms


def test_router_loss_is_the_sum_of_its_terms():
    """policy + vf * value - ent * entropy + balance_coef * balance + usage penalty, term by term, on one
    minibatch of calls whose stored log-probs are moved off the router's (ratios inside and outside the
    clip band, so the surrogate's min and clip range show). K = 2 puts the initial router's usage (~0.5)
    above the band's 0.40: the penalty is ~10."""
    tr, cfg = route_trainer(k=2)
    tr.cfg = dataclasses.replace(tr.cfg, balance_coef=0.3)  # both terms on at once
    buf = tr.collect()
    route = tr._router_targets(buf["calls"])
    assert len(route["choices"]) >= 6 and len(set(route["choices"].tolist())) == 2
    route["logp"] = (route["logp"] - np.resize([-0.5, 0.5, 0.1, -0.3, 0.05], len(route["logp"]))).astype(np.float32)

    def penalty(u):  # the chapter's usage-threshold penalty at its defaults, by hand
        return cfg.usage_coef * (cfg.underuse_weight * np.maximum(0, cfg.min_usage - u)
                                 + cfg.overuse_weight * np.maximum(0, u - cfg.max_usage)).sum()

    expected = router_terms(tr, route, penalty)
    assert expected["penalty"] > 5
    seen, step = [], tr._step
    tr._step = lambda loss, modules, opts: (seen.append((loss.item(), modules)), step(loss, modules, opts))
    stats = _Stats()
    tr._router_epoch(route, stats)
    assert len(seen) == 1 and seen[0][1] == [tr.router]
    assert seen[0][0] == pytest.approx(expected["loss"], rel=1e-5)
    assert stats.mean("router/policy_loss") == pytest.approx(expected["policy_loss"], rel=1e-5, abs=1e-6)
    assert stats.mean("router/value_loss") == pytest.approx(expected["value_loss"], rel=1e-5)
    assert stats.mean("router/entropy") == pytest.approx(expected["entropy"], rel=1e-5)
    assert stats.mean("balance") == pytest.approx(expected["balance"], rel=1e-5)
    assert stats.mean("router_extra_loss") == pytest.approx(expected["penalty"], rel=1e-5)


@pytest.mark.parametrize("top_k", [None, 2])
def test_soft_moe_loss_is_ppo_on_the_mixture(top_k):
    """Soft MoE and soft top-k train router and units end to end as one PPO policy ``pi_mix``: the loss
    back-propagated on one minibatch is PPO's on ``log pi_mix = log sum_i w_i pi_i`` and ``V = sum_i w_i V_i``,
    worked out here from the router's weights and each unit's own outputs."""
    torch.manual_seed(0)
    k = 3
    router, units = RouterNet("cnn", SHAPE, k), [PolicyNet("cnn", SHAPE, N_ACTIONS) for _ in range(k)]
    mixture = MixturePolicy(router, units, top_k)
    config = PPOConfig(total_timesteps=96, n_envs=2, n_steps=12, n_epochs=1, batch_size=4096, env_workers=0,
                            imitation_coef=0.0)
    tr = GraphPPO(None, [mixture], lambda i: make_task_env(ENV, 200), config, 2)
    buf = tr.collect()
    adv, returns = (a.reshape(-1) for a in tr._unit_targets(buf))
    buf["logp"] = (buf["logp"] - np.resize([-0.5, 0.5, 0.1, -0.3, 0.05], buf["logp"].shape)).astype(np.float32)
    obs, actions, old = buf["obs"].reshape(-1, *SHAPE), buf["actions"].reshape(-1), buf["logp"].reshape(-1)
    with torch.no_grad():
        x = torch.as_tensor(obs)
        g = router(x).double().numpy()
        outs = [u.logits_and_value(x) for u in units]
    unit_lp = np.stack([log_softmax(o[0].double().numpy()) for o in outs], 1)  # (N, K, A)
    unit_v = np.stack([o[1].double().numpy() for o in outs], 1)
    if top_k is None:
        w = np.exp(log_softmax(g))
    else:  # the k best units of each row, weights renormalised over them
        w = np.zeros_like(g)
        best = np.argsort(-g, 1)[:, :top_k]
        rows = np.arange(len(g))[:, None]
        w[rows, best] = np.exp(log_softmax(g[rows, best]))
    p_mix = (w[..., None] * np.exp(unit_lp)).sum(1)
    lp = np.log(p_mix)
    v = (w * unit_v).sum(1)
    a = (adv - adv.mean()) / (adv.std(ddof=1) + 1e-8)
    r = np.exp(lp[np.arange(len(lp)), actions] - old)
    eps = config.clip_range
    policy = -np.mean(np.minimum(r * a, np.clip(r, 1 - eps, 1 + eps) * a))
    value = np.mean((v - returns) ** 2)
    entropy = np.mean(-(p_mix * lp).sum(-1))
    seen, step = [], tr._step
    tr._step = lambda loss, modules, opts: (seen.append((loss.item(), modules)), step(loss, modules, opts))
    stats = tr.update(buf)
    assert len(seen) == 1 and seen[0][1] == [mixture]
    assert seen[0][0] == pytest.approx(policy + config.vf_coef * value - config.ent_coef * entropy, rel=1e-5)
    assert stats["unit0/policy_loss"] == pytest.approx(policy, rel=1e-5, abs=1e-6)
    assert stats["unit0/value_loss"] == pytest.approx(value, rel=1e-5)
    assert stats["unit0/entropy"] == pytest.approx(entropy, rel=1e-5)


def test_route_two_trains_the_router_on_call_rewards_less_the_switching_penalty(tmp_path):
    """The `route` stage's loop with ``switch_penalty`` set: the calls each update trains on carry the
    reward they collected minus the penalty wherever the router switched unit from its previous call in
    the same episode (the previous call possibly in the rollout before)."""
    from synth.routing.stage import _RouteCallback

    cfg = RouteConfig(**{"k": 3, "horizon": 2, "n_envs": 2, "n_steps": 12, "n_epochs": 1, "batch_size": 4096,
                         "total_timesteps": 48, "t_max": 200, "env_id": ENV, "switch_penalty": 0.25,
                         "eval_episodes": 0, "checkpoint_every": 5})
    torch.manual_seed(0)
    router, units = RouterNet("cnn", SHAPE, 3), [PolicyNet("cnn", SHAPE, N_ACTIONS) for _ in range(3)]
    meta = {"env_id": ENV, "t_max": cfg.t_max}
    agent = _agent(cfg, RoutedPolicy(router, units, cfg.method, cfg.horizon, None, meta), meta)
    tr = agent.trainer
    collected, trained = [], []
    collect, update = tr.collect, tr.update

    def spy_collect():
        buf = collect()
        collected.append([(c.env, c.choice, c.episode_end, c.reward) for c in buf["calls"]])
        return buf

    def spy_update(buf):
        trained.append([c.reward for c in buf["calls"]])
        return update(buf)

    tr.collect, tr.update = spy_collect, spy_update
    agent.learn(cfg.total_timesteps, _RouteCallback(cfg, {"last": {}, "wall_s": 0.0}))
    assert len(trained) == 2
    previous, switches = {}, 0
    for calls, rewards in zip(collected, trained):
        expected = []
        for env, choice, episode_end, reward in calls:
            switched = previous.get(env, -1) >= 0 and previous[env] != choice
            switches += switched
            expected.append(reward - 0.25 * switched)
            previous[env] = -1 if episode_end else choice
        assert rewards == pytest.approx(expected)
    assert switches >= 3


def test_route_distill_fits_the_router_by_cross_entropy_to_its_targets(monkeypatch):
    """`route_distill` fits the hard router to the soft MoE's dominant units by cross-entropy ``-mean_i log
    softmax(z_i)[y_i]``, whose gradient in the logits is ``softmax(z) - onehot(y)`` per row. With plain SGD
    in place of Adam, one step on one minibatch moves a bias-only router's logits by ``-lr`` times the
    mean of it: from uniform logits and targets [0, 0, 1, 2], by ``-(1/3 - [1/2, 1/4, 1/4])``."""

    class BiasRouter(nn.Module):
        def __init__(self):
            super().__init__()
            self.bias = nn.Parameter(torch.zeros(3))

        def forward(self, obs):
            return self.bias.expand(len(obs), 3)

    monkeypatch.setattr(torch.optim, "Adam", lambda params, lr, eps, fused: torch.optim.SGD(params, lr=lr))
    router = BiasRouter()
    accuracy = fit_router(router, torch.zeros(4, 1), torch.tensor([0, 0, 1, 2]), epochs=1, batch_size=4,
                          learning_rate=1.0, seed=0)
    np.testing.assert_allclose(router.bias.detach().numpy(), [1 / 6, -1 / 12, -1 / 12], atol=1e-6)
    assert accuracy == 0.5  # unit 0 everywhere now, the target of two rows in four
