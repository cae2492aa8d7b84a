"""The maths of route 2 (Section 5.7), as pure functions on arrays and modules.

* :func:`usage_penalty`: the usage-threshold anti-collapse penalty on the router's action
  distribution (minimum usage 0.10, maximum 0.40, underuse weight 5.0, overuse weight 10.0,
  coefficient 5.0);
* :func:`switch_penalties`: the optional switching penalty at delegation boundaries;
* :func:`fit_router`: a router fitted to labels (``route_distill``).

The soft MoE and soft top-k comparators and the forward counter are the trainer room's
(:mod:`synth.ppo.pools`): hard routing itself is the shared graph trainer
(:class:`synth.ppo.trainer.GraphPPO`) with :func:`usage_penalty` as its extra router loss.
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from synth import numerics


def usage_penalty(usage: torch.Tensor, min_usage: float = 0.10, max_usage: float = 0.40,
                  underuse_weight: float = 5.0, overuse_weight: float = 10.0, coef: float = 5.0) -> torch.Tensor:
    """Usage-threshold anti-collapse penalty (Section 5.7, "Training objectives and anti-collapse").

    ``coef * sum_i (underuse_weight * max(0, min_usage - u_i) + overuse_weight * max(0, u_i - max_usage))``:
    zero while every unit's usage ``u_i`` lies in ``[min_usage, max_usage]``, linear in the
    violation outside (a hinge, so a small violation still has a gradient of the full weight).

    Args:
        usage: ``(K,)`` usage of each unit, e.g. the router's mean probabilities over a batch
            (differentiable) or the shares of calls.
        min_usage / max_usage: The band of usage that costs nothing.
        underuse_weight / overuse_weight: Weight per unit of usage below / above the band.
        coef: Overall coefficient (the ablated ``lambda_ac``; 0 turns the penalty off).

    >>> round(usage_penalty(torch.tensor([0.05, 0.45, 0.2, 0.3])).item(), 4)  # 5 * (5*.05 + 10*.05)
    3.75
    """
    under = (min_usage - usage).clamp_min(0.0)
    over = (usage - max_usage).clamp_min(0.0)
    return coef * (underuse_weight * under + overuse_weight * over).sum()


def usage_router_loss(min_usage: float = 0.10, max_usage: float = 0.40, underuse_weight: float = 5.0,
                      overuse_weight: float = 10.0, coef: float = 5.0):
    """:func:`usage_penalty` on a router minibatch's mean probabilities, as a ``router_loss(probs,
    choices)`` of the graph trainer (route 2's anti-collapse term for :class:`synth.PPO`'s hard routing).

    >>> round(usage_router_loss()(torch.tensor([[0.1, 0.9], [0.0, 1.0]]), torch.tensor([1, 1])).item(), 4)  # 5 * (5*.05 + 10*.55)
    28.75
    """
    def loss(probs: torch.Tensor, choices: torch.Tensor) -> torch.Tensor:
        return usage_penalty(probs.mean(0), min_usage, max_usage, underuse_weight, overuse_weight, coef)
    return loss


def switch_penalties(choices: np.ndarray, previous: np.ndarray, cost: float) -> np.ndarray:
    """Penalty of each call: ``cost`` where the router picked another unit than its previous call.

    Args:
        choices: Unit chosen at each call.
        previous: Unit of the call before it in the same episode, ``-1`` for an episode's first call
            (no boundary, no penalty).
        cost: Penalty per switch (subtracted from the call's reward).

    >>> switch_penalties(np.array([0, 0, 1, 2]), np.array([-1, 0, 0, 1]), 0.1).tolist()
    [0.0, 0.0, 0.1, 0.1]
    """
    choices, previous = np.asarray(choices), np.asarray(previous)
    return np.where((previous >= 0) & (choices != previous), float(cost), 0.0)


def fit_router(router: nn.Module, obs: torch.Tensor, targets: torch.Tensor, epochs: int, batch_size: int,
               learning_rate: float, seed: int) -> float:
    """Train ``router`` by cross-entropy to pick ``targets`` at ``obs``; returns the final accuracy."""
    gen = torch.Generator().manual_seed(seed)
    opt = numerics.adam(router.parameters(), lr=learning_rate, eps=1e-5)
    for _ in range(epochs):
        order = torch.randperm(len(obs), generator=gen)
        for start in range(0, len(obs), batch_size):
            idx = order[start:start + batch_size]
            loss = F.cross_entropy(router(obs[idx]), targets[idx])
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
    with torch.no_grad():
        return float((router(obs).argmax(1) == targets).float().mean())
