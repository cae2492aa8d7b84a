"""Route 2's maths on hand-made inputs: usage penalty, switching penalty, mixtures, counters."""

import numpy as np
import pytest
import torch
from torch import nn

from synth.nets.policy import PolicyNet, RouterNet
from synth.ppo.pools import ForwardCounter, MixturePolicy, encoders, mixture_log_probs, param_count, top_k_weights
from synth.routing.core import switch_penalties, usage_penalty


@pytest.mark.parametrize("usage", [[0.1, 0.4, 0.25, 0.25], [0.2] * 5, [0.1] * 4 + [0.3, 0.3], [0.4, 0.4, 0.2]])
def test_usage_penalty_is_zero_inside_the_band(usage):
    assert usage_penalty(torch.tensor(usage)).item() == 0.0


def test_usage_penalty_weights_outside_the_band():
    # one unit 0.02 under the minimum: 5.0 (coef) * 5.0 (underuse weight) * 0.02
    under = usage_penalty(torch.tensor([0.08, 0.32, 0.3, 0.3]))
    assert under.item() == pytest.approx(5.0 * 5.0 * 0.02)
    # one unit 0.05 over the maximum: 5.0 * 10.0 * 0.05
    over = usage_penalty(torch.tensor([0.45, 0.2, 0.2, 0.15]))
    assert over.item() == pytest.approx(5.0 * 10.0 * 0.05)
    # full collapse on K=6: five units 0.1 under, one 0.6 over
    collapsed = usage_penalty(torch.tensor([1.0, 0, 0, 0, 0, 0]))
    assert collapsed.item() == pytest.approx(5.0 * (5 * 5.0 * 0.1 + 10.0 * 0.6))
    assert usage_penalty(torch.tensor([1.0, 0, 0]), coef=0.0).item() == 0.0


def test_usage_penalty_gradient_pushes_towards_the_band():
    usage = torch.tensor([0.64, 0.12, 0.12, 0.12], requires_grad=True)
    usage_penalty(usage).backward()
    assert usage.grad.tolist() == pytest.approx([50.0, 0.0, 0.0, 0.0])  # 5 * 10 on the overused unit only


def test_switch_penalty_only_at_changed_delegations():
    choices = np.array([2, 2, 3, 3, 1, 1])
    previous = np.array([-1, 2, 2, 3, -1, 1])  # a new episode starts at the fifth call
    assert switch_penalties(choices, previous, 0.5).tolist() == [0, 0, 0.5, 0, 0, 0]


def _pool(k=4, obs_shape=(7, 7, 3), n_actions=5):
    torch.manual_seed(0)
    return RouterNet("cnn", obs_shape, k), [PolicyNet("cnn", obs_shape, n_actions) for _ in range(k)]


def test_mixture_probabilities_sum_to_one_and_match_the_weighted_sum():
    router, units = _pool()
    obs = torch.randint(0, 6, (9, 7, 7, 3), dtype=torch.uint8)
    for top_k in (None, 2, 1):
        logp = MixturePolicy(router, units, top_k).logits_and_value(obs)[0]
        assert torch.allclose(logp.exp().sum(-1), torch.ones(9), atol=1e-5)
    with torch.no_grad():
        w = torch.softmax(router(obs), -1)
        probs = torch.stack([torch.softmax(u(obs), -1) for u in units], 1)
        expected = (w[..., None] * probs).sum(1)
        assert torch.allclose(MixturePolicy(router, units).logits_and_value(obs)[0].exp(), expected, atol=1e-5)


def test_top_k_mixes_the_k_best_units_with_renormalised_weights():
    router, units = _pool()
    obs = torch.randint(0, 6, (5, 7, 7, 3), dtype=torch.uint8)
    with torch.no_grad():
        scores = router(obs)
        best = scores.topk(2, -1).indices
        w = torch.softmax(scores.gather(1, best), -1)
        probs = torch.stack([torch.softmax(u(obs), -1) for u in units], 1)
        expected = (w[..., None] * probs[torch.arange(5)[:, None], best]).sum(1)
        got = MixturePolicy(router, units, top_k=2).logits_and_value(obs)[0].exp()
    assert torch.allclose(got, expected, atol=1e-5)
    idx, log_w = top_k_weights(torch.tensor([[3.0, 1.0, 2.0, 0.0]]), 3)
    assert idx.tolist() == [[0, 2, 1]] and log_w.exp().sum().item() == pytest.approx(1.0)


def test_mixture_log_probs_by_hand():
    logits = torch.log(torch.tensor([[[0.9, 0.1], [0.2, 0.8]]]))
    got = mixture_log_probs(torch.log(torch.tensor([[0.25, 0.75]])), logits).exp()
    assert got[0].tolist() == pytest.approx([0.25 * 0.9 + 0.75 * 0.2, 0.25 * 0.1 + 0.75 * 0.8])


@pytest.mark.parametrize("top_k, expert_rows", [(None, 6 * 10), (2, 2 * 10), (1, 10)])
def test_counted_forwards_top_k_evaluates_exactly_k_units(top_k, expert_rows):
    router, units = _pool(k=6)
    net = MixturePolicy(router, units, top_k)
    obs = torch.randint(0, 6, (10, 7, 7, 3), dtype=torch.uint8)
    with ForwardCounter({"expert": encoders(units), "router": encoders([router])}) as fc:
        net.logits_and_value(obs)
    assert fc.rows == {"expert": expert_rows, "router": 10}
    assert fc.per_step(10) == {"expert": expert_rows / 10, "router": 1.0}


def test_forward_counter_pauses_and_detaches():
    net = nn.Linear(2, 2)
    fc = ForwardCounter({"n": net})
    net(torch.zeros(4, 2))
    fc.active = False
    net(torch.zeros(3, 2))
    fc.close()
    net(torch.zeros(5, 2))
    assert fc.rows["n"] == 4


def test_mixture_trains_router_and_units_end_to_end():
    router, units = _pool(k=3)
    net = MixturePolicy(router, units, top_k=2)
    obs = torch.randint(0, 6, (4, 7, 7, 3), dtype=torch.uint8)
    logp, value = net.logits_and_value(obs)
    (logp[:, 0].sum() + value.sum()).backward()
    assert router.head[-1].weight.grad.abs().sum() > 0
    assert sum(u.pi.weight.grad is not None and u.pi.weight.grad.abs().sum() > 0 for u in units) >= 2


def test_param_count_counts_shared_parameters_once():
    a = nn.Linear(3, 2)
    assert param_count([a, a]) == 8
    with pytest.raises(ValueError, match="top_k: expected 1..3"):
        MixturePolicy(*_pool(k=3), top_k=4)
