"""Learned termination (issue #29): the deliberation cost, the centred gap and the router bootstrap of
a unit's critic, each worked out by hand from its formula; the rollout diagnostics of learned returns.

References:

* [OC] Bacon et al. 2017, "The Option-Critic Architecture": Theorem 2 (termination gradient with
  ``A_Omega(s, w) = Q_Omega(s, w) - V_Omega(s)``), and ``U(w, s') = (1 - beta) Q_Omega(s', w) +
  beta V_Omega(s')``, the value upon arrival an option's critic bootstraps from.
* [DC] Harb et al. 2018, "When waiting is not an option: learning options with a deliberation cost":
  the termination gradient with the cost ``eta`` as a margin, ``d beta / d theta (A_Omega + eta)``.
"""

import numpy as np
import pytest
import torch

from synth.envs.minigrid import make_teacher_env
from synth.nets.policy import PolicyNet, RouterNet
from synth.ppo.config import PPOConfig
from synth.ppo.core import step_switch_rate, termination_advantage
from synth.ppo.trainer import GraphPPO
from synth.ppo.update import _Stats
from synth.errors import ConfigError

ENV, SHAPE = "MiniGrid-KeyCorridorS3R1-v0", (7, 7, 3)


def make_trainer(k=2, horizon=4, k_min=2, n_envs=2, n_steps=24, **cfg):
    torch.manual_seed(0)
    config = PPOConfig(total_timesteps=n_envs * n_steps * 4, n_envs=n_envs, n_steps=n_steps, n_epochs=1,
                       batch_size=4096, imitation_coef=0.0, env_workers=0, k_min=k_min, **cfg)
    units = [PolicyNet("cnn", SHAPE, 7) for _ in range(k)]
    return GraphPPO(RouterNet("cnn", SHAPE, k), units, lambda i: make_teacher_env(ENV, 200), config, horizon)


def constant_value(net, value: float) -> None:
    """``net``'s value head outputs ``value`` on every state."""
    with torch.no_grad():
        net.v.weight.zero_()
        net.v.bias.fill_(value)


# -- the pure functions ---------------------------------------------------------------------------

def test_termination_advantage_by_hand():
    """[OC] with [DC]'s margin: a return in ``s`` has advantage ``V_router(s) - V_unit(s) - centre - xi``.
    Gaps 1.5 and -1.0; centre 0.6 and xi 0.25 leave 1.5 - 0.85 = 0.65 and -1.0 - 0.85 = -1.85; without
    either the gap itself, bit for bit (the default objective is today's)."""
    v_router, v_unit = np.array([2.0, 2.0], np.float32), np.array([0.5, 3.0], np.float32)
    np.testing.assert_allclose(termination_advantage(v_router, v_unit, 0.25, 0.6), [0.65, -1.85], rtol=1e-6)
    np.testing.assert_array_equal(termination_advantage(v_router, v_unit), v_router - v_unit)
    assert termination_advantage(v_router, v_unit).dtype == np.float32


def test_step_switch_rate_by_hand():
    """Changes of the acting unit between consecutive steps of an episode, per step. Env 0 acts
    0 0 1 1 0 1: three changes; env 1 acts 2 2 0 | 1 1 1 with the episode ending after its third step:
    the change 0 -> 1 across the end is not a switch, 2 -> 0 is. 4 switches over 12 steps = 1/3."""
    units = np.array([[0, 2], [0, 2], [1, 0], [1, 1], [0, 1], [1, 1]])
    dones = np.zeros((6, 2), bool)
    dones[2, 1] = True
    assert step_switch_rate(units, dones) == pytest.approx(4 / 12)


def test_deliberation_cost_is_checked():
    with pytest.raises(ConfigError, match="deliberation_cost: expected a value >= 0, got -0.1"):
        PPOConfig(deliberation_cost=-0.1)


# -- the trainer's termination targets, by hand -----------------------------------------------------

def test_return_targets_with_deliberation_cost_and_centred_gap_by_hand():
    """V_router = 2 everywhere. Return rows: V_unit 0.5 and 3.0 (gaps 1.5, -1.0); go-on states: V_unit
    1.0, 2.5, 0.0 (gaps 1.0, -0.5, 2.0). The centre is the mean gap over the five decision states,
    (1.5 - 1.0 + 1.0 - 0.5 + 2.0) / 5 = 0.6; with xi = 0.25 the advantages are 1.5 - 0.85 = 0.65 and
    -1.0 - 0.85 = -1.85. The diagnostics: the mean gap at the return states 0.25, at the go-on states
    2.5 / 3, the mean advantage (0.65 - 1.85) / 2 = -0.6."""
    tr = make_trainer(deliberation_cost=0.25, centre_return_gap=True)
    constant_value(tr.router, 2.0)
    obs = np.zeros((5, *SHAPE), np.uint8)
    rows = [{"unit": 0, "obs": obs[0], "logp": -0.5, "value": 0.5}, {"unit": 1, "obs": obs[1], "logp": -1.0, "value": 3.0}]
    stats = _Stats()
    out = tr._return_targets(rows, stats, (obs[2:], np.array([1.0, 2.5, 0.0], np.float32)))
    np.testing.assert_allclose(out["adv"], [0.65, -1.85], rtol=1e-6)
    assert stats.fixed["returns/value_gap"] == pytest.approx(0.25)
    assert stats.fixed["returns/value_gap_go_on"] == pytest.approx(2.5 / 3)
    assert stats.fixed["returns/termination_adv"] == pytest.approx(-0.6)
    tr.close()
    plain = make_trainer()  # the defaults: the gap alone, as before issue #29
    constant_value(plain.router, 2.0)
    out = plain._return_targets(rows, _Stats(), (obs[2:], np.array([1.0, 2.5, 0.0], np.float32)))
    np.testing.assert_allclose(out["adv"], [1.5, -1.0], rtol=1e-6)
    plain.close()


def hand_buffer() -> dict:
    """Two envs of four steps, gamma 0.5 and lambda 1. Env 0: unit 0 acts throughout; its call returns
    after step 1 (the router calls unit 0 again) and the episode terminates at step 3 with reward 1.
    Env 1: unit 0 acts step 0 and its call returns; unit 1 acts steps 1-3 (the rollout ends there).
    Values: unit 0 is 1 everywhere, unit 1 is 2, the router 3."""
    units = np.array([[0, 0], [0, 1], [0, 1], [0, 1]])
    terminated = np.zeros((4, 2), bool)
    terminated[3, 0] = True
    rewards = np.zeros((4, 2), np.float32)
    rewards[3, 0] = 1.0
    call_end = np.zeros((4, 2), bool)
    call_end[1, 0] = call_end[0, 1] = True
    return {"units": units, "terminated": terminated, "dones": terminated.copy(), "rewards": rewards,
            "values": np.where(units == 0, 1.0, 2.0).astype(np.float32),
            "next_obs": np.zeros((4, 2, *SHAPE), np.uint8), "call_end": call_end}


@pytest.mark.parametrize("bootstrap", ["own", "router"])
def test_unit_targets_bootstrap_from_the_router_where_a_call_returns_by_hand(bootstrap):
    """[OC]'s ``U(w, s')`` at a termination is ``V_Omega(s')``: with ``unit_bootstrap: router`` a call's
    last step bootstraps from the router's value of the return state (3), also where the router calls
    the same unit again; ``own`` keeps unit-local GAE, which reads no call ends.

    ``delta_t = r_t + gamma * bootstrap_t - V_t``, ``A_t = delta_t + gamma * lambda * A_{t+1}`` inside a segment.
    Router, env 0: A_3 = 1 - 1 = 0; A_2 = 0.5 * 1 - 1 = -0.5; A_1 = 0.5 * 3 - 1 = 0.5 (segment end);
    A_0 = (0.5 - 1) + 0.5 * 0.5 = -0.25. Own, env 0: one segment, A_1 = -0.5 + 0.5 * -0.5 = -0.75,
    A_0 = -0.5 + 0.5 * -0.75 = -0.875. Env 1 (unit 1 bootstraps from its own 2 at the rollout's end):
    A_3 = 0.5 * 2 - 2 = -1, A_2 = -1.5, A_1 = -1.75; A_0 = 0.5 * 3 - 1 = 0.5 from the router, 0.5 * 1 - 1
    = -0.5 from unit 0's own value."""
    tr = make_trainer(gamma=0.5, gae_lambda=1.0, unit_bootstrap=bootstrap)
    constant_value(tr.specialists[0], 1.0)
    constant_value(tr.specialists[1], 2.0)
    constant_value(tr.router, 3.0)
    buf = hand_buffer()
    if bootstrap == "own":  # the trainer only marks call ends for the router's bootstrap
        del buf["call_end"]
    adv, returns = tr._unit_targets(buf)
    expected = {"router": [[-0.25, 0.5], [0.5, -1.75], [-0.5, -1.5], [0.0, -1.0]],
                "own": [[-0.875, -0.5], [-0.75, -1.75], [-0.5, -1.5], [0.0, -1.0]]}[bootstrap]
    np.testing.assert_allclose(adv, expected, rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(returns, np.array(expected) + buf["values"], rtol=1e-6, atol=1e-7)
    tr.close()


def test_call_ends_mark_every_returned_or_forced_call():
    """The first rollout (no call can return at its step 0): one mark per completed call that returned,
    chosen or forced, at its last step; every chosen return's row (at step t, before the step acts)
    marks step t - 1. With the default ``own`` bootstrap nothing is marked."""
    tr = make_trainer(unit_bootstrap="router", n_steps=40)
    buf = tr.collect()
    ended = [c.ended for c in buf["calls"]]
    assert ended.count("returned") and ended.count("forced")
    assert int(buf["call_end"].sum()) == ended.count("returned") + ended.count("forced")
    for row in buf["return_rows"]:
        assert buf["call_end"][row["t"] - 1, row["env"]]
    tr.close()
    plain = make_trainer()
    assert "call_end" not in plain.collect()
    plain.close()


def test_learned_return_diagnostics_by_hand():
    """The rollout's diagnostics: heads whose weights are 0 and bias log 3 return with probability 0.75
    in every decision state, so ``returns/return_prob`` is 0.75; chosen and forced returns as shares of
    the finished calls; the switch rate as :func:`step_switch_rate` counts it on the rollout's steps."""
    tr = make_trainer(n_steps=40)
    with torch.no_grad():
        for head in tr.return_heads:
            head.weight.zero_()
            head.bias.fill_(float(np.log(3.0)))
    buf = tr.collect()
    assert buf["return_prob"] == pytest.approx(0.75)
    stats = tr.update(buf)
    ended = [c.ended for c in buf["calls"]]
    chosen, forced = ended.count("returned"), ended.count("forced")
    assert chosen and forced
    assert stats["returns/return_prob"] == pytest.approx(0.75)
    assert stats["returns/chosen_pct"] == pytest.approx(100.0 * chosen / (chosen + forced))
    assert stats["returns/forced_pct"] + stats["returns/chosen_pct"] == pytest.approx(100.0)
    switches = sum(buf["units"][t, i] != buf["units"][t - 1, i] and not buf["dones"][t - 1, i]
                   for t in range(1, 40) for i in range(2))
    assert stats["returns/switch_rate"] == pytest.approx(switches / 80)
    for name in ("returns/value_gap", "returns/value_gap_go_on", "returns/termination_adv"):
        assert name in stats
    tr.close()
