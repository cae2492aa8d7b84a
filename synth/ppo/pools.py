"""A router over a pool of units, and how the pool is combined: hard routing as an executable policy
graph, the soft mixture of experts and its soft top-k variant, and forward passes counted.

* :func:`student_graph` and :func:`hard_graph`: a router net and its unit nets as a policy graph
  with fixed commitment ``k_min = k_max = H``, or with learned returns (each unit's "return now"
  head, :class:`~synth.graph.returning.ReturnHeadUnit`);
* :func:`mixture_log_probs`, :func:`top_k_weights` and :class:`MixturePolicy`: the soft MoE
  comparator ``pi_mix(a|s) = sum_i w_i(s) pi_i(a|s)``, ``w = softmax(g(s))``, and its soft
  top-k variant that evaluates only the k highest-weighted units, with weights renormalised
  over them;
* :class:`RoutedPolicy`: a router, its units and the method that combines them, as a `route` run
  stores them (:func:`load_routed`);
* :class:`ForwardCounter`: forward passes counted as module calls (rows through each module), not
  estimated.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from synth.artifacts import load_state_dict
from synth.errors import ArtifactError
from synth.graph import PolicyGraph, RouterUnit, TorchUnit, two_level_graph
from synth.graph.returning import ReturnHeadUnit, returning_graph
from synth.nets.policy import PolicyNet, RouterNet, stackable, stacked_logits_and_values
from synth.nets.student import load_student
from synth.ppo.infer import hooked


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

    Soft MoE forwards its K units as one stacked call where they are conv :class:`PolicyNet` nets of one
    shape (:func:`~synth.nets.policy.stacked_logits_and_values`), unless ``batched`` is False or a
    forward hook watches them (a :class:`ForwardCounter` then sees each unit's own call).

    Args:
        router: Module with ``forward(obs) -> (N, K)`` routing logits.
        units: K modules with ``logits_and_value(obs) -> ((N, A) logits, (N,) values)``.
        top_k: Number of units evaluated per step, or None for all of them.
        batched: Soft MoE's stacked forward of the units where they allow it (False: one call per unit).
    """

    def __init__(self, router: nn.Module, units: Sequence[nn.Module], top_k: int | None = None,
                 batched: bool = True):
        super().__init__()
        if top_k is not None and not 1 <= top_k <= len(units):
            raise ValueError(f"top_k: expected 1..{len(units)} (the number of units), got {top_k}")
        self.router = router
        self.units = nn.ModuleList(units)
        self.top_k = top_k
        self.batched = batched and top_k is None and stackable(units)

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
        if self.batched and not hooked(self.units):  # soft MoE: every unit on every row, one call
            logits, values = stacked_logits_and_values(self.units, obs)
            mixed = torch.logsumexp(log_w[..., None] + F.log_softmax(logits, dim=-1), dim=1)
            return mixed, (log_w.exp() * values).sum(1), idx, log_w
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


def student_graph(router: RouterNet, specialists: Sequence[PolicyNet], horizon: int, greedy: bool,
                  seed: int = 0) -> PolicyGraph:
    """The flat student graph: router + K specialists with ``k_min = k_max = H``."""
    rng = np.random.default_rng(seed)
    names = [f"s{i}" for i in range(len(specialists))]

    def scorer(obs, ctx):
        with torch.no_grad():
            return router(torch.as_tensor(np.asarray(obs))[None]).squeeze(0).numpy()

    units = {name: TorchUnit(net, greedy=greedy, preprocess=lambda o: torch.as_tensor(np.asarray(o)), rng=rng)
             for name, net in zip(names, specialists)}
    return two_level_graph(RouterUnit(names, scorer, greedy=greedy, rng=rng), units, horizon=horizon)


#: The units' "return now" heads of a run trained with learned returns (k_min < k_max), beside ``student.pt``.
RETURN_HEADS_FILE = "return_heads.pt"


@dataclass
class RoutedPolicy:
    """A router and its K units, and how they are combined."""

    router: RouterNet
    units: list[PolicyNet]
    method: str
    horizon: int
    top_k: int | None
    meta: dict = field(default_factory=dict)
    #: One linear "return now" head per unit on its encoder features (learned returns), else None.
    return_heads: list[torch.nn.Linear] | None = None

    @property
    def k_min(self) -> int:
        """Commitment's lower bound: ``horizon`` (fixed commitment) unless trained with learned returns."""
        return int(self.meta.get("k_min") or self.horizon)

    @property
    def mixture(self) -> MixturePolicy:
        return MixturePolicy(self.router, self.units, self.top_k if self.method == "topk" else None)

    @property
    def params(self) -> int:
        return param_count([self.router, *self.units])


def load_routed(run) -> RoutedPolicy:
    """The routed policy of a `route` run (with its units' return heads where it learned returns)."""
    router, units, meta = load_student(run)
    return RoutedPolicy(router, units, meta.get("method", "hard"), meta["horizon"], meta.get("top_k"), meta,
                        load_return_heads(run, units, meta))


def load_return_heads(run, units: list[PolicyNet], meta: dict) -> list[torch.nn.Linear] | None:
    """The return heads of a student trained with ``k_min < horizon`` (``return_heads.pt``), else None."""
    if int(meta.get("k_min") or meta["horizon"]) >= meta["horizon"]:
        return None
    heads = [torch.nn.Linear(net.encoder.out_dim, 1) for net in units]
    try:
        torch.nn.ModuleList(heads).load_state_dict(load_state_dict(run.file(RETURN_HEADS_FILE)))
    except (ArtifactError, KeyError, RuntimeError) as exc:
        raise ArtifactError(f"{run.path}: trained with learned returns (k_min={meta['k_min']} < "
                            f"H={meta['horizon']}) but its return heads cannot be read: {exc}") from exc
    return heads


def hard_graph(router: RouterNet, units: list[PolicyNet], horizon: int, greedy: bool, seed: int,
               return_heads: list[torch.nn.Linear] | None = None, k_min: int | None = None) -> PolicyGraph:
    """The executable hard-routing graph: ``k_min = k_max = H`` (:func:`student_graph`), or with
    ``return_heads`` each unit a :class:`ReturnHeadUnit` bounded ``(k_min, H)`` that acts and decides
    its return from one forward of its encoder."""
    if return_heads is None:
        return student_graph(router, units, horizon, greedy, seed)
    if len(return_heads) != len(units):
        raise ArtifactError(f"{len(return_heads)} return heads for {len(units)} units")
    rng = np.random.default_rng(seed)
    names = [f"s{i}" for i in range(len(units))]

    def scorer(obs, ctx):
        with torch.no_grad():
            return router(torch.as_tensor(np.asarray(obs))[None]).squeeze(0).numpy()

    def heads_of(net: PolicyNet, head: torch.nn.Linear):
        @torch.no_grad()
        def heads(obs):
            h = net.encoder(torch.as_tensor(np.asarray(obs))[None])
            return net.pi(h)[0].numpy(), float(head(h)[0, 0])
        return heads

    units_ = {name: ReturnHeadUnit(heads_of(net, head), greedy=greedy, rng=rng)
              for name, net, head in zip(names, units, return_heads)}
    return returning_graph(RouterUnit(names, scorer, greedy=greedy, rng=rng), units_, k_min or horizon, horizon)


def counter_for(router, units) -> ForwardCounter:
    """Forward rows of the units together (``expert``) and of the router (``router``)."""
    return ForwardCounter({"expert": encoders(units), "router": encoders([router])})
