"""The trainer's maths on hand-made sequences (SB3's tests/test_gae.py style)."""

import numpy as np
import pytest
import torch
from gymnasium import spaces
from stable_baselines3.common.buffers import RolloutBuffer

from synth.ppo.core import (
    balance_loss, call_gae, explained_variance, imitation_kl, ppo_terms, sample_categorical, segment_ends,
    segment_gae, usage_shares,
)

G, LAM = 0.9, 0.8


def test_one_unit_one_endless_call_equals_sb3_gae():
    rng = np.random.default_rng(0)
    t_len, n_envs = 12, 3
    rewards = rng.normal(size=(t_len, n_envs)).astype(np.float32)
    values = rng.normal(size=(t_len, n_envs)).astype(np.float32)
    dones = np.zeros((t_len, n_envs), bool)
    dones[[3, 7, 8], [0, 1, 2]] = True  # terminations (SB3 bootstraps nothing at a done)
    last_values = rng.normal(size=n_envs).astype(np.float32)

    buffer = RolloutBuffer(t_len, spaces.Box(-1, 1, (1,)), spaces.Discrete(2), gae_lambda=LAM, gamma=G,
                           n_envs=n_envs)
    buffer.rewards[:] = rewards
    buffer.values[:] = values
    buffer.episode_starts[0] = 0.0
    buffer.episode_starts[1:] = dones[:-1]  # SB3 marks the step after a done as an episode start
    buffer.compute_returns_and_advantage(torch.as_tensor(last_values), dones[-1].astype(np.float32))

    units = np.zeros((t_len, n_envs), np.int64)
    ends = segment_ends(units, dones)
    next_values = np.zeros_like(values)
    next_values[-1] = last_values  # the rollout's end bootstraps from the last value
    adv, ret = segment_gae(rewards, values, next_values, dones.astype(np.float32), ends, G, LAM)
    np.testing.assert_allclose(adv, buffer.advantages, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(ret, buffer.returns, rtol=1e-5, atol=1e-6)


def test_two_units_one_switch_by_hand():
    units = np.array([0, 0, 1, 1])
    rewards = np.array([0.0, 0.0, 0.0, 1.0], np.float32)
    values = np.array([0.5, 0.6, 0.2, 0.4], np.float32)  # each the acting unit's own value
    next_values = np.array([0.0, 0.7, 0.0, 0.0], np.float32)  # unit 0's value of the state it returns in
    terminated = np.array([0, 0, 0, 1], np.float32)
    ends = segment_ends(units[:, None], terminated[:, None].astype(bool))[:, 0]
    assert ends.tolist() == [False, True, False, True]
    adv, ret = segment_gae(rewards, values, next_values, terminated, ends, G, LAM)
    a3 = 1 - 0.4
    a2 = (G * 0.4 - 0.2) + G * LAM * a3
    a1 = G * 0.7 - 0.6  # unit 0 bootstraps from its own value 0.7, not unit 1's 0.2; the chain is cut
    a0 = (G * 0.6 - 0.5) + G * LAM * a1
    np.testing.assert_allclose(adv, [a0, a1, a2, a3], rtol=1e-6)
    np.testing.assert_allclose(ret, np.array([a0, a1, a2, a3]) + values, rtol=1e-6)


def test_truncation_bootstraps_termination_does_not():
    units, rewards = np.zeros(2, np.int64), np.zeros(2, np.float32)
    values, next_values = np.array([0.5, 0.5], np.float32), np.array([0.0, 0.8], np.float32)
    dones = np.array([False, True])
    ends = segment_ends(units[:, None], dones[:, None])[:, 0]
    truncated, _ = segment_gae(rewards, values, next_values, np.zeros(2, np.float32), ends, G, LAM)
    terminated, _ = segment_gae(rewards, values, next_values, np.array([0, 1], np.float32), ends, G, LAM)
    assert truncated[1] == pytest.approx(G * 0.8 - 0.5)
    assert terminated[1] == pytest.approx(-0.5)
    assert truncated[0] == pytest.approx(G * 0.5 - 0.5 + G * LAM * truncated[1])


def test_call_gae_by_hand_with_a_call_cut_by_the_episode_end():
    # call 0 lasts H=10 steps without reward; call 1 is cut after 3 steps by the episode's end,
    # with reward 1 at its last step: R = gamma^2
    rewards, values = np.array([0.0, G ** 2]), np.array([0.3, 0.5])
    next_values, dts = np.array([0.5, 0.9]), np.array([10, 3])
    ends = np.array([False, True])
    adv, ret = call_gae(rewards, values, next_values, dts, np.array([False, True]), ends, G, LAM)
    a1 = G ** 2 - 0.5
    a0 = (G ** 10 * 0.5 - 0.3) + G ** 10 * LAM * a1
    np.testing.assert_allclose(adv, [a0, a1], rtol=1e-6)
    np.testing.assert_allclose(ret, adv + values, rtol=1e-6)
    truncated, _ = call_gae(rewards, values, next_values, dts, np.array([False, False]), ends, G, LAM)
    assert truncated[1] == pytest.approx(G ** 2 + G ** 3 * 0.9 - 0.5)


def test_call_gae_chain_is_cut_between_episodes():
    rewards, values, next_values = np.array([1.0, 0.0]), np.array([0.2, 0.1]), np.array([0.0, 0.4])
    adv, _ = call_gae(rewards, values, next_values, np.array([2, 5]), np.array([True, False]),
                      np.array([True, True]), G, LAM)
    assert adv[0] == pytest.approx(1.0 - 0.2)  # nothing from the next episode's call leaks back
    assert adv[1] == pytest.approx(G ** 5 * 0.4 - 0.1)


def test_balance_loss_is_one_at_uniform_and_k_at_collapse():
    k = 4
    uniform = balance_loss(torch.arange(8) % k, torch.full((8, k), 1 / k), k)
    collapsed = balance_loss(torch.zeros(8, dtype=torch.long), torch.eye(k)[[0] * 8], k)
    assert uniform.item() == pytest.approx(1.0)
    assert collapsed.item() == pytest.approx(k)


def test_ppo_terms_at_the_old_policy():
    logits = torch.tensor([[0.0, 1.0], [2.0, 0.0]], requires_grad=True)
    actions = torch.tensor([1, 0])
    old_logp = torch.log_softmax(logits, -1).gather(1, actions[:, None]).squeeze(1).detach()
    adv, values, returns = torch.tensor([1.0, -1.0]), torch.tensor([0.0, 0.0]), torch.tensor([1.0, 1.0])
    t = ppo_terms(logits, values, actions, old_logp, adv, returns, clip_range=0.2, vf_coef=0.5, ent_coef=0.0)
    assert t.approx_kl == pytest.approx(0.0, abs=1e-7) and t.clip_fraction == 0.0
    assert t.policy_loss == pytest.approx(0.0, abs=1e-7)  # ratio 1: -mean(adv) = 0
    assert t.value_loss == pytest.approx(1.0)
    shifted = ppo_terms(logits, values, actions, old_logp - 1.0, adv, returns, 0.2, 0.5, 0.0)
    assert shifted.clip_fraction == 1.0  # ratio e > 1.2 everywhere
    assert shifted.approx_kl == pytest.approx(np.e - 1 - 1)


def test_imitation_kl_zero_for_the_teacher_itself():
    p = torch.tensor([[0.2, 0.8], [0.5, 0.5]])
    assert imitation_kl(p, p.log()).item() == pytest.approx(0.0, abs=1e-7)
    q = torch.tensor([[0.5, 0.5], [0.5, 0.5]])
    expected = (0.2 * np.log(0.2 / 0.5) + 0.8 * np.log(0.8 / 0.5)) / 2
    assert imitation_kl(p, q.log()).item() == pytest.approx(expected, rel=1e-5)


def test_sampling_follows_the_probabilities():
    logits = np.log(np.array([[0.1, 0.6, 0.3]] * 20000))
    choice, logp = sample_categorical(logits, np.random.default_rng(1))
    np.testing.assert_allclose(np.bincount(choice, minlength=3) / len(choice), [0.1, 0.6, 0.3], atol=0.01)
    np.testing.assert_allclose(logp, np.log([0.1, 0.6, 0.3])[choice], rtol=1e-9)


def test_usage_and_explained_variance():
    assert usage_shares(np.array([0, 0, 2, 2]), 3).tolist() == [0.5, 0.0, 0.5]
    assert explained_variance(np.array([1.0, 2.0]), np.array([1.0, 2.0])) == pytest.approx(1.0)
    assert explained_variance(np.zeros(2), np.array([1.0, 3.0])) == pytest.approx(0.0)  # a constant guess


def test_diagnostics_table_reads_five_points_of_the_curve(tmp_path):
    import pandas as pd

    from synth.finetune.report import diagnostics_lines

    class FakeRun:  # diagnostics_lines reads only run.path / curve.csv
        path = tmp_path

    assert diagnostics_lines(FakeRun()) == []  # no curve: no table
    rows = [{"steps": 1024 * (i + 1), "train_success": i / 10, "router/entropy": 1.0 - i / 10, "router/usage0": 0.5,
             "router/usage1": 0.5, "router/explained_variance": 0.1 * i, "unit0/usage": 0.25, "unit1/usage": 0.75,
             "unit0/explained_variance": -1.0, "unit1/explained_variance": float("nan"), "unit0/entropy": 1.9,
             "unit1/entropy": 1.8, "unit0/imitation_kl": 0.01, "unit1/imitation_kl": 0.02} for i in range(9)]
    pd.DataFrame(rows).to_csv(tmp_path / "curve.csv", index=False)
    md = diagnostics_lines(FakeRun())
    table = [line for line in md if line.startswith("| ") and line[2].isdigit()]
    assert [line.split(" | ")[0] for line in table] == ["| 1024", "| 3072", "| 5120", "| 7168", "| 9216"]  # rows 0, 2, 4, 6, 8
    assert table[-1] == "| 9216 | 80.0% | 0.200 | 0.50/0.50 | 0.80 | 0.25/0.75 | -1.00/- | 1.90/1.80 | 0.010/0.020 |"
