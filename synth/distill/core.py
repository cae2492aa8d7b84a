"""Distillation maths: KL to the teacher per regime, router cross-entropy (the student's executable
graph is :func:`synth.ppo.pools.student_graph`).

Weighting ("inverse frequency", so rare regimes count): every specialist receives the same
number of gradient steps, drawing minibatches from its own regime's frames ``D_k`` (with
replacement when ``D_k`` is small), so a regime holding 3% of the frames is trained as much as
one holding 50%. The router's cross-entropy weights class ``k`` by ``N / (K * N_k)``.
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F

from synth import numerics
from synth.nets.policy import PolicyNet, RouterNet


def kl_teacher_student(teacher_probs: torch.Tensor, student_logits: torch.Tensor,
                       weights: torch.Tensor | None = None) -> torch.Tensor:
    """Mean (optionally weighted) ``KL(pi_T || pi_S)`` over a batch.

    >>> p = torch.tensor([[0.5, 0.5]]); float(kl_teacher_student(p, torch.zeros(1, 2)))
    0.0
    """
    log_p = torch.log(teacher_probs.clamp_min(1e-8))
    kl = (teacher_probs * (log_p - F.log_softmax(student_logits, dim=-1))).sum(-1)
    if weights is None:
        return kl.mean()
    return (kl * weights).sum() / weights.sum()


def inverse_frequency_weights(labels: np.ndarray, k: int) -> np.ndarray:
    """Class weights ``N / (K * N_k)`` (0 for an empty class).

    >>> inverse_frequency_weights(np.array([0, 0, 0, 1]), 2).tolist()
    [0.6666666666666666, 2.0]
    """
    counts = np.bincount(labels, minlength=k).astype(np.float64)
    return np.where(counts > 0, len(labels) / (k * np.maximum(counts, 1)), 0.0)


def _batches(n: int, batch: int, steps: int, rng: np.random.Generator):
    for _ in range(steps):
        yield rng.integers(0, n, size=min(batch, n) if n >= batch else batch)


def _fit(net: torch.nn.Module, n: int, loss_of, steps: int, batch_size: int, lr: float, seed: int,
         progress=None) -> list[float]:
    """Adam on ``loss_of(index_tensor)`` over ``steps`` minibatches drawn uniformly with replacement."""
    rng = np.random.default_rng(seed)
    torch.manual_seed(seed)
    opt = numerics.adam(net.parameters(), lr=lr)
    losses = []
    for idx in _batches(n, batch_size, steps, rng):
        loss = loss_of(torch.as_tensor(idx))
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(loss.item())
        if progress is not None:
            progress.update(1)
    return losses


def distill_policy(net: PolicyNet, obs: np.ndarray, teacher_probs: np.ndarray, steps: int,
                   batch_size: int, lr: float, seed: int, progress=None) -> list[float]:
    """Train ``net`` to minimise KL(pi_T || pi) on ``(obs, teacher_probs)``; return the loss curve."""
    if len(obs) == 0:
        return []
    x_all = torch.as_tensor(obs)
    p_all = torch.as_tensor(teacher_probs, dtype=torch.float32)
    return _fit(net, len(obs), lambda i: kl_teacher_student(p_all[i], net(x_all[i])), steps, batch_size, lr,
                seed, progress)


def train_router(net: RouterNet, obs: np.ndarray, labels: np.ndarray, k: int, steps: int,
                 batch_size: int, lr: float, seed: int, progress=None) -> list[float]:
    """Cross-entropy of the router on the smoothed regime labels, inverse-frequency weighted."""
    weight = torch.as_tensor(inverse_frequency_weights(labels, k), dtype=torch.float32)
    x_all, y_all = torch.as_tensor(obs), torch.as_tensor(labels, dtype=torch.long)
    return _fit(net, len(obs), lambda i: F.cross_entropy(net(x_all[i]), y_all[i], weight=weight), steps,
                batch_size, lr, seed, progress)


@torch.no_grad()
def mean_kl(net: PolicyNet, obs: np.ndarray, teacher_probs: np.ndarray, batch: int = 8192) -> float:
    """Mean KL(pi_T || pi) over a whole dataset (0 for an empty one)."""
    if len(obs) == 0:
        return 0.0
    total = 0.0
    for i in range(0, len(obs), batch):
        p = torch.as_tensor(teacher_probs[i:i + batch], dtype=torch.float32)
        total += float(kl_teacher_student(p, net(torch.as_tensor(obs[i:i + batch])))) * len(p)
    return total / len(obs)


@torch.no_grad()
def router_accuracy(net: RouterNet, obs: np.ndarray, labels: np.ndarray, batch: int = 8192) -> float:
    """Share of frames whose argmax routing equals the regime label."""
    hits = 0
    for i in range(0, len(obs), batch):
        hits += int((net(torch.as_tensor(obs[i:i + batch])).argmax(-1).numpy() == labels[i:i + batch]).sum())
    return hits / max(len(obs), 1)


