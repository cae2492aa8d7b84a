"""The policy-graph formalism: units, graphs, the executor, call traces and their metrics."""

from synth.graph.executor import EpisodeResult, Executor, Session
from synth.graph.graph import (
    RETURN,
    CallableUnit,
    CallContext,
    Commitment,
    Delegate,
    PolicyGraph,
    Return,
    RouterUnit,
    SB3Unit,
    TorchUnit,
    Unit,
    as_unit,
    two_level_graph,
)
from synth.graph.trace import (
    CallRecord,
    CallTransition,
    UnitBuffer,
    call_durations,
    collapse_score,
    decision_entropy,
    forced_return_pct,
    format_metrics,
    format_trace,
    switch_count,
    switch_rate,
    trace_metrics,
    usage_entropy,
    usage_shares,
)

__all__ = [
    "RETURN", "CallContext", "CallRecord", "CallTransition", "CallableUnit", "Commitment",
    "Delegate", "EpisodeResult", "Executor", "PolicyGraph", "Return", "RouterUnit", "SB3Unit",
    "Session", "TorchUnit", "Unit", "UnitBuffer", "as_unit", "call_durations", "collapse_score",
    "decision_entropy", "forced_return_pct", "format_metrics", "format_trace", "switch_count", "switch_rate",
    "trace_metrics", "two_level_graph", "usage_entropy", "usage_shares",
]
