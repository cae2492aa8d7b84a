"""Policy graphs G = (V, E): callable units, permitted delegations and commitment bounds.

Section 5.3 of the chapter: at every step the single active unit returns exactly one of an
environment action, :class:`Delegate` to a successor along an edge, or :data:`RETURN` to its
caller. Units are plain callables, torch modules or SB3 policies, adapted by :func:`as_unit`.
"""

from __future__ import annotations

import inspect
import math
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from synth.errors import GraphError, did_you_mean


@dataclass(frozen=True)
class Delegate:
    """Routing decision: call unit ``target`` (an edge ``(u -> target)`` must exist)."""

    target: str


@dataclass(frozen=True)
class Return:
    """Routing decision: hand control back to the caller.

    Attributes:
        effect_achieved: Optional interface flag passed to the caller (Section 5.3).
    """

    effect_achieved: bool | None = None


#: The plain Return decision.
RETURN = Return()


@dataclass(frozen=True)
class CallContext:
    """The interface a unit sees at each decision (Section 5.3, "Definition").

    Attributes:
        unit: Name of the deciding unit.
        caller: Name of the unit that called it (None for the root).
        depth: Call-stack depth (root is 0).
        step: Environment steps taken so far in this invocation (by it or its callees).
        k_min: Steps before which a Return is refused.
        k_max: Steps at which the invocation is force-returned (None: unbounded).
        origin_obs: Observation at the start of the invocation (for effects, Fig. 5.5).
        memory: The unit's per-invocation memory (a dict it may mutate).
        effect_achieved: Flag the last callee returned with (None when none returned yet).
        last_callee: Name of the unit that last returned to this one.
        return_refused: True when the previous decision was a Return refused by k_min.
    """

    unit: str
    caller: str | None
    depth: int
    step: int
    k_min: int
    k_max: int | None
    origin_obs: Any = None
    memory: dict | None = None
    effect_achieved: bool | None = None
    last_callee: str | None = None
    return_refused: bool = False


class Unit:
    """A callable policy unit. Subclasses implement :meth:`_decide`.

    The public :meth:`decide` checks what the hook returns, so the executor always receives
    a well-formed decision; commitment itself is enforced by the executor.

    Attributes:
        can_act: Whether the unit may emit environment actions (routers may not).
    """

    can_act: bool = True

    def decide(self, obs: Any, ctx: CallContext) -> Any:
        """Return an environment action, a :class:`Delegate` or :data:`RETURN`."""
        decision = self._decide(obs, ctx)
        if decision is None:
            raise GraphError(f"unit {ctx.unit} returned None; expected an action, Delegate(v) or RETURN")
        if not self.can_act and not isinstance(decision, (Delegate, Return)):
            raise GraphError(f"unit {ctx.unit} cannot act but returned action {decision!r}")
        return decision

    def _decide(self, obs: Any, ctx: CallContext) -> Any:
        raise NotImplementedError

    def on_call(self, obs: Any, ctx: CallContext) -> None:
        """Hook run when an invocation starts (e.g. to reset recurrent state)."""

    def reset(self) -> None:
        """Hook run at each episode start."""


class CallableUnit(Unit):
    """Wrap ``fn(obs, ctx) -> decision`` (or ``fn(obs)``) as a unit."""

    def __init__(self, fn: Callable[..., Any], can_act: bool = True):
        self.fn = fn
        self.can_act = can_act
        try:
            self._wants_ctx = len(inspect.signature(fn).parameters) >= 2
        except (TypeError, ValueError):
            self._wants_ctx = True

    def _decide(self, obs: Any, ctx: CallContext) -> Any:
        return self.fn(obs, ctx) if self._wants_ctx else self.fn(obs)


class TorchUnit(Unit):
    """A torch module mapping a batch of observations to action logits.

    Args:
        module: ``module(obs[None]) -> logits`` of shape (1, n_actions).
        greedy: Take the argmax; otherwise sample with ``rng``.
        preprocess: Turns one observation into the module's input tensor (default: float
            tensor of the array).
        rng: Generator for sampling (seeded by the caller for reproducibility).
    """

    def __init__(self, module, greedy: bool = True, preprocess: Callable | None = None,
                 rng: np.random.Generator | None = None):
        self.module = module
        self.greedy = greedy
        self.preprocess = preprocess
        self.rng = rng or np.random.default_rng(0)

    def logits(self, obs: Any) -> np.ndarray:
        import torch

        x = self.preprocess(obs) if self.preprocess else torch.as_tensor(np.asarray(obs), dtype=torch.float32)
        with torch.no_grad():
            out = self.module(x.unsqueeze(0))
        return out.squeeze(0).cpu().numpy()

    def _decide(self, obs: Any, ctx: CallContext) -> Any:
        return sample_index(self.logits(obs), self.greedy, self.rng)


class SB3Unit(Unit):
    """A stable-baselines3 model or policy used through its ``predict``."""

    def __init__(self, model, deterministic: bool = True):
        self.model = model
        self.deterministic = deterministic

    def _decide(self, obs: Any, ctx: CallContext) -> Any:
        action, _ = self.model.predict(obs, deterministic=self.deterministic)
        return int(action) if np.ndim(action) == 0 else action


class RouterUnit(Unit):
    """A router: scores its children and delegates to one of them; never acts.

    Args:
        children: Successor names, in the order of the scorer's outputs.
        scorer: ``scorer(obs, ctx) -> logits`` over children (a torch module is wrapped).
        greedy: Take the argmax; otherwise sample.
    """

    can_act = False

    def __init__(self, children: Iterable[str], scorer: Callable[..., Any], greedy: bool = True,
                 rng: np.random.Generator | None = None):
        self.children = list(children)
        self.scorer = scorer
        self.greedy = greedy
        self.rng = rng or np.random.default_rng(0)
        self.last_probs: np.ndarray | None = None

    def _decide(self, obs: Any, ctx: CallContext) -> Any:
        logits = np.asarray(self.scorer(obs, ctx), dtype=np.float64).reshape(-1)
        if logits.shape[0] != len(self.children):
            raise GraphError(f"router {ctx.unit} scored {logits.shape[0]} children, it has {len(self.children)}")
        self.last_probs = softmax(logits)
        return Delegate(self.children[sample_index(logits, self.greedy, self.rng)])


def softmax(logits: np.ndarray) -> np.ndarray:
    """Numerically stable softmax of a 1-D array."""
    z = np.asarray(logits, dtype=np.float64)
    z = np.exp(z - z.max())
    return z / z.sum()


def sample_index(logits: np.ndarray, greedy: bool, rng: np.random.Generator) -> int:
    """Argmax, or a sample from softmax(logits)."""
    logits = np.asarray(logits, dtype=np.float64).reshape(-1)
    if greedy:
        return int(np.argmax(logits))
    return int(rng.choice(len(logits), p=softmax(logits)))


def as_unit(obj: Any) -> Unit:
    """Adapt a Unit, an SB3 model/policy, a torch module or a callable into a :class:`Unit`."""
    if isinstance(obj, Unit):
        return obj
    if hasattr(obj, "predict"):  # SB3 models and policies
        return SB3Unit(obj)
    try:
        import torch

        if isinstance(obj, torch.nn.Module):
            return TorchUnit(obj)
    except ImportError:  # torch is a dependency, but the formalism does not need it
        pass
    if callable(obj):
        return CallableUnit(obj)
    raise GraphError(f"cannot use {type(obj).__name__} as a policy unit: expected a Unit, an SB3 model, a torch module or a callable")


@dataclass(frozen=True)
class Commitment:
    """Bounds ``(k_min, k_max)`` on one invocation's duration in environment steps."""

    k_min: int = 0
    k_max: int | None = None

    def __post_init__(self):
        if self.k_min < 0:
            raise GraphError(f"k_min must be >= 0, got {self.k_min}")
        if self.k_max is not None and (self.k_max < 1 or self.k_max < self.k_min):
            raise GraphError(f"k_max must be >= max(1, k_min={self.k_min}), got {self.k_max}")

    @property
    def upper(self) -> float:
        return math.inf if self.k_max is None else self.k_max


class PolicyGraph:
    """A directed graph of policy units with a root and per-unit commitment bounds.

    Args:
        units: Unit name -> unit (anything :func:`as_unit` accepts).
        edges: Permitted delegations ``(u, v)``.
        root: The unit that starts every episode; it is never returned from.
        commitment: Unit name -> :class:`Commitment` or ``(k_min, k_max)``; default unbounded.

    Raises:
        GraphError: An edge names an unknown unit, the root is missing, or a unit can neither
            act nor delegate.

    >>> g = PolicyGraph({"a": lambda o: 0}, [], root="a")
    >>> g.successors("a")
    ()
    """

    def __init__(self, units: Mapping[str, Any], edges: Iterable[tuple[str, str]], root: str,
                 commitment: Mapping[str, Commitment | tuple[int, int | None]] | None = None):
        if not units:
            raise GraphError("a policy graph needs at least one unit")
        self.units: dict[str, Unit] = {str(k): as_unit(v) for k, v in units.items()}
        names = list(self.units)
        if root not in self.units:
            raise GraphError(f"root `{root}` is not a unit.{did_you_mean(root, names)} Units: {', '.join(names)}")
        self.root = root
        self.edges: tuple[tuple[str, str], ...] = tuple((str(u), str(v)) for u, v in edges)
        for u, v in self.edges:
            for end in (u, v):
                if end not in self.units:
                    raise GraphError(f"edge ({u} -> {v}) names unknown unit `{end}`.{did_you_mean(end, names)}")
        self._succ: dict[str, tuple[str, ...]] = {
            n: tuple(v for u, v in self.edges if u == n) for n in names
        }
        for name, unit in self.units.items():
            if not unit.can_act and not self._succ[name]:
                raise GraphError(f"unit `{name}` cannot act and has no outgoing edge: it has no way to act")
        self.commitment: dict[str, Commitment] = {n: Commitment() for n in names}
        for name, bound in (commitment or {}).items():
            if name not in self.units:
                raise GraphError(f"commitment for unknown unit `{name}`.{did_you_mean(name, names)}")
            self.commitment[name] = bound if isinstance(bound, Commitment) else Commitment(*bound)
        if isinstance(self.units[root], RouterUnit):
            missing = set(self.units[root].children) - set(self._succ[root])
            if missing:
                raise GraphError(f"router `{root}` scores children without edges: {', '.join(sorted(missing))}")

    def successors(self, unit: str) -> tuple[str, ...]:
        """Units ``unit`` may delegate to."""
        return self._succ[unit]

    def has_edge(self, u: str, v: str) -> bool:
        return v in self._succ.get(u, ())

    def reachable(self) -> set[str]:
        """Units reachable from the root along edges."""
        seen, todo = {self.root}, [self.root]
        while todo:
            for v in self._succ[todo.pop()]:
                if v not in seen:
                    seen.add(v)
                    todo.append(v)
        return seen

    def __repr__(self) -> str:
        return f"PolicyGraph(units={list(self.units)}, edges={list(self.edges)}, root={self.root!r})"


def two_level_graph(router: Any, specialists: Mapping[str, Any] | list[Any], horizon: int = 10,
                    router_name: str = "router") -> PolicyGraph:
    """The chapter's flat graph: a router delegating to K specialists with fixed horizon H.

    Each specialist runs exactly ``horizon`` steps (``k_min = k_max = H``), then control is
    force-returned to the router, which routes again.

    Args:
        router: A unit that delegates (e.g. a :class:`RouterUnit`), or
            ``scorer(obs, ctx) -> logits over specialists`` (wrapped in a RouterUnit).
        specialists: Name -> unit, or a list (named ``s0 .. s{K-1}``).
        horizon: Commitment horizon H >= 1.
    """
    if horizon < 1:
        raise GraphError(f"horizon H must be >= 1, got {horizon}")
    if not isinstance(specialists, Mapping):
        specialists = {f"s{i}": s for i, s in enumerate(specialists)}
    names = list(specialists)
    if not names:
        raise GraphError("two_level_graph needs at least one specialist")
    if not isinstance(router, Unit):
        router = RouterUnit(names, router)
    units = {router_name: router, **specialists}
    return PolicyGraph(units, [(router_name, s) for s in names], root=router_name,
                       commitment={s: Commitment(horizon, horizon) for s in names})
