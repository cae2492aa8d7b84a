import numpy as np
import pytest
import torch

from synth.distill.core import (
    distill_policy, inverse_frequency_weights, kl_teacher_student, mean_kl, router_accuracy, train_router,
)
from synth.ppo.pools import student_graph
from synth.nets.policy import PolicyNet, RouterNet, matched_width, param_count
from synth.graph import Executor

OBS = (7, 7, 3)


def toy_data(n=600, seed=0):
    rng = np.random.default_rng(seed)
    obs = rng.integers(0, 6, size=(n, *OBS), dtype=np.uint8)
    labels = (obs[:, 3, 3, 0] >= 3).astype(np.int64)  # regime visible in one cell
    probs = np.full((n, 7), 0.02, dtype=np.float32)
    probs[np.arange(n), np.where(labels == 1, 2, 5)] = 0.88
    return obs, labels, probs


def test_kl_is_zero_on_match_and_positive_otherwise():
    p = torch.tensor([[0.7, 0.2, 0.1]])
    assert float(kl_teacher_student(p, torch.log(p))) == pytest.approx(0.0, abs=1e-6)
    assert float(kl_teacher_student(p, torch.zeros(1, 3))) > 0.1


def test_distillation_reduces_kl():
    obs, _, probs = toy_data()
    net = PolicyNet("cnn", OBS, 7)
    before = mean_kl(net, obs, probs)
    curve = distill_policy(net, obs, probs, steps=150, batch_size=64, lr=3e-3, seed=0)
    after = mean_kl(net, obs, probs)
    assert after < 0.5 * before
    assert np.mean(curve[-10:]) < np.mean(curve[:10])


def test_router_learns_labels_with_inverse_frequency_weights():
    obs, labels, _ = toy_data()
    w = inverse_frequency_weights(np.array([0, 0, 0, 1, 2, 2]), 4)
    assert w.tolist() == pytest.approx([0.5, 1.5, 0.75, 0.0])
    net = RouterNet("cnn", OBS, 2)
    train_router(net, obs, labels, 2, steps=200, batch_size=64, lr=3e-3, seed=0)
    assert router_accuracy(net, obs, labels) > 0.9


def test_monolithic_width_matches_pool_within_5_percent():
    pool = 5 * param_count(PolicyNet("cnn", OBS, 7))
    width = matched_width("cnn", OBS, 7, pool)
    mono = param_count(PolicyNet("cnn", OBS, 7, width))
    assert abs(mono - pool) / pool < 0.05


def test_distill_is_seeded():
    obs, _, probs = toy_data()
    a, b = PolicyNet("cnn", OBS, 7), PolicyNet("cnn", OBS, 7)
    b.load_state_dict(a.state_dict())
    ca = distill_policy(a, obs, probs, steps=20, batch_size=32, lr=1e-3, seed=3)
    cb = distill_policy(b, obs, probs, steps=20, batch_size=32, lr=1e-3, seed=3)
    assert ca == cb


def test_student_graph_respects_horizon_in_minigrid():
    from synth.envs.minigrid import make_teacher_env

    env = make_teacher_env("MiniGrid-KeyCorridorS3R1-v0", 60)
    graph = student_graph(RouterNet("cnn", OBS, 3), [PolicyNet("cnn", OBS, 7) for _ in range(3)],
                          horizon=7, greedy=False)
    result = Executor(graph).run_episode(env, seed=0)
    calls = [r for r in result.trace if r.caller == "router"]
    assert all(r.duration == 7 and r.ended == "forced" for r in calls[:-1])
    assert calls[-1].duration <= 7 and sum(r.duration for r in calls) == result.length


def test_conv_encoder_equals_its_layers_run_as_modules():
    from synth.nets.policy import PolicyNet

    torch.manual_seed(3)
    net = PolicyNet("cnn", (7, 7, 3), 7)
    obs = torch.randint(0, 11, (5, 7, 7, 3), dtype=torch.uint8)
    enc = net.encoder
    expected_h = enc.fc(enc.conv(obs.float().permute(0, 3, 1, 2)))
    logits, value = net.logits_and_value(obs)
    assert torch.equal(enc(obs), expected_h)  # bit for bit: the same ops, called directly
    assert torch.equal(logits, net.pi(expected_h)) and torch.equal(value, net.v(expected_h).squeeze(-1))
