"""Forwards of a stable-baselines3 actor-critic's policy that synth reads: its action logits and
probabilities, the same path as SB3's ``get_distribution`` without building a distribution."""

from __future__ import annotations

import torch


def action_logits(policy, obs: torch.Tensor) -> torch.Tensor:
    """The teacher's action logits for a batch of observations (differentiable in ``obs``).

    The same path as SB3's ``get_distribution`` (preprocess, features, actor latent, head),
    without building a distribution object.
    """
    features = policy.extract_features(obs, policy.pi_features_extractor)
    return policy.action_net(policy.mlp_extractor.forward_actor(features))


def action_probs(policy, obs: torch.Tensor) -> torch.Tensor:
    """pi_T(. | o) for a batch of observations: the softmax over the action logits."""
    return torch.softmax(action_logits(policy, obs), dim=-1)
