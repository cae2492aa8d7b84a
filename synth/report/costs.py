"""What a pipeline's runs cost and what is left: seconds per unit of each stage kind, measured from the runs
a report read (and the zoo's teachers), the run time already spent at the pipeline's budgets, and the CPU hours
of the nodes not run yet. The replication section prints them beside its verdicts."""

from __future__ import annotations

import statistics
from pathlib import Path
from typing import Any

from synth.artifacts import load_json
from synth.pipeline.store import run_seconds
from synth.report.context import ReportContext
from synth.report.tables import SEEDED


def _budget(node, pipe) -> float:
    """A node's work in its stage's unit (steps, frames, episodes), read from its config."""
    c = node.config_dict
    stage = node.spec.name
    if stage == "teacher":
        return float(c["eval_episodes"] * 2) if c.get("load") else float(sum(p["steps"] for p in c["curriculum"]))
    if stage == "rollouts":
        return float(c["frames"])
    if stage in ("saliency", "regimes"):
        src = pipe.nodes[node.inputs["rollouts"]]
        return float(src.config_dict["frames"])
    if stage == "masking":
        return float(c["episodes"] * 3)
    if stage == "distill":
        return float(5 * c["specialist_steps"] + c["router_steps"])
    if stage == "monolithic":
        return float(c["steps"])
    if stage in ("finetune", "route"):
        return float(c["total_timesteps"])
    if stage == "route_evaluate":
        return float(c["episodes"])
    if stage == "evaluate":
        return float(c["episodes"] * (2 if c.get("both_modes", True) else 1))
    return 1.0


def _unit(node) -> str:
    """The unit of a node's work; route 2's steps by method (a soft MoE step forwards every unit)."""
    c = node.config_dict
    return {"teacher": "episodes" if c.get("load") else "steps", "rollouts": "frames", "saliency": "frames",
            "regimes": "frames", "masking": "episodes", "distill": "steps", "monolithic": "steps",
            "finetune": "steps", "evaluate": "episodes", "route": f"{c.get('method')} steps",
            "route_evaluate": "episodes"}.get(node.spec.name, "runs")


def per_1000(unit: str) -> bool:
    """Whether a rate in ``unit`` reads per 1000 units (steps, frames) rather than per one."""
    return unit.endswith(("steps", "frames"))


class Costs:
    """Seconds per unit of each stage kind, measured from the runs the report read (and the zoo's teachers)."""

    def __init__(self, ctx: ReportContext, full):
        self.ctx, self.full = ctx, full
        rates: dict[tuple[str, str], list[float]] = {}
        for name, run in ctx.runs.items():
            node = ctx.pipe.nodes[name]
            dur = run_seconds(run.manifest)
            if dur > 0:
                rates.setdefault((node.spec.name, _unit(node)), []).append(dur / max(_budget(node, ctx.pipe), 1.0))
        for manifest in sorted(Path(__file__).resolve().parents[2].glob("zoo/*/manifest.json")):
            m = load_json(manifest).get("metrics", {})
            if m.get("train_seconds") and m.get("total_timesteps"):
                rates.setdefault(("teacher", "steps"), []).append(m["train_seconds"] / m["total_timesteps"])
        self.rate = {k: statistics.median(v) for k, v in rates.items()}
        self._done: dict[str, Any] = {}  # node -> its run at the pipeline's budgets, or None
        self.samples = {k: len(v) for k, v in rates.items()}

    def seconds(self, name: str) -> float | None:
        node = self.full.nodes[name]
        rate = self.rate.get((node.spec.name, _unit(node)))
        return None if rate is None else rate * _budget(node, self.full)

    def done(self, name: str) -> bool:
        """A run of the node at the pipeline's own budgets (not the overridden ones) exists."""
        if name not in self._done:
            from synth.pipeline.runner import cached_run

            self._done[name] = cached_run(self.full, name, verify=False)
        return self._done[name] is not None

    def spent(self) -> str:
        """What the runs at the pipeline's budgets took, receipts included (:func:`time_spent`)."""
        return time_spent([self._done[n] for n in self.full.nodes if self.done(n)])

    def missing(self, rows: list[str]) -> list[str]:
        """Nodes behind ``rows`` (evaluate/teacher/masking/regimes bases) with no run at the pipeline's budgets."""
        targets = [n for n in self.full.nodes if SEEDED.match(n)["row"] in rows]
        return [n for n in self.full.upstream(targets) if not self.done(n)] if targets else []

    def text(self, nodes: list[str]) -> str:
        secs = [self.seconds(n) for n in nodes]
        known = sum(s for s in secs if s is not None)
        unknown = sum(1 for s in secs if s is None)
        return f"{known / 3600:.1f} CPU h ({len(nodes)} stage runs" + (f", {unknown} with no measured rate" if unknown else "") + ")"


def time_spent(runs: list) -> str:
    """The run time of ``runs`` (each with its ``manifest``), in hours: the sum of :func:`synth.pipeline.store.run_seconds`."""
    return f"{sum(run_seconds(r.manifest) for r in runs) / 3600:.1f} h of run time ({len(runs)} stage runs)"
