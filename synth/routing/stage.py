"""The `route` and `route_evaluate` stages (Section 5.7) and their report section.

`route` trains a router over a pool of K units (fresh, or a distilled graph's specialists from a
``pool`` input) with the shared graph trainer (:class:`~synth.finetune.trainer.GraphPPO`):

* ``hard``: the two-level policy graph under the executor, ``k_min = k_max = H``; the router on
  call-level transitions (gamma**dt) plus the usage-threshold penalty, each unit on its own steps;
  an optional switching penalty on the call rewards;
* ``soft`` / ``topk``: :class:`~synth.routing.core.MixturePolicy` as the trainer's single unit,
  router and units trained end to end by PPO on per-step transitions.

Forward passes are counted in collection (module calls). `route_evaluate` runs the trained policy
for N episodes and measures return, success, counted forward passes per step, parameters, usage
entropy, switch rate, call durations and forced returns.
"""

from __future__ import annotations

import time

import numpy as np
import pandas as pd
import torch

from synth.artifacts import load_state_dict, save_json, save_state_dict
from synth.distill.loading import load_student, save_student
from synth.distill.nets import PolicyNet, RouterNet
from synth.errors import StageError
from synth.finetune.trainer import GraphPPO
from synth.pipeline.registry import StageContext, report_section, stage, summary
from synth.pipeline.store import TENSORBOARD_DIR, Run
from synth.report.context import ReportContext
from synth.routing.config import RouteConfig, RouteDistillConfig, RouteEvaluateConfig
from synth.routing.core import fit_router, switch_penalties, usage_penalty
from synth.routing.rollout import (
    RoutedPolicy, counter_for, episode_metrics, load_routed, make_route_env, mixture_states, run_episodes,
)

DEFAULT_K = 6


def _pool(ctx: StageContext, cfg: RouteConfig) -> tuple[RouterNet, list[PolicyNet], dict]:
    """A fresh router over the pool's units (a distilled graph's specialists) or over K fresh units."""
    torch.manual_seed(cfg.seed)
    if "start" in ctx.inputs:  # a whole hard graph to go on from (e.g. a soft MoE distilled by route_distill)
        router, units, meta = load_student(ctx.inputs["start"])
        return router, units, {**meta, "method": cfg.method, "horizon": cfg.horizon, "top_k": None,
                               "start": ctx.inputs["start"].stage}
    if "pool" in ctx.inputs:
        _, units, meta = load_student(ctx.inputs["pool"])
        env_id, t_max, arch = meta["env_id"], meta["t_max"], meta["architecture"]
        obs_shape, n_actions = tuple(meta["obs_shape"]), meta["n_actions"]
    else:
        env_id, t_max, arch = cfg.env_id, cfg.t_max, cfg.architecture
        env = make_route_env(env_id, t_max)
        obs_shape, n_actions = env.observation_space.shape, int(env.action_space.n)
        env.close()
        units = [PolicyNet(arch, obs_shape, n_actions) for _ in range(cfg.k or DEFAULT_K)]
    router = RouterNet(arch, obs_shape, len(units))
    meta = {"kind": "graph", "env_id": env_id, "t_max": t_max, "architecture": arch, "obs_shape": list(obs_shape),
            "n_actions": n_actions, "k": len(units), "horizon": cfg.horizon, "method": cfg.method,
            "top_k": cfg.top_k if cfg.method == "topk" else None, "pool": "pool" in ctx.inputs,
            "reference_mode": "greedy"}
    return router, units, meta


def _trainer(cfg: RouteConfig, policy: RoutedPolicy, meta: dict) -> GraphPPO:
    env_fn = lambda i: make_route_env(meta["env_id"], meta["t_max"])  # noqa: E731
    if cfg.method == "hard":
        def penalty(probs: torch.Tensor, choices: torch.Tensor) -> torch.Tensor:
            return usage_penalty(probs.mean(0), cfg.min_usage, cfg.max_usage, cfg.underuse_weight,
                                 cfg.overuse_weight, cfg.usage_coef)
        return GraphPPO(policy.router, policy.units, env_fn, cfg.trainer_config(), cfg.horizon,
                        router_loss=penalty if cfg.usage_coef > 0 else None)
    return GraphPPO(None, [policy.mixture], env_fn, cfg.trainer_config(), cfg.horizon)


def apply_switch_penalty(calls: list, last: dict[int, int], cost: float) -> None:
    """Subtract ``cost`` from each completed call that switched unit; ``last[env]`` carries each env's
    previous choice across rollouts (-1 after an episode end)."""
    previous = []
    for call in calls:
        previous.append(last.get(call.env, -1))
        last[call.env] = -1 if call.episode_end else call.choice
    pen = switch_penalties(np.array([c.choice for c in calls]), np.array(previous), cost)
    for call, p in zip(calls, pen):
        call.reward -= float(p)


@stage("route", config=RouteConfig, inputs=("pool?", "start?"), version="1", headline="train_success_last",
       resumable=True)
def route(ctx: StageContext) -> dict:
    """Train a router over K units: hard routing (policy graph), soft MoE or soft top-k.

    Inputs (optional): ``pool``, a distilled graph whose specialists are the units (fresh router);
    ``start``, a graph whose router and units both carry on (e.g. the output of ``route_distill``).
    """
    cfg: RouteConfig = ctx.config
    if "start" in ctx.inputs and cfg.method != "hard":
        raise StageError(f"{ctx.node}: a `start` input is a hard graph to fine-tune; set method: hard")
    torch.set_num_threads(cfg.torch_threads)
    router, units, meta = _pool(ctx, cfg)
    policy = RoutedPolicy(router, units, cfg.method, cfg.horizon, meta["top_k"], meta)
    trainer = _trainer(cfg, policy, meta)
    counter = counter_for(router, units)
    counter.active = False
    extra = {"rows": dict(counter.rows), "last": {}, "wall_s": 0.0}
    ckpt = ctx.out / ".ckpt" / "state.pt"
    if ckpt.is_file():
        state = load_state_dict(ckpt)
        trainer.load_state_dict(state["trainer"])
        extra = state["extra"]
        counter.rows = dict(extra["rows"])
        ctx.log.info("%s: resumed at update %d (%d steps)", ctx.node, trainer.state.update, trainer.state.steps)
    _train(ctx, trainer, policy, counter, extra, ckpt)
    trainer.close()
    counter.close()
    save_student(ctx.out, router, units, {**meta, "trained_steps": trainer.state.steps})
    curve = pd.DataFrame(trainer.state.curve)
    curve.to_csv(ctx.out / "curve.csv", index=False)
    _plot_curve(curve, ctx.out / "learning_curve.png", ctx.node)
    last = trainer.state.curve[-1] if trainer.state.curve else {}
    steps = max(trainer.state.steps, 1)
    return {"steps": trainer.state.steps, "updates": trainer.state.update, "method": cfg.method,
            "env_id": meta["env_id"], "k": meta["k"], "horizon": cfg.horizon, "top_k": meta["top_k"],
            "pool": meta["pool"], "usage_coef": cfg.usage_coef, "switch_penalty": cfg.switch_penalty,
            "params": policy.params, "expert_fp_per_step": counter.rows["expert"] / steps,
            "router_fp_per_step": counter.rows["router"] / steps,
            "train_success_last": last.get("train_success", 0.0), "train_return_last": last.get("train_return", 0.0),
            "train_wall_s": extra["wall_s"], "train_steps_per_s": trainer.state.steps / max(extra["wall_s"], 1e-9)}


def _train(ctx: StageContext, trainer: GraphPPO, policy: RoutedPolicy, counter, extra: dict, ckpt) -> None:
    """Collect (counting forwards) and update until the budget is spent; TensorBoard every update, a
    curve row and a checkpoint every ``checkpoint_every`` updates, greedy episodes every ``eval_every`` steps."""
    from torch.utils.tensorboard import SummaryWriter

    cfg: RouteConfig = ctx.config
    per = cfg.n_envs * cfg.n_steps
    bar = ctx.progress(total=cfg.updates * per, desc=f"route {cfg.method}", unit="step")
    bar.update(trainer.state.steps)
    recent: list[tuple[float, bool]] = []
    writer = SummaryWriter(log_dir=str(ctx.out / TENSORBOARD_DIR))
    try:
        while trainer.state.update < cfg.updates:
            start = time.perf_counter()
            counter.active = True
            buf = trainer.collect()
            counter.active = False
            if cfg.method == "hard" and cfg.switch_penalty > 0:
                apply_switch_penalty(buf["calls"], extra["last"], cfg.switch_penalty)
            stats = trainer.update(buf)
            extra["wall_s"] += time.perf_counter() - start
            trainer.state.update += 1
            trainer.state.steps += per
            bar.update(per)
            recent = (recent + buf["episodes"])[-100:]
            stats = {"train_success": float(np.mean([s for _, s in recent])) if recent else 0.0,
                     "train_return": float(np.mean([r for r, _ in recent])) if recent else 0.0,
                     "expert_fp_per_step": counter.rows["expert"] / trainer.state.steps,
                     "router_fp_per_step": counter.rows["router"] / trainer.state.steps,
                     **{k: float(v) for k, v in stats.items()}}
            if cfg.eval_episodes and trainer.state.steps // cfg.eval_every > (trainer.state.steps - per) // cfg.eval_every:
                stats.update(_greedy_eval(policy, cfg, trainer.state.steps))
            for name, value in stats.items():
                writer.add_scalar(name if "/" in name else f"train/{name}", value, trainer.state.steps)
            if trainer.state.update % cfg.checkpoint_every == 0 or trainer.state.update == cfg.updates:
                trainer.state.curve.append({"steps": trainer.state.steps, "update": trainer.state.update, **stats})
                extra["rows"] = dict(counter.rows)
                save_state_dict(ckpt, {"trainer": trainer.state_dict(), "extra": extra})
                writer.flush()
    finally:
        writer.close()
        bar.close()


def _greedy_eval(policy: RoutedPolicy, cfg: RouteConfig, steps: int) -> dict:
    """The chapter's periodic evaluation: ``eval_episodes`` greedy episodes of at most ``eval_max_steps``."""
    env = make_route_env(policy.meta["env_id"], policy.meta["t_max"])
    eps = run_episodes(policy, env, cfg.eval_episodes, seed=cfg.seed * 1000 + steps // cfg.eval_every, greedy=True,
                       max_steps=cfg.eval_max_steps)
    env.close()
    return {"eval_return": float(np.mean(eps.returns)), "eval_success": float(np.mean(eps.successes))}


def _plot_curve(curve: pd.DataFrame, path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 3.2))
    if len(curve):
        ax.plot(curve["steps"], curve["train_success"], label="success (last 100 train episodes)")
        ax.plot(curve["steps"], curve["train_return"], label="return (train)")
        if "eval_return" in curve:
            ev = curve.dropna(subset=["eval_return"])
            ax.plot(ev["steps"], ev["eval_return"], "o-", label="greedy eval return")
    ax.set_xlabel("env steps")
    ax.set_title(title)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


@stage("route_evaluate", config=RouteEvaluateConfig, inputs=("policy",), version="2", headline="success_pct")
def route_evaluate(ctx: StageContext) -> dict:
    """Run a routed policy for N episodes: return, success, counted forward passes, routing behaviour."""
    cfg: RouteEvaluateConfig = ctx.config
    torch.set_num_threads(1)
    policy = load_routed(ctx.inputs["policy"])
    env = make_route_env(policy.meta["env_id"], policy.meta["t_max"])
    start = time.perf_counter()
    eps = run_episodes(policy, env, cfg.episodes, cfg.seed, cfg.mode == "greedy", cfg.max_steps)
    wall = time.perf_counter() - start
    env.close()
    metrics = episode_metrics(policy, eps)
    train = ctx.inputs["policy"].metrics
    metrics.update(env_id=policy.meta["env_id"], mode=cfg.mode, pool=policy.meta.get("pool", False),
                   distilled_from=policy.meta.get("distilled_from"),
                   trained_steps=train.get("steps"), usage_coef=train.get("usage_coef"),
                   switch_penalty=train.get("switch_penalty"), eval_steps_per_s=metrics["steps"] / max(wall, 1e-9),
                   train_expert_fp_per_step=train.get("expert_fp_per_step"),
                   train_router_fp_per_step=train.get("router_fp_per_step"))
    save_json(ctx.out / "metrics.json", metrics)
    pd.DataFrame({"episode": range(len(eps.returns)), "return": eps.returns, "length": eps.lengths,
                  "success": eps.successes}).to_csv(ctx.out / "episodes.csv", index=False)
    if eps.durations:
        values, counts = np.unique(eps.durations, return_counts=True)
        pd.DataFrame({"duration": values, "calls": counts}).to_csv(ctx.out / "call_durations.csv", index=False)
        save_json(ctx.out / "traces.json", eps.traces)
    return metrics


@stage("route_distill", config=RouteDistillConfig, inputs=("soft",), version="1", headline="imitation_accuracy")
def route_distill(ctx: StageContext) -> dict:
    """Distil a soft MoE into a hard router: a fresh router imitates the mixture's dominant unit on its states."""
    cfg: RouteDistillConfig = ctx.config
    torch.set_num_threads(1)
    soft = load_routed(ctx.inputs["soft"])
    if soft.method == "hard":
        raise StageError(f"{ctx.node}: input `soft` is a hard-routing run; route_distill needs a soft or topk one")
    meta = soft.meta
    env = make_route_env(meta["env_id"], meta["t_max"])
    states, dominant = mixture_states(soft, env, cfg.imitation_steps, cfg.seed, cfg.mode == "greedy")
    env.close()
    torch.manual_seed(cfg.seed)
    router = RouterNet(meta["architecture"], tuple(meta["obs_shape"]), len(soft.units))
    accuracy = fit_router(router, torch.as_tensor(states), torch.as_tensor(dominant), cfg.epochs, cfg.batch_size,
                          cfg.learning_rate, cfg.seed)
    out_meta = {**meta, "method": "hard", "horizon": cfg.horizon, "top_k": None, "distilled_from": soft.method}
    save_student(ctx.out, router, soft.units, out_meta)
    shares = np.bincount(dominant, minlength=len(soft.units)) / len(dominant)
    return {"imitation_accuracy": accuracy, "states": len(states), "k": len(soft.units), "horizon": cfg.horizon,
            "env_id": meta["env_id"], "source_method": soft.method, "dominant_usage": shares.tolist()}


@summary("route")
def describe_route(run: Run) -> str:
    m = run.metrics
    return (f"{m['method']} K={m['k']} H={m['horizon']} on {m['env_id']}: {m['steps']} steps; expert FP/step "
            f"{m['expert_fp_per_step']:.2f}, router FP/step {m['router_fp_per_step']:.3f}; last 100 training "
            f"episodes: success {m['train_success_last']:.3f}")


@summary("route_evaluate")
def describe_route_evaluate(run: Run) -> str:
    m = run.metrics
    return (f"{m['method']} K={m['k']} on {m['env_id']} over {m['episodes']} episodes ({m['mode']}): success "
            f"{m['success_pct']:.1f}%, return {m['return_mean']:.3f}; FP/step expert {m['expert_fp_per_step']:.2f} "
            f"router {m['router_fp_per_step']:.3f}; usage entropy {m['usage_entropy']:.3f}, switch rate "
            f"{m['switch_rate']:.3f}")


#: The chapter's numbers the section quotes beside ours (Section 5.7, Tables 5.9 and 5.10).
PAPER = {
    "fp": {"soft": "6.00 / 1.00 / 7.00", "topk": "2.00 / 1.00 / 3.00", "hard": "1.00 / 0.10 / 1.10"},
    "behaviour": "hard routing, mean over its six envs: usage entropy 0.85, switch rate 0.095, mean call 10.6 steps, "
                 "forced returns 5.6% (2.8-9.1%); soft MoE usage entropy 1.21",
    "relative": "hard 94.3% and top-2 96.8% of soft MoE's performance (Table 5.8 mean)",
}
METHODS = {"soft": "Soft MoE", "topk": "Soft top-k", "hard": "Hard routing"}


def _rows(runs: dict[str, Run]) -> dict[str, list[Run]]:
    from synth.finetune.report import SEED_SUFFIX

    rows: dict[str, list[Run]] = {}
    for name, run in runs.items():
        if run.stage == "route_evaluate":
            match = SEED_SUFFIX.match(name)
            rows.setdefault(match["row"] if match else name, []).append(run)
    return rows


def _ms(values, digits: int = 2) -> str:
    values = [v for v in values if v is not None]
    if not values:
        return "—"
    values = [v + 0.0 for v in values]  # no "-0.00"
    return f"{values[0]:.{digits}f}" if len(values) == 1 else f"{np.mean(values) + 0.0:.{digits}f} ± {np.std(values):.{digits}f}"


def _setting(m: dict) -> str:
    bits = [f"K={m['k']}"] + ([f"H={m['horizon']}"] if m["method"] == "hard" else [])
    bits += [f"k={m['top_k']}"] if m["method"] == "topk" else []
    if m["method"] == "hard" and m.get("usage_coef") is not None:
        bits += [f"λ_ac={m['usage_coef']}"] + ([f"switch {m['switch_penalty']}"] if m.get("switch_penalty") else [])
    extra = (", distilled pool" if m.get("pool") else "") + (", router distilled from soft MoE" if m.get("distilled_from")
                                                           else "")
    return ", ".join(bits) + extra


@report_section("route_evaluate")
def report_routing(ctx: ReportContext) -> list[str]:
    """Tables 5.8-5.11 analogues from the pipeline's `route_evaluate` runs (seeds aggregated by ``_s<seed>``)."""
    runs, dest = ctx.runs, ctx.dest
    rows = _rows(runs)
    if not rows:
        return []
    first = lambda row: rows[row][0].metrics  # noqa: E731
    md = ["## Hard routing vs soft MoE vs soft top-k (Tables 5.8-5.10 analogues)", "",
          "Each row: one configuration, mean ± std over its seeds (`_s<seed>` nodes). Success and return over each "
          "run's evaluation episodes; forward passes (FP) per env step are counted module calls (rows through each "
          "expert's and the router's encoder), in evaluation and, in brackets, in training collection.", "",
          "| row | env | method | setting | train steps | success (%) | return | expert FP/step | router FP/step "
          "| total FP/step | params | usage entropy | switch rate | mean call (steps) | forced returns (%) | seeds "
          "| keys |", "|" + "---|" * 17]
    for row in sorted(rows, key=lambda r: (first(r)["env_id"], r)):
        ms = [r.metrics for r in rows[row]]
        m = ms[0]
        train_fp = f" [{_ms([x.get('train_expert_fp_per_step') for x in ms])}]"
        train_rfp = f" [{_ms([x.get('train_router_fp_per_step') for x in ms], 3)}]"
        md.append(f"| {row} | {m['env_id']} | {METHODS[m['method']]} | {_setting(m)} | {m.get('trained_steps') or 0} | "
                  f"{_ms([x['success_pct'] for x in ms], 1)} | {_ms([x['return_mean'] for x in ms], 3)} | "
                  f"{_ms([x['expert_fp_per_step'] for x in ms])}{train_fp} | "
                  f"{_ms([x['router_fp_per_step'] for x in ms], 3)}{train_rfp} | "
                  f"{_ms([x['total_fp_per_step'] for x in ms])} | {m['params']:,} | "
                  f"{_ms([x['usage_entropy'] for x in ms])} | {_ms([x['switch_rate'] for x in ms], 3)} | "
                  f"{_ms([x['call_duration_mean'] for x in ms], 1)} | {_ms([x['forced_return_pct'] for x in ms], 1)} | "
                  f"{len(ms)} | {', '.join(f'`{r.key[:12]}`' for r in rows[row])} |")
    episodes, mode = first(next(iter(rows)))["episodes"], first(next(iter(rows)))["mode"]
    md += ["", f"{episodes} evaluation episodes per seed, {mode} actions. Paper (Table 5.9), expert / router / total "
           f"FP per step: soft MoE {PAPER['fp']['soft']}, top-2 {PAPER['fp']['topk']}, hard {PAPER['fp']['hard']}. "
           f"Paper (Table 5.10): {PAPER['behaviour']}. Paper (Table 5.8): {PAPER['relative']}.", ""]
    md += _notes(rows) + _relative(rows) + _ablations(rows) + _soft_to_hard(rows) + _curves(runs, dest, ctx.files)
    return md


def _ablations(rows: dict[str, list[Run]]) -> list[str]:
    """Table 5.11's layout: hard-routing rows of one env that differ from the default in H, K, λ_ac or switching."""
    hard = {row: runs for row, runs in rows.items() if runs[0].metrics["method"] == "hard"
            and not runs[0].metrics.get("distilled_from") and not runs[0].metrics.get("pool")}
    envs = {}
    for row, runs in hard.items():
        envs.setdefault(runs[0].metrics["env_id"], []).append(row)
    md = []
    for env, names in sorted(envs.items()):
        if len(names) < 2:
            continue
        md += [f"### Ablations on {env} (Table 5.11 layout, hard routing)", "",
               "| row | setting | mean return | std over seeds | success (%) | usage entropy | switch rate | seeds |",
               "|---|---|---|---|---|---|---|---|"]
        for row in sorted(names, key=lambda r: (hard[r][0].metrics["k"], hard[r][0].metrics["horizon"], r)):
            ms = [r.metrics for r in hard[row]]
            std = f"{np.std([x['return_mean'] for x in ms]):.3f}" if len(ms) > 1 else "—"
            md.append(f"| {row} | {_setting(ms[0])} | {np.mean([x['return_mean'] for x in ms]):.3f} | {std} | "
                      f"{_ms([x['success_pct'] for x in ms], 1)} | {_ms([x['usage_entropy'] for x in ms])} | "
                      f"{_ms([x['switch_rate'] for x in ms], 3)} | {len(ms)} |")
        md += ["", "Paper (Table 5.11, ViZDoom, return / std / usage entropy): H=5 65.3 / 14.8 / 1.02, H=10 68.1 / 9.3 / "
               "0.94, H=20 63.7 / 8.1 / 0.89; K=3 74.2 / 8.9 / 0.61, K=6 79.4 / 7.1 / 0.89, K=9 76.8 / 9.4 / 1.15; "
               "λ_ac=0: usage entropy 0.34 ± 0.21 and 23% lower performance.", ""]
    return md


def _soft_to_hard(rows: dict[str, list[Run]]) -> list[str]:
    """How much of the soft MoE's return a router distilled from it keeps, at hard routing's compute."""
    soft = {}
    for runs in rows.values():
        m = runs[0].metrics
        if m["method"] == "soft" and m["k"] == DEFAULT_K and not m.get("pool"):
            soft.setdefault(m["env_id"], []).extend(r.metrics for r in runs)
    out = []
    for row, runs in sorted(rows.items()):
        m = runs[0].metrics
        if not m.get("distilled_from") or m["env_id"] not in soft:
            continue
        ref = soft[m["env_id"]]
        kept = np.mean([r.metrics["return_mean"] for r in runs]) / max(np.mean([x["return_mean"] for x in ref]), 1e-9)
        out.append(f"| {row} | {m['env_id']} | {m.get('trained_steps') or 0} | {_ms([r.metrics['return_mean'] for r in runs], 3)} "
                   f"| {_ms([x['return_mean'] for x in ref], 3)} | {100 * kept:.1f}% | "
                   f"{_ms([r.metrics['total_fp_per_step'] for r in runs])} vs {_ms([x['total_fp_per_step'] for x in ref])} |")
    if not out:
        return []
    return ["### Soft MoE distilled into a hard router (the chapter's stated next step)", "",
            "A fresh router imitates the soft MoE's dominant unit on the MoE's own states (`route_distill`), over the "
            "MoE's units at H=10; then optionally fine-tuned with commitment (`route` with a `start` input).", "",
            "| row | env | hard fine-tune steps | return | soft MoE return | kept | total FP/step (hard vs soft) |",
            "|---|---|---|---|---|---|---|", *out, ""]


def _notes(rows: dict[str, list[Run]]) -> list[str]:
    """What the chapter's numbers mean next to ours."""
    hard = [r.metrics for runs in rows.values() for r in runs if r.metrics["method"] == "hard"]
    if not hard:
        return []
    return ["**Reading the routing columns.** With `k_min = k_max = H` (the chapter's primary setting, and the only "
            "one trained here: the shared trainer's units never return early) every call that does not end with "
            "its episode is force-returned, so forced returns are 100% of the finished calls and Table 5.10's "
            "2.8-9.1% cannot hold as written; they need `k_min < k_max` with a learned return decision. For the same "
            "reason a call lasts H steps except the last of each episode, so the mean call is at most H, not 10.4-11.0. "
            "Router FP per step exceeds 1/H because every episode starts with a call and its last call is cut "
            "short (short episodes, such as a solved Empty-5x5 at ~10 steps, push it towards 1/length). Under soft "
            "routing, usage entropy is that of the mean mixture weights and the switch rate counts changes of the "
            "highest-weighted unit per step; soft routing has no calls. The usage band itself bounds the usage "
            f"entropy: with every unit's usage in [0.10, 0.40] and K=6 it is at least {_band_entropy_floor():.3f} nats "
            "(usage 0.4, 0.2 and four at 0.1), so the chapter's 0.85 ± 0.14 for hard routing is only reachable "
            "with the penalty's band violated.", ""]


def _band_entropy_floor(k: int = DEFAULT_K, low: float = 0.10, high: float = 0.40) -> float:
    """Least entropy of a usage vector with every share in ``[low, high]`` (a vertex of that polytope:
    as many shares at ``high`` as fit, one remainder, the rest at ``low``)."""
    from synth.graph import usage_entropy

    n_high = int((1 - k * low) // (high - low))
    rest = 1 - n_high * high - (k - n_high - 1) * low
    return usage_entropy([high] * n_high + [rest] + [low] * (k - n_high - 1))


def _relative(rows: dict[str, list[Run]]) -> list[str]:
    """Table 5.8's layout: per env, success of soft / top-k / hard at the default setting, and hard vs soft."""
    by_env: dict[str, dict[str, list[float]]] = {}
    for runs in rows.values():
        m = runs[0].metrics
        default = (m["k"] == DEFAULT_K and m["horizon"] == 10 and not m.get("switch_penalty") and not m.get("pool")
                   and not m.get("distilled_from"))
        if m["method"] == "hard" and m.get("usage_coef") != 5.0:
            default = False
        if default:
            by_env.setdefault(m["env_id"], {})[m["method"]] = [r.metrics["success_pct"] for r in runs]
    if not by_env:
        return []
    md = ["### Per environment (Table 5.8 layout, success %, K=6, H=10)", "",
          "| env | Soft MoE | Soft top-2 | Hard routing | hard / soft |", "|---|---|---|---|---|"]
    for env, ms in sorted(by_env.items()):
        soft, hard = np.mean(ms.get("soft", [np.nan])), np.mean(ms.get("hard", [np.nan]))
        ratio = f"{100 * hard / soft:.1f}%" if soft and np.isfinite(soft) and np.isfinite(hard) else "—"
        md.append(f"| {env} | {_ms(ms.get('soft', []), 1)} | {_ms(ms.get('topk', []), 1)} | {_ms(ms.get('hard', []), 1)} "
                  f"| {ratio} |")
    return md + [""]


def _curves(runs: dict[str, Run], dest, written: list[str]) -> list[str]:
    """Training success against env steps per env and method, mean over seeds (one figure per env)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    groups: dict[str, dict[str, list[pd.DataFrame]]] = {}
    for run in runs.values():
        m = run.metrics
        if run.stage == "route" and m["k"] == DEFAULT_K and m["horizon"] == 10 and not m.get("switch_penalty"):
            if m["method"] != "hard" or m.get("usage_coef") == 5.0:
                groups.setdefault(m["env_id"], {}).setdefault(m["method"], []).append(pd.read_csv(run.file("curve.csv")))
    md = []
    for env, methods in sorted(groups.items()):
        fig, ax = plt.subplots(figsize=(5, 3.2))
        for method, curves in methods.items():
            joined = pd.concat(curves).groupby("steps")["train_success"]
            mean, std = joined.mean(), joined.std().fillna(0)
            ax.plot(mean.index, mean.values, label=METHODS[method])
            ax.fill_between(mean.index, mean - std, mean + std, alpha=0.2)
        ax.set_xlabel("env steps")
        ax.set_ylabel("success (last 100 train episodes)")
        ax.set_title(env)
        ax.legend(fontsize=8)
        fig.tight_layout()
        name = f"routing_curve_{env.replace('/', '_')}.png"
        fig.savefig(dest / name, dpi=110)
        plt.close(fig)
        written.append(name)  # the next rebuild removes it with the report's other figures
        md += [f"![{env}: training success vs env steps, mean ± std over seeds]({name})", ""]
    return md


__all__ = ["route", "route_evaluate", "apply_switch_penalty", "report_routing"]
