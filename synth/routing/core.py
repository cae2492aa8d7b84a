"""The maths of route 2 (Section 5.7), as pure functions on arrays and modules.

* :func:`usage_penalty`: the usage-threshold anti-collapse penalty on the router's action
  distribution (minimum usage 0.10, maximum 0.40, underuse weight 5.0, overuse weight 10.0,
  coefficient 5.0);
* :func:`switch_penalties`: the optional switching penalty at delegation boundaries;
* :func:`mixture_log_probs`, :func:`top_k_weights` and :class:`MixturePolicy`: the soft MoE
  comparator ``pi_mix(a|s) = sum_i w_i(s) pi_i(a|s)``, ``w = softmax(g(s))``, and its soft
  top-k variant that evaluates only the k highest-weighted units, with weights renormalised
  over them;
* :class:`ForwardCounter`: forward passes counted as module calls (rows through each
  module), not estimated.

Hard routing itself is the shared graph trainer (:class:`synth.finetune.trainer.GraphPPO`)
with :func:`usage_penalty` as its extra router loss.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn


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


def mixture_log_probs(log_weights: torch.Tensor, unit_logits: torch.Tensor) -> torch.Tensor:
    """``log pi_mix(a|s) = log sum_i w_i pi_i(a|s)`` for ``(N, K)`` log-weights and ``(N, K, A)`` logits.

    >>> lp = mixture_log_probs(torch.log(torch.tensor([[0.5, 0.5]])), torch.tensor([[[0.0, -1e9], [-1e9, 0.0]]]))
    >>> [round(p, 3) for p in lp.exp()[0].tolist()]
    [0.5, 0.5]
    """
    return torch.logsumexp(log_weights[..., None] + F.log_softmax(unit_logits, dim=-1), dim=1)


def top_k_weights(router_logits: torch.Tensor, k: int) -> tuple[torch.Tensor, torch.Tensor]:
    """The ``k`` highest-scored units of each row and their weights renormalised over them.

    Returns:
        ``(indices (N, k), log_weights (N, k))`` with ``log_weights = log_softmax`` of the top-k logits.

    >>> idx, lw = top_k_weights(torch.tensor([[0.0, 2.0, 1.0]]), 2)
    >>> idx.tolist(), [round(w, 3) for w in lw.exp()[0].tolist()]
    ([[1, 2]], [0.731, 0.269])
    """
    top, idx = router_logits.topk(k, dim=-1)
    return idx, F.log_softmax(top, dim=-1)


class MixturePolicy(nn.Module):
    """Router + K units combined per step: soft MoE (``top_k=None``) or soft top-k.

    ``logits_and_value(obs)`` returns ``(log pi_mix, V)`` with ``V = sum_i w_i V_i``, the interface
    of a single policy unit, so the shared trainer trains router and units end to end with PPO as
    one module (``log_softmax(log pi_mix) = log pi_mix``). Top-k forwards each unit only on the
    rows where it is among the k chosen; the router runs on every row.

    Args:
        router: Module with ``forward(obs) -> (N, K)`` routing logits.
        units: K modules with ``logits_and_value(obs) -> ((N, A) logits, (N,) values)``.
        top_k: Number of units evaluated per step, or None for all of them.
    """

    def __init__(self, router: nn.Module, units: Sequence[nn.Module], top_k: int | None = None):
        super().__init__()
        if top_k is not None and not 1 <= top_k <= len(units):
            raise ValueError(f"top_k: expected 1..{len(units)} (the number of units), got {top_k}")
        self.router = router
        self.units = nn.ModuleList(units)
        self.top_k = top_k

    def weights(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``(indices (N, k), log_weights (N, k))`` of the units mixed at each row (all K for soft MoE)."""
        logits = self.router(obs)
        if self.top_k is None:
            idx = torch.arange(logits.shape[1]).expand(len(logits), -1)
            return idx, F.log_softmax(logits, dim=-1)
        return top_k_weights(logits, self.top_k)

    def mix(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """``(log pi_mix, value, indices, log_weights)``: each unit forwarded once, on its rows only."""
        idx, log_w = self.weights(obs)
        n, k = idx.shape
        logp = values = None
        for unit_i, unit in enumerate(self.units):
            rows, slot = (idx == unit_i).nonzero(as_tuple=True)
            if len(rows) == 0:
                continue
            logits, value = unit.logits_and_value(obs[rows])
            if logp is None:
                logp = logits.new_zeros((n, k, logits.shape[1]))
                values = logits.new_zeros((n, k))
            logp = logp.index_put((rows, slot), F.log_softmax(logits, dim=-1))
            values = values.index_put((rows, slot), value)
        mixed = torch.logsumexp(log_w[..., None] + logp, dim=1)
        return mixed, (log_w.exp() * values).sum(1), idx, log_w

    def forward_rows(self, n: int) -> tuple[int, int]:
        """``(unit rows, router rows)`` of a forward on ``n`` observations: every row through the
        router and through ``top_k`` units (all K for soft MoE), as :class:`ForwardCounter` counts them.

        >>> MixturePolicy(nn.Linear(2, 3), [nn.Linear(2, 2)] * 3, top_k=2).forward_rows(5)
        (10, 5)
        """
        return n * (self.top_k or len(self.units)), n

    def logits_and_value(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        mixed, value, _, _ = self.mix(obs)
        return mixed, value

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.mix(obs)[0]


class ForwardCounter:
    """Counts the rows each named module is called on (forward hooks), while :attr:`active`.

    >>> net = nn.Linear(2, 1)
    >>> with ForwardCounter({"unit": net}) as fc:
    ...     _ = net(torch.zeros(3, 2))
    >>> fc.rows["unit"]
    3
    """

    def __init__(self, modules: Mapping[str, nn.Module | Sequence[nn.Module]]):
        self.rows = {name: 0 for name in modules}
        self.active = True
        self._handles = []
        for name, mods in modules.items():
            for module in (mods if isinstance(mods, (list, tuple, nn.ModuleList)) else [mods]):
                self._handles.append(module.register_forward_hook(self._hook(name)))

    def _hook(self, name: str):
        def count(module, args, output):
            if self.active:
                self.rows[name] += int(args[0].shape[0])
        return count

    def per_step(self, steps: int) -> dict[str, float]:
        """Rows per environment step of each module group."""
        return {name: rows / steps if steps else 0.0 for name, rows in self.rows.items()}

    def close(self) -> None:
        for handle in self._handles:
            handle.remove()
        self._handles.clear()

    def __enter__(self) -> ForwardCounter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def param_count(modules: Sequence[nn.Module]) -> int:
    """Trainable parameters of several modules together (a parameter shared by two counts once)."""
    seen = {id(p): p for m in modules for p in m.parameters() if p.requires_grad}
    return sum(p.numel() for p in seen.values())


def encoders(modules: Sequence[nn.Module]) -> list[nn.Module]:
    """The module each network runs on every call (its ``encoder`` if it has one), for counting:
    ``logits_and_value`` calls the encoder, not ``forward``."""
    return [getattr(m, "encoder", m) for m in modules]


def dominant_units(log_weights: torch.Tensor, indices: torch.Tensor) -> torch.Tensor:
    """The highest-weighted unit of each row of a mixture (its "responsible" unit).

    >>> dominant_units(torch.log(torch.tensor([[0.2, 0.8]])), torch.tensor([[4, 1]])).tolist()
    [1]
    """
    return indices.gather(1, log_weights.argmax(1, keepdim=True)).squeeze(1)


def fit_router(router: nn.Module, obs: torch.Tensor, targets: torch.Tensor, epochs: int, batch_size: int,
               learning_rate: float, seed: int) -> float:
    """Train ``router`` by cross-entropy to pick ``targets`` at ``obs``; returns the final accuracy."""
    gen = torch.Generator().manual_seed(seed)
    opt = torch.optim.Adam(router.parameters(), lr=learning_rate, eps=1e-5)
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
