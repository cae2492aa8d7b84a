"""The `demo` stage: run the hand-built DoorKey graph and store its call traces."""

from __future__ import annotations


from synth.artifacts import load_json, save_json
from synth.demo.config import DemoConfig
from synth.demo.core import build_demo_graph
from synth.envs.minigrid import make_env
from synth.graph import Executor, format_metrics, format_trace, trace_metrics
from synth.graph.trace import CallRecord
from synth.pipeline.registry import StageContext, stage, summary
from synth.pipeline.store import Run

SPECIALISTS = ["fetch_key", "open_door", "reach_goal"]


@stage("demo", config=DemoConfig, version="1", headline="success_rate")
def run(ctx: StageContext) -> dict:
    """Run a hand-built router + 3 specialists on MiniGrid DoorKey and record the traces."""
    cfg: DemoConfig = ctx.config
    env = make_env(cfg.env_id)
    graph = build_demo_graph(env, cfg.k_min, cfg.k_max)
    executor = Executor(graph, record_buffers=False)
    episodes = []
    for i in ctx.progress(range(cfg.episodes), desc="demo episodes", unit="ep"):
        episodes.append(executor.run_episode(env, seed=cfg.seed + i, max_steps=cfg.max_steps))
    env.close()
    save_json(ctx.out / "traces.json", [
        {"episode": i, "seed": cfg.seed + i, "return": ep.total_return, "length": ep.length,
         "success": ep.success, "calls": [r.to_dict() for r in ep.trace], "acting": ep.acting}
        for i, ep in enumerate(episodes)
    ])
    metrics = trace_metrics(episodes, SPECIALISTS)
    save_json(ctx.out / "metrics.json", metrics)
    return metrics


def _records(run: Run, episode: int = 0) -> list[CallRecord]:
    traces = load_json(run.file("traces.json"))
    return [CallRecord(**r) for r in traces[episode]["calls"]]


@summary("demo")
def describe(run: Run) -> str:
    """First episode's call trace and the headline trace metrics."""
    m = run.metrics
    return (f"episode 0 call trace:\n{format_trace(_records(run))}\n\n"
            f"success rate {m['success_rate']:.2f} over {m['episodes']} episodes, mean return "
            f"{m['return_mean']:.3f}, mean length {m['length_mean']:.1f}\n{format_metrics(m)}")


__all__ = ["run", "describe"]
