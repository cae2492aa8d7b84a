"""Route 2 on BrowserEnv: reference agents, and routing read off labelled form states (Section 5.7).

`browser_agents` measures the uniformly random and the scripted agent on a task level (which level a
learner can be neither at 0 nor at the ceiling on). `route_labels` runs a hard-routing policy (a `route`
run) on its env with every state labelled from BrowserEnv's ``info``
(:func:`synth.envs.browser_frames.form_state_labels`), and reports the chapter's two BrowserEnv analyses:
per-specialist activation shares on text-field, submit-button and page-2 states, and how often a forced
return interrupts a field -> submit sequence. An off-policy probe asks the router which unit it would
call on each state of the scripted agent's episodes of a two-page form, where page-2 states exist even
when the policy never gets there.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pandas as pd
import torch

from synth.artifacts import save_json
from synth.envs.browser_frames import STATE_LABELS, LabelledStates
from synth.errors import StageError
from synth.graph import Executor
from synth.pipeline.registry import StageContext, report_section, stage, summary
from synth.pipeline.store import Run
from synth.report.context import ReportContext, short_key
from synth.routing.browser_config import BrowserAgentsConfig, RouteLabelsConfig
from synth.routing.labels import field_submit_sequences, interrupted, label_table
from synth.ppo.episodes import EVAL_SEED
from synth.ppo.pools import hard_graph, load_routed

#: The chapter's activation shares on labelled BrowserEnv states (one specialist each, Section 5.7).
PAPER_SHARES = {"text_focus": 62.0, "over_submit": 71.0, "page2": 58.0}
LABEL_NAMES = {"text_focus": "text field focused", "over_submit": "cursor over submit", "page2": "page 2 of 2"}


@stage("browser_agents", config=BrowserAgentsConfig, inputs=(), version="1", headline="random_success_pct")
def browser_agents(ctx: StageContext) -> dict:
    """Success of the uniformly random and the scripted agent on one BrowserEnv task level."""
    from synth.envs.browser.agents import RandomAgent, ScriptedAgent, run_episode

    cfg: BrowserAgentsConfig = ctx.config
    env = gym.make(cfg.env_id)
    rows = []
    try:
        for name, agent, n in (("random", RandomAgent(env, cfg.seed), cfg.random_episodes),
                               ("scripted", ScriptedAgent(env), cfg.scripted_episodes)):
            for i in range(n):
                r = run_episode(env, agent, seed=EVAL_SEED + cfg.seed * 10_000 + i)
                rows.append({"agent": name, "episode": i, "success": bool(r["success"]), "return": r["return"],
                             "steps": r["steps"]})
    finally:
        env.close()
    table = pd.DataFrame(rows)
    table.to_csv(ctx.out / "episodes.csv", index=False)
    base = env.unwrapped
    out = {"env_id": cfg.env_id, "task": base.config.task, "level": base.config.level, "max_steps": base.max_steps}
    for name in ("random", "scripted"):
        part = table[table.agent == name]
        out[f"{name}_success_pct"] = 100 * float(part.success.mean())
        out[f"{name}_length_mean"] = float(part.steps.mean())
        out[f"{name}_episodes"] = int(len(part))
    return out


def _labels(states: list[dict]) -> dict[str, np.ndarray]:
    return {name: np.array([s[name] for s in states], bool) for name in STATE_LABELS}


def _own_episodes(policy, cfg: RouteLabelsConfig, env: LabelledStates) -> tuple[list[dict], dict]:
    """The policy's own episodes: per-step rows (acting unit, labels, action, call start) and the
    failure analysis of its field -> submit sequences."""
    greedy = cfg.mode == "greedy"
    # k_min < k_max: each unit's return head decides its returns (the executor's ReturnHeadUnit)
    graph = hard_graph(policy.router, policy.units, policy.horizon, greedy, cfg.seed, policy.return_heads,
                       policy.k_min)
    executor = Executor(graph, record_buffers=False)
    rows, sequences, cut, cut_forced, cut_chosen, successes = [], 0, 0, 0, 0, []
    ends = {"forced": 0, "returned": 0}
    for i in range(cfg.episodes):
        ep = executor.run_episode(env, seed=EVAL_SEED + cfg.seed * 10_000 + i)
        states, actions = env.states[:-1], env.actions  # state t is the one action t was chosen in
        acting = [int(a[1:]) for a in ep.acting]
        calls = [r for r in ep.trace if r.caller is not None]
        starts = sorted(r.start_step for r in calls)
        ended = {r.end_step: r.ended for r in calls}
        for r in calls:
            if r.ended in ends:
                ends[r.ended] += 1
        successes.append(ep.success)
        for seq in field_submit_sequences(actions, [s["text_focus"] for s in states], ep.terminated):
            sequences += 1
            if interrupted(seq, starts):
                cut += 1
                boundary = min(s for s in starts if seq[0] < s <= seq[1])
                cut_forced += ended.get(boundary) == "forced"
                cut_chosen += ended.get(boundary) == "returned"
        for t, (s, a, u) in enumerate(zip(states, actions, acting)):
            rows.append({"episode": i, "step": t, "unit": u, "action": a, "call_start": t in starts,
                         "success": ep.success, **s})
    failure = {"sequences": sequences, "interrupted": cut, "interrupted_forced": cut_forced,
               "interrupted_chosen": cut_chosen, "k_min": policy.k_min, "forced_calls": ends["forced"],
               "chosen_calls": ends["returned"],
               "interrupted_pct": 100 * cut / sequences if sequences else None,
               "success_pct": 100 * float(np.mean(successes))}
    return rows, failure


@torch.no_grad()
def _probe(policy, cfg: RouteLabelsConfig) -> list[dict]:
    """The unit the router would call on each state of the scripted agent's episodes of ``probe_env_id``."""
    from synth.envs.browser.agents import ScriptedAgent, run_episode

    env = LabelledStates(gym.make(cfg.probe_env_id))
    rows = []
    try:
        frames: list[np.ndarray] = []
        agent = ScriptedAgent(env)
        for i in range(cfg.probe_episodes):
            frames.clear()
            run_episode(env, agent, seed=EVAL_SEED + cfg.seed * 10_000 + i,
                        on_step=lambda obs, info, action, reward: frames.append(np.asarray(obs)))
            scores = policy.router(torch.as_tensor(np.stack(frames[:-1]))).numpy()
            for t, (s, a) in enumerate(zip(env.states[:-1], env.actions)):
                rows.append({"episode": i, "step": t, "unit": int(scores[t].argmax()), "action": a, **s})
    finally:
        env.close()
    return rows


@stage("route_labels", config=RouteLabelsConfig, inputs=("policy",), version="1", headline="interrupted_pct")
def route_labels(ctx: StageContext) -> dict:
    """Activation shares of a hard router's units on labelled BrowserEnv form states, and forced returns
    that interrupt a field -> submit sequence."""
    cfg: RouteLabelsConfig = ctx.config
    torch.set_num_threads(1)
    policy = load_routed(ctx.inputs["policy"])
    if policy.method != "hard":
        raise StageError(f"{ctx.node}: input `policy` is a {policy.method} run; route_labels reads a hard router's calls")
    env_id, k = policy.meta["env_id"], len(policy.units)
    env = LabelledStates(gym.make(env_id))
    try:
        rows, failure = _own_episodes(policy, cfg, env)
    finally:
        env.close()
    own = pd.DataFrame(rows)
    own.to_csv(ctx.out / "states.csv", index=False)
    metrics = {"env_id": env_id, "k": k, "horizon": policy.horizon, "episodes": cfg.episodes, "mode": cfg.mode,
               "steps": int(len(own)), "trained_steps": ctx.inputs["policy"].metrics.get("steps"),
               "own": label_table(own.unit.to_numpy(), _labels(rows), k), **failure}
    if cfg.probe_env_id is not None:
        probe_rows = _probe(policy, cfg)
        probe = pd.DataFrame(probe_rows)
        probe.to_csv(ctx.out / "probe_states.csv", index=False)
        metrics.update(probe_env_id=cfg.probe_env_id, probe_steps=int(len(probe)),
                       probe=label_table(probe.unit.to_numpy(), _labels(probe_rows), k))
    save_json(ctx.out / "metrics.json", metrics)
    return metrics


@summary("browser_agents")
def describe_agents(run: Run) -> str:
    m = run.metrics
    return (f"{m['env_id']}: random {m['random_success_pct']:.1f}% ({m['random_episodes']} ep.), scripted "
            f"{m['scripted_success_pct']:.1f}% ({m['scripted_episodes']} ep.)")


@summary("route_labels")
def describe_labels(run: Run) -> str:
    m = run.metrics
    parts = [f"{LABEL_NAMES[n]} s{v['top_unit']} {100 * v['top_share']:.0f}% of {v['states']}" for n, v in m["own"].items()]
    cut = "—" if m["interrupted_pct"] is None else f"{m['interrupted_pct']:.0f}%"
    return f"{m['env_id']} ({m['episodes']} ep.): " + ", ".join(parts) + f"; field->submit interrupted {cut} of {m['sequences']}"


@report_section("browser_agents")
def report_agents(ctx: ReportContext) -> list[str]:
    """The reference agents per level: why the study's level was picked."""
    nodes = ctx.nodes("browser_agents")
    if not nodes:
        return []
    md = ["## Reference agents per form level (which level the study runs on)", "",
          "| node | env | level | max steps | random success (%) | random length | scripted success (%) | episodes "
          "(random / scripted) | key |", "|---|---|---|---|---|---|---|---|---|"]
    for name in nodes:
        run = ctx.runs[name]
        m = run.metrics
        md.append(f"| {name} | {m['env_id']} | {m['level']} | {m['max_steps']} | {m['random_success_pct']:.1f} | "
                  f"{m['random_length_mean']:.1f} | {m['scripted_success_pct']:.1f} | {m['random_episodes']} / "
                  f"{m['scripted_episodes']} | `{short_key(run)}` |")
        ctx.data.setdefault("browser_agents", {})[name] = m
    return md + [""]


def _share_rows(name: str, run: Run, table: dict, where: str) -> list[str]:
    out = []
    for label, v in table.items():
        shares = " / ".join(f"{100 * s:.0f}" for s in v["shares"])
        top = f"s{v['top_unit']} {100 * v['top_share']:.1f}%" if v["states"] else "—"
        base = f"{100 * v['top_overall_share']:.1f}%" if v["states"] else "—"
        out.append(f"| {name} | {where} | {LABEL_NAMES[label]} | {v['states']} | {shares} | {top} | {base} | "
                   f"{PAPER_SHARES[label]:.0f}% | `{short_key(run)}` |")
    return out


@report_section("route_labels")
def report_labels(ctx: ReportContext) -> list[str]:
    """Per-specialist activation on labelled states and the forced-return failure analysis."""
    nodes = ctx.nodes("route_labels")
    if not nodes:
        return []
    md = ["## Specialists on labelled form states (the chapter's 62% / 71% / 58%)", "",
          "Per labelled state type: how many states carried the label, each unit's share of them (s0 / s1 / ...), "
          "the unit with the largest share and that unit's share over *all* states (its base rate: a share is "
          "specialisation only where it exceeds the base rate). *own*: the hard-routing policy's own sampled "
          "episodes (the acting unit); *probe*: the scripted agent's episodes of a two-page form, with the unit the "
          "router would call on each state (off-policy; page-2 states exist there even where the policy never "
          "reaches page 2). Labels are read from BrowserEnv's `info` (focus, url, cursor; the submit button's "
          "rectangle).", "",
          "| node | states from | label | states | unit shares (%) | top unit | its base rate | paper | key |",
          "|---|---|---|---|---|---|---|---|---|"]
    for name in nodes:
        run = ctx.runs[name]
        m = run.metrics
        md += _share_rows(name, run, m["own"], f"own, {m['env_id'].split('/')[-1]}")
        if "probe" in m:
            md += _share_rows(name, run, m["probe"], f"probe, {m['probe_env_id'].split('/')[-1]}")
        ctx.data.setdefault("route_labels", {})[name] = m
    md += ["", "## Forced returns inside field -> submit sequences", "",
           "A field -> submit sequence runs from the last step that typed into a focused text field to the "
           "submission that ended the episode. It is interrupted when a new call starts inside it (the unit that "
           "typed is not the one that submits); with `k_min = k_max = H` every such boundary is a forced return, with "
           "`k_min < k_max` a boundary is forced (k_max reached) or chosen (the unit's return head returned). The "
           "last two columns count every call of the episodes by how it ended.", "",
           "| node | env | k_min | H | episodes | success (%) | sequences | interrupted | of which forced | of which "
           "chosen | interrupted (%) | calls forced | calls returned early | key |",
           "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for name in nodes:
        run = ctx.runs[name]
        m = run.metrics
        pct = "—" if m["interrupted_pct"] is None else f"{m['interrupted_pct']:.1f}"
        md.append(f"| {name} | {m['env_id'].split('/')[-1]} | {m.get('k_min', m['horizon'])} | {m['horizon']} | "
                  f"{m['episodes']} | {m['success_pct']:.1f} | {m['sequences']} | {m['interrupted']} | "
                  f"{m['interrupted_forced']} | {m.get('interrupted_chosen', '—')} | {pct} | "
                  f"{m.get('forced_calls', '—')} | {m.get('chosen_calls', '—')} | `{short_key(run)}` |")
    md += ["", "Paper (Section 5.7): forced returns \"occasionally interrupt\" field -> submit sequences; no rate is given.", ""]
    return md


__all__ = ["browser_agents", "route_labels"]
