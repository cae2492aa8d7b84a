"""Units with a learned "return now" head: commitment ``k_min < k_max`` decided by the unit.

Section 5.7's learned returns: from ``k_min`` steps into a call a unit may hand control back to its
router; at ``k_max`` the executor force-returns it. The shared trainer
(:class:`synth.ppo.trainer.GraphPPO` with ``k_min`` below the horizon) trains a Bernoulli head
per unit on the unit's encoder features; :class:`ReturnHeadUnit` runs that head at execution time,
so a head-trained policy is evaluated with the same call-and-return semantics it was trained under.
The executor records how each call ended (``returned``: the head chose it; ``forced``: ``k_max``),
which :func:`synth.graph.trace.forced_return_pct` turns into Table 5.10's forced returns.

Kept out of ``synth.graph``'s ``__init__`` on purpose: code-aware run keys follow imports, and a
stage that never runs a return head should not re-key when this module changes.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from synth.errors import GraphError
from synth.graph.graph import RETURN, CallContext, Commitment, PolicyGraph, Unit, sample_index


def return_window(ctx: CallContext) -> bool:
    """True when a unit's own Return is allowed now: ``max(1, k_min) <= step < k_max``.

    Before ``k_min`` the executor would refuse the Return; at ``k_max`` it force-returns before the
    unit decides; a Return at step 0 (``k_min = 0``) would hand back a call that has not acted, so
    the head is first asked after one step, as in training.

    >>> return_window(CallContext("s0", "router", 1, step=4, k_min=5, k_max=10))
    False
    >>> return_window(CallContext("s0", "router", 1, step=5, k_min=5, k_max=10))
    True
    >>> return_window(CallContext("s0", "router", 1, step=0, k_min=0, k_max=10))
    False
    """
    return ctx.k_max is not None and max(1, ctx.k_min) <= ctx.step < ctx.k_max


class ReturnHeadUnit(Unit):
    """A unit that acts and, between its commitment bounds, may return on its own.

    Args:
        heads: ``heads(obs) -> (action_logits, return_logit)``: one forward of the unit on one
            observation (1-D logits over actions, a scalar logit of "return now").
        greedy: Return when ``sigmoid(return_logit) > 0.5`` and take the argmax action; otherwise
            sample both with ``rng``.
        rng: Generator for sampling (seeded by the caller).

    Attributes:
        asked / returned: Decisions where the head was consulted, and how many of them returned.
        last_return_prob: ``sigmoid(return_logit)`` at the last decision inside the window.
    """

    def __init__(self, heads: Callable[[Any], tuple[Any, Any]], greedy: bool = True,
                 rng: np.random.Generator | None = None):
        self.heads = heads
        self.greedy = greedy
        self.rng = rng or np.random.default_rng(0)
        self.asked = 0
        self.returned = 0
        self.last_return_prob: float | None = None

    def _decide(self, obs: Any, ctx: CallContext) -> Any:
        logits, return_logit = self.heads(obs)
        if return_window(ctx):
            x = float(np.asarray(return_logit).reshape(()))
            p = 1.0 / (1.0 + math.exp(-x)) if x >= 0 else math.exp(x) / (1.0 + math.exp(x))
            self.last_return_prob = p
            self.asked += 1
            if (p > 0.5) if self.greedy else (self.rng.random() < p):
                self.returned += 1
                return RETURN
        return sample_index(np.asarray(logits, np.float64), self.greedy, self.rng)


def returning_graph(router: Unit, specialists: Mapping[str, Unit], k_min: int, k_max: int,
                    router_name: str = "router") -> PolicyGraph:
    """The chapter's flat graph with learned returns: a router over K units bounded ``(k_min, k_max)``.

    Raises:
        GraphError: ``k_min`` is not in ``[1, k_max]``, or no specialist is given.
    """
    if not 1 <= k_min <= k_max:
        raise GraphError(f"learned returns need 1 <= k_min <= k_max, got k_min={k_min}, k_max={k_max}")
    if not specialists:
        raise GraphError("returning_graph needs at least one specialist")
    names = list(specialists)
    return PolicyGraph({router_name: router, **specialists}, [(router_name, s) for s in names], root=router_name,
                       commitment={s: Commitment(k_min, k_max) for s in names})


__all__ = ["ReturnHeadUnit", "return_window", "returning_graph"]
