"""``unit_update: stacked``: every unit's minibatch in one grouped forward and backward, against the loop."""

import numpy as np
import pytest
import torch
from torch.optim.adam import adam

from synth.nets.policy import PolicyNet, RouterNet, stackable_router, stacked_own_rows, stacked_own_rows_and_router
from synth.ppo.core import ppo_terms, normalise, stacked_ppo_terms

from tests.ppo.test_trainer import trainer


def test_stacked_terms_equal_ppo_terms_on_each_modules_own_rows():
    """Two modules, 5 and 2 real rows of 5 (module 1's last 3 are padding, filled with junk): each
    module's loss and diagnostics equal ppo_terms on its rows alone (advantages normalised over them),
    and the summed loss back-propagates each module's own gradient."""
    g = torch.Generator().manual_seed(0)
    logits = torch.randn(2, 5, 4, generator=g, requires_grad=True)
    values = torch.randn(2, 5, generator=g, requires_grad=True)
    actions, old = torch.randint(0, 4, (2, 5), generator=g), -torch.rand(2, 5, generator=g)
    adv, ret = torch.randn(2, 5, generator=g), torch.randn(2, 5, generator=g)
    rows = torch.tensor([5, 2])
    t = stacked_ppo_terms(logits, values, actions, old, adv, ret, rows, 0.2, 0.5, 0.01)
    t.loss.backward()
    for k, n in enumerate(rows.tolist()):
        lk, vk = logits.detach()[k, :n].clone().requires_grad_(), values.detach()[k, :n].clone().requires_grad_()
        ref = ppo_terms(lk, vk, actions[k, :n], old[k, :n], normalise(adv[k, :n]), ret[k, :n], 0.2, 0.5, 0.01)
        ref.loss.backward()
        assert t.losses[k] == pytest.approx(ref.loss.item(), abs=1e-6)
        for name in ("policy_loss", "value_loss", "entropy", "approx_kl", "clip_fraction"):
            assert getattr(t, name)[k] == pytest.approx(getattr(ref, name), abs=1e-6), name
        assert torch.allclose(logits.grad[k, :n], lk.grad, atol=1e-6) and torch.allclose(values.grad[k, :n], vk.grad, atol=1e-6)
        assert not logits.grad[k, n:].any() and not values.grad[k, n:].any()  # padding gets no gradient


def test_stacked_own_rows_equal_each_nets_own_forward():
    torch.manual_seed(0)
    nets = [PolicyNet("cnn", (7, 7, 3), 7) for _ in range(3)]
    obs = torch.randint(0, 11, (3, 4, 7, 7, 3), dtype=torch.uint8)
    logits, values = stacked_own_rows(nets, obs)
    for k, net in enumerate(nets):
        ref_logits, ref_values = net.logits_and_value(obs[k])
        assert torch.allclose(logits[k], ref_logits, atol=1e-5) and torch.allclose(values[k], ref_values, atol=1e-5)


def test_the_router_stacks_as_one_more_block_of_the_units_forward():
    torch.manual_seed(0)
    nets, router = [PolicyNet("cnn", (7, 7, 3), 7) for _ in range(2)], RouterNet("cnn", (7, 7, 3), 2)
    assert stackable_router(router, nets)
    obs = torch.randint(0, 11, (3, 4, 7, 7, 3), dtype=torch.uint8)
    (logits, values), (r_logits, r_values) = stacked_own_rows_and_router(nets, router, obs)
    for k, net in enumerate(nets):
        ref_logits, ref_values = net.logits_and_value(obs[k])
        assert torch.allclose(logits[k], ref_logits, atol=1e-5) and torch.allclose(values[k], ref_values, atol=1e-5)
    ref_logits, ref_values = router.logits_and_value(obs[2])
    assert torch.allclose(r_logits, ref_logits, atol=1e-5) and torch.allclose(r_values, ref_values, atol=1e-5)
    assert not stackable_router(RouterNet("cnn", (7, 7, 3), 2, shared_encoder=True), nets)  # a frozen encoder
    assert not stackable_router(RouterNet("mlp", (7, 7, 3), 2), nets)
    assert not stackable_router(PolicyNet("cnn", (7, 7, 3), 2), nets)


@pytest.mark.parametrize("horizon, batch_size", [(4, 32), (1, 4)])
def test_a_stacked_update_moves_every_unit_as_the_loop_does(monkeypatch, horizon, batch_size):
    """Two trainers of one seed collect the same rollout; one update each, the loop and the stacked
    path: every unit's parameters, the router's and the update's statistics agree to float rounding.
    After the first minibatch (which makes Adam's state) the units and the router step in one fused
    call. At H=1 with minibatches of 4 the router has more minibatches than any unit (its last ones
    run alone)."""
    import synth.ppo.update as update

    calls = []
    monkeypatch.setattr(update, "adam", lambda params, *a, **kw: calls.append(len(params)) or adam(params, *a, **kw))
    loop = trainer(k=3, horizon=horizon, batch_size=batch_size)
    stacked = trainer(k=3, horizon=horizon, batch_size=batch_size, unit_update="stacked")
    assert stacked.stacked_units and stacked.stacked_router and not loop.stacked_units
    buf_a, buf_b = loop.collect(), stacked.collect()
    assert np.array_equal(buf_a["actions"], buf_b["actions"]) and np.array_equal(buf_a["units"], buf_b["units"])
    if horizon == 1:
        assert len(buf_b["calls"]) > batch_size + max(np.bincount(buf_b["units"].ravel()))  # router-only minibatches
    before = [[p.detach().clone() for p in m.parameters()] for m in (stacked.specialists[0], stacked.router)]
    stats_a, stats_b = loop.update(buf_a), stacked.update(buf_b)
    for m, ps in zip((stacked.specialists[0], stacked.router), before):
        moved = max((p - q).abs().max().item() for p, q in zip(m.parameters(), ps))
        assert moved > 1e-4  # the update did something to compare
    for net_a, net_b in zip(loop.modules, stacked.modules):
        for p, q in zip(net_a.parameters(), net_b.parameters()):
            assert torch.allclose(p, q, atol=1e-6), (p - q).abs().max()
    assert stats_a.keys() == stats_b.keys()
    for name, value in stats_a.items():
        assert stats_b[name] == pytest.approx(value, rel=1e-4, abs=1e-6, nan_ok=True), name
    assert calls and max(calls) == sum(len(list(m.parameters())) for m in stacked.modules)
    loop.close()
    stacked.close()
