"""Saliency and masking maths on inputs whose answers are known by hand."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env

from synth.saliency.core import (
    apply_mask, masked_count, normalise, random_fraction_mask, saliency_maps, top_fraction_mask,
)
from synth.envs.minigrid import make_teacher_env
from synth.nets.sb3 import action_probs
from synth.teacher.core import policy_kwargs


def test_saliency_of_a_linear_softmax_policy_is_the_analytic_gradient():
    rng = np.random.default_rng(0)
    d, a, n = 12, 5, 40
    w = rng.normal(size=(d, a))
    x = rng.normal(size=(n, d))
    targets = rng.integers(0, a, size=n)
    weights = torch.as_tensor(w, dtype=torch.float32)
    forward = lambda obs: torch.softmax(obs @ weights, dim=-1)  # noqa: E731
    logits = x @ w
    p = np.exp(logits - logits.max(axis=1, keepdims=True))
    p /= p.sum(axis=1, keepdims=True)
    # d p_a / d x = p_a (w[:, a] - sum_j p_j w[:, j])
    grad = p[np.arange(n), targets][:, None] * (w[:, targets].T - p @ w.T)
    raw = saliency_maps(forward, x, targets, norm="none", batch_size=7)
    np.testing.assert_allclose(raw, np.abs(grad), rtol=1e-4, atol=1e-6)
    scaled = saliency_maps(forward, x, targets, norm="max", batch_size=7)
    np.testing.assert_allclose(scaled, np.abs(grad) / np.abs(grad).max(axis=1, keepdims=True), rtol=1e-4, atol=1e-6)


def test_saliency_keeps_the_observation_shape_and_batching_changes_nothing():
    env = make_vec_env(make_teacher_env, 1, env_kwargs={"env_id": "KeyCorridorS3R3", "t_max": 200})
    policy = PPO("MlpPolicy", env, policy_kwargs=policy_kwargs("cnn"), device="cpu", seed=0).policy
    obs = np.stack([make_teacher_env("KeyCorridorS3R3", 200).reset(seed=s)[0] for s in range(9)])
    targets = np.arange(9) % 7
    forward = lambda x: action_probs(policy, x)  # noqa: E731
    batched = saliency_maps(forward, obs, targets, batch_size=4096)
    one_by_one = np.concatenate([saliency_maps(forward, obs[i:i + 1], targets[i:i + 1]) for i in range(9)])
    assert batched.shape == obs.shape == (9, 7, 7, 3) and batched.dtype == np.float32
    np.testing.assert_allclose(batched, one_by_one, atol=1e-6)
    np.testing.assert_allclose(batched.reshape(9, -1).max(axis=1), 1.0)
    x = torch.as_tensor(obs[:1], dtype=torch.float32).requires_grad_()
    action_probs(policy, x)[0, targets[0]].backward()
    grad = x.grad.abs().numpy()
    np.testing.assert_allclose(batched[0], grad[0] / grad.max(), atol=1e-6)


def test_normalisation_is_per_frame():
    maps = np.array([[[2.0, 6.0]], [[0.0, 0.0]], [[1.0, 1.0]]])
    np.testing.assert_allclose(normalise(maps, "max"), [[[1 / 3, 1.0]], [[0, 0]], [[1, 1]]])
    np.testing.assert_allclose(normalise(maps, "sum"), [[[0.25, 0.75]], [[0, 0]], [[0.5, 0.5]]])
    assert normalise(maps, "none") is maps
    with pytest.raises(ValueError, match="norm"):
        normalise(maps, "l2")


@settings(max_examples=60, deadline=None)
@given(n=st.integers(1, 6), h=st.integers(1, 7), c=st.integers(1, 3), fraction=st.floats(0.01, 0.99),
       seed=st.integers(0, 2**16))
def test_masks_cover_exactly_the_requested_fraction(n, h, c, fraction, seed):
    rng = np.random.default_rng(seed)
    sal = rng.random((n, h, h, c))
    k = masked_count((h, h, c), fraction)
    assert k == round(fraction * h * h * c)
    top = top_fraction_mask(sal, fraction)
    rand = random_fraction_mask(sal.shape, fraction, rng)
    assert top.shape == rand.shape == sal.shape
    assert (top.reshape(n, -1).sum(axis=1) == k).all() and (rand.reshape(n, -1).sum(axis=1) == k).all()
    flat, mask = sal.reshape(n, -1), top.reshape(n, -1)
    for i in range(n):  # the top mask holds the k largest components
        if 0 < k < flat.shape[1]:
            assert flat[i][mask[i]].min() >= flat[i][~mask[i]].max()


def test_apply_mask_writes_the_mask_value_only_where_masked():
    obs = np.full((2, 7, 7, 3), 5, dtype=np.uint8)
    mask = random_fraction_mask(obs.shape, 0.2, np.random.default_rng(0))
    out = apply_mask(obs, mask, 0)
    assert out.dtype == np.uint8 and (obs == 5).all()  # a copy
    assert ((out == 0) == mask).all()
    assert (out == 0).reshape(2, -1).sum(axis=1).tolist() == [29, 29]


def test_random_masks_are_seeded_and_differ_between_frames():
    a = random_fraction_mask((4, 7, 7, 3), 0.2, np.random.default_rng(3))
    b = random_fraction_mask((4, 7, 7, 3), 0.2, np.random.default_rng(3))
    assert np.array_equal(a, b) and not np.array_equal(a[0], a[1])


def test_unseen_mask_never_turns_a_locked_door_into_an_open_red_one():
    from minigrid.core.constants import COLOR_TO_IDX, OBJECT_TO_IDX, STATE_TO_IDX

    from synth.saliency.core import mask_fill

    door = [OBJECT_TO_IDX["door"], COLOR_TO_IDX["yellow"], STATE_TO_IDX["locked"]]
    obs = np.tile(np.array(door, dtype=np.uint8), (1, 7, 7, 1))
    mask = np.zeros(obs.shape, bool)
    mask[0, 3, 3, 1:] = True  # the colour and state of one door cell
    zero = apply_mask(obs, mask, mask_fill(0, obs.shape[1:]))[0, 3, 3]
    assert zero.tolist() == [OBJECT_TO_IDX["door"], COLOR_TO_IDX["red"], STATE_TO_IDX["open"]]  # the bug
    unseen = apply_mask(obs, mask, mask_fill("unseen", obs.shape[1:]))[0, 3, 3]
    assert unseen[1] not in COLOR_TO_IDX.values() and unseen[2] not in STATE_TO_IDX.values()
    whole = apply_mask(obs, np.ones(obs.shape, bool), mask_fill("unseen", obs.shape[1:]))
    assert (whole[..., 0] == OBJECT_TO_IDX["unseen"]).all()
    with pytest.raises(ValueError, match="integer or 'unseen'"):
        mask_fill("hidden", obs.shape[1:])
