"""Call traces, unit-local buffers, call-level transitions and the trace metrics.

The metrics are pure functions over what an episode produced, so they can be checked on
hand-made sequences:

* usage share of unit i: fraction of environment steps whose action unit i chose;
* usage entropy: ``H(usage) = -sum_i p_i log p_i`` (natural log);
* collapse score: ``1 - H(usage) / log K`` over the K specialists; 0 when every
  specialist acts equally often, 1 when one does everything;
* switch rate: changes of the acting unit between consecutive steps of an episode, per step;
* forced-return percentage: share of finished non-root invocations that were force-returned
  at ``k_max`` (invocations cut by the episode's end are left out).
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np


@dataclass
class CallRecord:
    """One invocation of a unit.

    Attributes:
        unit: The invoked unit.
        caller: Its caller (None for the root).
        depth: Stack depth (root 0).
        start_step / end_step: Environment step at which it started and ended.
        duration: Environment steps it lasted (callees included).
        reward: Undiscounted reward accrued while it was on the stack.
        ended: ``returned``, ``forced`` (at k_max), ``episode_end`` or ``depth_limit``.
        effect_achieved: Flag it returned with, if any.
        refused_returns: Early Returns refused by k_min.
        depth_limited: Delegations refused by the depth limit (``on_depth_limit="return"``).
        router_probs: The caller's routing distribution when it chose this unit, if known.
    """

    unit: str
    caller: str | None
    depth: int
    start_step: int
    end_step: int | None = None
    duration: int = 0
    reward: float = 0.0
    ended: str | None = None
    effect_achieved: bool | None = None
    refused_returns: int = 0
    depth_limited: int = 0
    router_probs: list[float] | None = None

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass
class CallTransition:
    """A call-level (macro) transition for the caller: (s_call, callee, r, done, s_return, dt).

    ``reward`` is discounted within the call, ``sum_{i<dt} gamma^i r_{t+i}``, so the caller's
    update bootstraps with ``gamma**dt``.
    """

    caller: str
    callee: str
    s_call: Any
    reward: float
    done: bool
    s_return: Any
    dt: int
    truncated: bool = False
    ended: str = "returned"
    start_step: int = 0


@dataclass
class UnitBuffer:
    """Environment transitions recorded while one unit was acting."""

    obs: list[Any] = field(default_factory=list)
    actions: list[Any] = field(default_factory=list)
    rewards: list[float] = field(default_factory=list)
    next_obs: list[Any] = field(default_factory=list)
    terminated: list[bool] = field(default_factory=list)
    truncated: list[bool] = field(default_factory=list)
    steps: list[int] = field(default_factory=list)

    def add(self, obs, action, reward, next_obs, terminated, truncated, step) -> None:
        self.obs.append(obs)
        self.actions.append(action)
        self.rewards.append(float(reward))
        self.next_obs.append(next_obs)
        self.terminated.append(bool(terminated))
        self.truncated.append(bool(truncated))
        self.steps.append(int(step))

    def __len__(self) -> int:
        return len(self.actions)


def usage_shares(acting: Iterable[str], units: Sequence[str]) -> dict[str, float]:
    """Fraction of steps each unit acted.

    >>> usage_shares(["a", "a", "b", "a"], ["a", "b", "c"])
    {'a': 0.75, 'b': 0.25, 'c': 0.0}
    """
    counts = Counter(acting)
    total = sum(counts[u] for u in units)
    return {u: (counts[u] / total if total else 0.0) for u in units}


def usage_entropy(shares: dict[str, float] | Sequence[float]) -> float:
    """Shannon entropy (nats) of a usage distribution.

    >>> round(usage_entropy([0.5, 0.5]), 4)
    0.6931
    """
    p = np.asarray(list(shares.values()) if isinstance(shares, dict) else shares, dtype=np.float64)
    p = p[p > 0]
    return float(-(p * np.log(p)).sum()) if p.size else 0.0


def collapse_score(shares: dict[str, float] | Sequence[float]) -> float:
    """``1 - H(usage) / log K``: 0 for uniform use of all K units, 1 for a single unit.

    >>> collapse_score([1.0, 0.0])
    1.0
    >>> collapse_score([0.5, 0.5])
    0.0
    """
    k = len(shares)
    if k < 2:
        return 1.0
    return float(1.0 - usage_entropy(shares) / math.log(k))


def switch_count(acting: Sequence[str]) -> int:
    """Changes of the acting unit between consecutive steps.

    >>> switch_count(["a", "a", "b", "b", "a"])
    2
    """
    return sum(1 for x, y in zip(acting, acting[1:]) if x != y)


def switch_rate(episodes: Iterable[Sequence[str]]) -> float:
    """Switches per environment step over several episodes (never across an episode end)."""
    switches = steps = 0
    for acting in episodes:
        switches += switch_count(acting)
        steps += len(acting)
    return switches / steps if steps else 0.0


def call_durations(records: Iterable[CallRecord], units: Iterable[str] | None = None) -> np.ndarray:
    """Durations of the non-root invocations (optionally of some units only)."""
    keep = set(units) if units is not None else None
    return np.asarray([r.duration for r in records
                       if r.caller is not None and (keep is None or r.unit in keep)], dtype=np.int64)


def forced_return_pct(records: Iterable[CallRecord]) -> float:
    """Percentage of finished non-root invocations that were force-returned."""
    finished = [r for r in records if r.caller is not None and r.ended in ("returned", "forced", "depth_limit")]
    if not finished:
        return 0.0
    return 100.0 * sum(r.ended == "forced" for r in finished) / len(finished)


def decision_entropy(records: Iterable[CallRecord]) -> float:
    """Mean entropy (nats) of the routing distributions behind each call, 0 if none known."""
    values = [usage_entropy(r.router_probs) for r in records if r.router_probs]
    return float(np.mean(values)) if values else 0.0


def trace_metrics(episodes: Sequence[Any], units: Sequence[str]) -> dict[str, Any]:
    """Headline metrics over executed episodes (:class:`EpisodeResult` objects).

    Args:
        episodes: Results of :meth:`Executor.run_episode`.
        units: The units whose usage is measured (e.g. the K specialists).
    """
    acting = [a for ep in episodes for a in ep.acting]
    records = [r for ep in episodes for r in ep.trace]
    shares = usage_shares(acting, units)
    durations = call_durations(records, units)
    returns = np.asarray([ep.total_return for ep in episodes], dtype=np.float64)
    return {
        "episodes": len(episodes),
        "return_mean": float(returns.mean()) if len(returns) else 0.0,
        "success_rate": float(np.mean([ep.success for ep in episodes])) if episodes else 0.0,
        "length_mean": float(np.mean([ep.length for ep in episodes])) if episodes else 0.0,
        "usage": shares,
        "usage_entropy": usage_entropy(shares),
        "collapse": collapse_score(shares),
        "switch_rate": switch_rate([ep.acting for ep in episodes]),
        "call_duration_mean": float(durations.mean()) if durations.size else 0.0,
        "forced_return_pct": forced_return_pct(records),
        "decision_entropy": decision_entropy(records),
    }


def format_metrics(m: dict[str, Any]) -> str:
    """The routing-behaviour part of :func:`trace_metrics` as two readable lines."""
    usage = ", ".join(f"{u} {p:.0%}" for u, p in m["usage"].items())
    return (f"usage: {usage}; usage entropy {m['usage_entropy']:.3f}, collapse {m['collapse']:.3f}, "
            f"decision entropy {m['decision_entropy']:.3f}\n"
            f"switch rate {m['switch_rate']:.3f}/step, mean call {m['call_duration_mean']:.1f} steps, "
            f"forced returns {m['forced_return_pct']:.1f}%")


def format_trace(records: Sequence[CallRecord]) -> str:
    """The call trace as an indented, human-readable table."""
    lines = [f"{'step':>9}  {'dur':>4}  {'reward':>7}  {'ended':<11}  call"]
    for r in records:
        span = f"{r.start_step}-{r.end_step}"
        tag = "  (effect achieved)" if r.effect_achieved else ""
        lines.append(f"{span:>9}  {r.duration:>4}  {r.reward:>7.3f}  {str(r.ended):<11}  "
                     f"{'  ' * r.depth}{r.unit}{'' if r.caller is None else ' <- ' + r.caller}{tag}")
    return "\n".join(lines)


#: Microseconds per environment step in an exported trace: one step shows as one millisecond.
TRACE_US_PER_STEP = 1000

_RETURN_KIND = {"returned": "voluntary", "forced": "forced", "depth_limit": "forced", "episode_end": "episode_end"}


def chrome_trace(episodes: Sequence[dict[str, Any]], name: str = "synth call traces") -> dict[str, Any]:
    """Call traces (``traces.json`` records) as Chrome trace-event JSON, for Perfetto or chrome://tracing.

    Each call is a complete (``"ph": "X"``) event on the track (``tid``) of its episode, from its
    start step for its duration (one environment step is :data:`TRACE_US_PER_STEP` microseconds),
    so callees nest under their callers; ``args`` hold the unit, caller, depth, reward, how it
    ended and whether its return was ``voluntary`` or ``forced`` (at ``k_max`` or the depth limit).

    Args:
        episodes: ``[{"episode": i, "calls": [CallRecord.to_dict(), ...]}, ...]``.
        name: The process name shown above the tracks.

    >>> t = chrome_trace([{"episode": 0, "calls": [{"unit": "router", "caller": None, "depth": 0,
    ...     "start_step": 0, "duration": 3, "ended": "episode_end"}]}])
    >>> [(e["ph"], e["name"], e["ts"], e["dur"], e["tid"]) for e in t["traceEvents"] if e["ph"] == "X"]
    [('X', 'router', 0, 3000, 0)]
    """
    events: list[dict[str, Any]] = [{"ph": "M", "name": "process_name", "pid": 1, "tid": 0, "args": {"name": name}}]
    calls = []
    for ep in episodes:
        tid = int(ep.get("episode", len(events)))
        events.append({"ph": "M", "name": "thread_name", "pid": 1, "tid": tid, "args": {"name": f"episode {tid}"}})
        events.append({"ph": "M", "name": "thread_sort_index", "pid": 1, "tid": tid, "args": {"sort_index": tid}})
        for c in ep.get("calls", []):
            ended = c.get("ended") or "open"
            calls.append({
                "name": c["unit"], "cat": f"depth{c['depth']}", "ph": "X", "pid": 1, "tid": tid,
                "ts": int(c["start_step"]) * TRACE_US_PER_STEP, "dur": int(c.get("duration", 0)) * TRACE_US_PER_STEP,
                "args": {"unit": c["unit"], "caller": c.get("caller"), "depth": c["depth"],
                         "start_step": c["start_step"], "steps": c.get("duration", 0), "reward": c.get("reward", 0.0),
                         "ended": ended, "return": _RETURN_KIND.get(ended, ended),
                         "refused_returns": c.get("refused_returns", 0)},
            })
    calls.sort(key=lambda e: (e["tid"], e["ts"], -e["dur"], e["args"]["depth"]))  # a caller before its callees
    return {"traceEvents": events + calls, "displayTimeUnit": "ms",
            "otherData": {"source": "synth", "time_unit": f"1 environment step = {TRACE_US_PER_STEP} us"}}
