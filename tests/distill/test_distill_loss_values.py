"""Distillation's losses pinned by value on hand-made batches (issue #25): the specialists' and the
monolithic student's KL to the teacher, the router's inverse-frequency-weighted cross-entropy, and
the loss each trainer hands to its optimiser loop.

The chapter, Section 5.6 ("Training schedule and saliency validation"): "Each specialist is
pretrained by KL distillation on its regime-specific dataset, ``L_spec^(k) = E_{o ~ D_k}[KL(pi_T(.|o)
|| pi_k(.|o))]``, with inverse-frequency weighting so that rare regimes are not ignored. The router is
pretrained by cross-entropy on the smoothed regime labels." The monolithic student is "distilled from
the teacher on the full dataset" (the same KL on all of D).
"""

import math

import numpy as np
import pytest
import torch

from synth.distill import core
from synth.distill.core import inverse_frequency_weights, kl_teacher_student
from synth.nets.policy import PolicyNet, RouterNet

OBS = (7, 7, 3)


def fixed_output(layer: torch.nn.Linear, logits) -> None:
    """The net's output is ``logits`` on every input: its last layer's weights 0, its bias the logits."""
    with torch.no_grad():
        layer.weight.zero_()
        layer.bias.copy_(torch.tensor(logits, dtype=torch.float32))


def test_kl_teacher_student_by_hand_and_not_the_reverse():
    """``KL(pi_T || pi_S) = sum_a pi_T(a) log(pi_T(a) / pi_S(a))``; the reverse ``KL(pi_S || pi_T)`` is
    another number on these rows (0.573 vs 0.681 on the first)."""
    p_t = torch.tensor([[0.9, 0.05, 0.05], [0.25, 0.25, 0.5]])
    q = np.array([[0.2, 0.4, 0.4], [0.5, 0.25, 0.25]])
    rows = [0.9 * math.log(0.9 / 0.2) + 2 * 0.05 * math.log(0.05 / 0.4),
            0.25 * math.log(0.25 / 0.5) + 0.5 * math.log(0.5 / 0.25)]
    logits = torch.tensor(np.log(q), dtype=torch.float32)
    assert kl_teacher_student(p_t, logits).item() == pytest.approx(np.mean(rows), abs=1e-6)
    # weighted: sum_i w_i KL_i / sum_i w_i
    w = torch.tensor([1.0, 3.0])
    assert kl_teacher_student(p_t, logits, w).item() == pytest.approx((rows[0] + 3 * rows[1]) / 4, abs=1e-6)
    # a teacher probability of 0 contributes 0 (0 log 0 = 0), not nan
    zero = kl_teacher_student(torch.tensor([[1.0, 0.0]]), torch.log(torch.tensor([[0.5, 0.5]])))
    assert zero.item() == pytest.approx(math.log(2.0), abs=1e-6)


def test_inverse_frequency_weights_by_hand():
    """Class ``k`` weighs ``N / (K * N_k)``: counts [3, 1, 2, 0] of N = 6 over K = 4 (an empty class 0)."""
    w = inverse_frequency_weights(np.array([0, 0, 0, 1, 2, 2]), 4)
    np.testing.assert_allclose(w, [6 / 12, 6 / 4, 6 / 8, 0.0])


def captured_loss(monkeypatch):
    """Replace ``_fit`` (the optimiser loop) by one that keeps the loss function it is given."""
    seen = {}

    def fit(net, n, loss_of, steps, batch_size, lr, seed, progress=None):
        seen.update(net=net, n=n, loss_of=loss_of)
        return []

    monkeypatch.setattr(core, "_fit", fit)
    return seen


def test_specialist_and_monolithic_loss_is_kl_teacher_to_student(monkeypatch):
    """``distill_policy`` (each specialist on its ``D_k``, the monolithic student on all of D) minimises
    ``KL(pi_T || pi)`` over its minibatch: the student outputs ``[0.2, 0.4, 0.4]`` everywhere here."""
    seen = captured_loss(monkeypatch)
    net = PolicyNet("cnn", OBS, 3)
    fixed_output(net.pi, np.log([0.2, 0.4, 0.4]))
    obs = np.random.default_rng(0).integers(0, 6, size=(3, *OBS), dtype=np.uint8)
    probs = np.array([[0.9, 0.05, 0.05], [0.2, 0.4, 0.4], [0.5, 0.25, 0.25]], np.float32)
    core.distill_policy(net, obs, probs, steps=1, batch_size=3, lr=1e-3, seed=0)
    assert seen["n"] == 3
    rows = [0.9 * math.log(0.9 / 0.2) + 2 * 0.05 * math.log(0.05 / 0.4), 0.0,
            0.5 * math.log(0.5 / 0.2) + 2 * 0.25 * math.log(0.25 / 0.4)]
    assert seen["loss_of"](torch.arange(3)).item() == pytest.approx(np.mean(rows), abs=1e-6)
    assert seen["loss_of"](torch.tensor([1])).item() == pytest.approx(0.0, abs=1e-6)  # only its own rows


def test_router_loss_is_inverse_frequency_weighted_cross_entropy(monkeypatch):
    """``F.cross_entropy(logits, y, weight=w)``: ``sum_i w_{y_i} (-log p(y_i)) / sum_i w_{y_i}`` with ``w_k =
    N / (K N_k)`` from all the router's labels. Labels [0, 0, 0, 1] weigh [2/3, 2]; the router says [0.8, 0.2]
    everywhere: ``(3 * 2/3 * -log 0.8 + 2 * -log 0.2) / (3 * 2/3 + 2) = 0.916`` (unweighted: 0.570)."""
    seen = captured_loss(monkeypatch)
    net = RouterNet("cnn", OBS, 2)
    fixed_output(net.head[-1], np.log([0.8, 0.2]))
    obs = np.random.default_rng(0).integers(0, 6, size=(4, *OBS), dtype=np.uint8)
    core.train_router(net, obs, np.array([0, 0, 0, 1]), k=2, steps=1, batch_size=4, lr=1e-3, seed=0)
    expected = (3 * (2 / 3) * -math.log(0.8) + 2 * -math.log(0.2)) / (3 * (2 / 3) + 2)
    assert expected == pytest.approx(0.9163, abs=1e-4)
    assert seen["loss_of"](torch.arange(4)).item() == pytest.approx(expected, abs=1e-6)
    # the weights come from all labels, not the minibatch's: rows 0 and 3 alone
    pair = (2 / 3 * -math.log(0.8) + 2 * -math.log(0.2)) / (2 / 3 + 2)
    assert seen["loss_of"](torch.tensor([0, 3])).item() == pytest.approx(pair, abs=1e-6)


def test_fit_steps_on_the_loss_it_is_given():
    """The optimiser loop records ``loss_of(batch)`` before each step and descends it: on ``(w - 3)^2`` from
    ``w = 0`` the first loss is 9 and Adam's first step moves ``w`` by +lr (sign of the negative gradient)."""
    net = torch.nn.Linear(1, 1, bias=False)
    with torch.no_grad():
        net.weight.zero_()
    losses = core._fit(net, 4, lambda idx: ((net.weight.sum() - 3.0) ** 2), steps=3,
                       batch_size=2, lr=0.1, seed=0)
    assert losses[0] == pytest.approx(9.0)
    assert losses[1] == pytest.approx((3.0 - 0.1) ** 2, rel=1e-4)
    assert losses == sorted(losses, reverse=True) and net.weight.item() > 0.25


def stage_inputs(tmp_path, labels, k):
    """The `distill` / `monolithic` stages' inputs as runs would hand them over: rollouts, regime labels,
    a teacher's manifest and metrics (no network: the trainers below are replaced)."""
    from types import SimpleNamespace

    from synth.artifacts import save_npz

    n = len(labels)
    rng = np.random.default_rng(0)
    obs = rng.integers(0, 6, size=(n, *OBS), dtype=np.uint8)
    probs = rng.dirichlet(np.ones(7), size=n).astype(np.float32)
    save_npz(tmp_path / "rollouts.npz", obs=obs, probs=probs, episode_index=np.arange(n) // 4)
    save_npz(tmp_path / "labels.npz", labels=np.asarray(labels))
    run = lambda **kw: SimpleNamespace(file=lambda name: tmp_path / name, **kw)  # noqa: E731
    teacher = run(manifest={"config": {"architecture": "cnn"}},
                  metrics={"env_id": "MiniGrid-KeyCorridorS3R1-v0", "t_max": 30, "reference_mode": "sampled"})
    return {"teacher": teacher, "rollouts": run(), "regimes": run(metrics={"k": k})}, obs, probs


def test_each_specialist_is_distilled_on_its_regimes_frames_and_the_router_on_all(tmp_path, monkeypatch):
    """``D_k = {(o_t, a_t) in D : z_t = k}``: specialist ``k`` sees exactly the (training) frames labelled ``k``,
    with the teacher's probabilities of those frames; the router all training frames and their labels."""
    from synth.distill import stage as distill_stage
    from synth.distill.config import DistillConfig
    from synth.pipeline.registry import StageContext

    labels = np.array([0, 2, 2, 1, 0, 0, 2, 1, 1, 0, 2, 2])
    inputs, obs, probs = stage_inputs(tmp_path, labels, 3)
    calls = {"spec": [], "router": []}
    monkeypatch.setattr(distill_stage, "distill_policy",
                        lambda net, o, p, *a, **kw: calls["spec"].append((o.copy(), p.copy())) or [])
    monkeypatch.setattr(distill_stage, "train_router",
                        lambda net, o, y, k, *a, **kw: calls["router"].append((o.copy(), y.copy(), k)) or [])
    ctx = StageContext(config=DistillConfig(validation_share=0.0, specialist_steps=1, router_steps=1), inputs=inputs,
                       out=tmp_path / "out", node="distill", key="k", quiet=True)
    distill_stage.distill(ctx)
    assert len(calls["spec"]) == 3
    for k, (o, p) in enumerate(calls["spec"]):
        np.testing.assert_array_equal(o, obs[labels == k])
        np.testing.assert_array_equal(p, probs[labels == k])
    (o, y, k), = calls["router"]
    np.testing.assert_array_equal(o, obs)
    np.testing.assert_array_equal(y, labels)
    assert k == 3


def test_the_monolithic_student_is_distilled_on_every_frame(tmp_path, monkeypatch):
    """The monolithic student is "distilled from the teacher on the full dataset": all of D, whatever its labels."""
    from synth.distill import stage as distill_stage
    from synth.distill.config import MonolithicConfig
    from synth.pipeline.registry import StageContext

    inputs, obs, probs = stage_inputs(tmp_path, np.array([0, 1, 1, 0, 1, 0, 0, 1]), 2)
    calls = []
    monkeypatch.setattr(distill_stage, "matched_width", lambda *a: 1.0)  # its bisection builds nets of width 32
    monkeypatch.setattr(distill_stage, "distill_policy",
                        lambda net, o, p, *a, **kw: calls.append((o.copy(), p.copy())) or [])
    ctx = StageContext(config=MonolithicConfig(validation_share=0.0, steps=1), inputs=inputs,
                       out=tmp_path / "out", node="monolithic", key="k", quiet=True)
    distill_stage.monolithic(ctx)
    (o, p), = calls
    np.testing.assert_array_equal(o, obs)
    np.testing.assert_array_equal(p, probs)
