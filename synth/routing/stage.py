"""The `route`, `route_evaluate` and `route_distill` stages (Section 5.7).

`route` trains a router over a pool of K units (fresh, or a distilled graph's specialists from a
``pool`` input) with the shared graph trainer (:class:`~synth.ppo.trainer.GraphPPO`):

* ``hard``: the two-level policy graph under the executor, ``k_min = k_max = H``; the router on
  call-level transitions (gamma**dt) plus the usage-threshold penalty, each unit on its own steps;
  an optional switching penalty on the call rewards;
* ``soft`` / ``topk``: :class:`~synth.routing.core.MixturePolicy` as the trainer's single unit,
  router and units trained end to end by PPO on per-step transitions.

Forward passes are counted where collection forwards them: the trainer's rows per unit and router
(:attr:`~synth.ppo.trainer.GraphPPO.forwards`, on the numpy fast path as on torch's; the module-hook
:class:`~synth.ppo.pools.ForwardCounter` is the tests' oracle for them). `route_evaluate` runs the trained policy
for N episodes and measures return, success, counted forward passes per step, parameters, usage
entropy, switch rate, call durations and forced returns.
"""

from __future__ import annotations

import time

import numpy as np
import pandas as pd
import torch

from synth.artifacts import load_state_dict, save_json, save_state_dict
from synth.nets.student import load_student, save_student
from synth.nets.policy import PolicyNet, RouterNet
from synth.errors import StageError
from synth.ppo.agent import PPO
from synth.ppo.callbacks import BaseCallback, EvalCallback, ProgressBarCallback, ResumeCallback
from synth.pipeline.registry import StageContext, report_section, stage, summary
from synth.pipeline.store import TENSORBOARD_DIR, Run
from synth.report.context import ReportContext
from synth.routing.config import RouteConfig, RouteDistillConfig, RouteEvaluateConfig
from synth.routing.core import fit_router, switch_penalties, usage_router_loss
from synth.ppo.pools import RETURN_HEADS_FILE, RoutedPolicy, load_routed
from synth.ppo.episodes import episode_metrics, mixture_states, run_episodes
from synth.envs.makers import make_task_env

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
        env = make_task_env(env_id, t_max)
        obs_shape, n_actions = env.observation_space.shape, int(env.action_space.n)
        env.close()
        units = [PolicyNet(arch, obs_shape, n_actions) for _ in range(cfg.k or DEFAULT_K)]
    router = RouterNet(arch, obs_shape, len(units))
    meta = {"kind": "graph", "env_id": env_id, "t_max": t_max, "architecture": arch, "obs_shape": list(obs_shape),
            "n_actions": n_actions, "k": len(units), "horizon": cfg.horizon, "method": cfg.method,
            "top_k": cfg.top_k if cfg.method == "topk" else None, "pool": "pool" in ctx.inputs,
            "reference_mode": "greedy"}
    return router, units, meta


def _agent(cfg: RouteConfig, policy: RoutedPolicy, meta: dict, tensorboard_log=None) -> PPO:
    """The shared trainer through :class:`synth.PPO`: hard routing with the usage-threshold penalty on the
    router, or the mixture as its single unit; the forward-pass columns under route 2's names."""
    env_fn = lambda i: make_task_env(meta["env_id"], meta["t_max"], cfg.reward_scale)  # noqa: E731
    penalty = None
    if cfg.method == "hard" and cfg.usage_coef > 0:
        penalty = usage_router_loss(cfg.min_usage, cfg.max_usage, cfg.underuse_weight, cfg.overuse_weight,
                                    cfg.usage_coef)
    return PPO((policy.router, policy.units), env_fn, method=cfg.method, horizon=cfg.horizon,
               top_k=cfg.top_k, config=cfg.ppo_config(), router_loss=penalty,
               tensorboard_log=tensorboard_log, forward_columns=("expert_fp_per_step", "router_fp_per_step"))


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
    agent = _agent(cfg, policy, meta, tensorboard_log=ctx.out / TENSORBOARD_DIR)  # tb/<node>: TensorBoard names it
    extra = {"last": {}, "wall_s": 0.0}  # the switching penalty's last choice per env, the training wall clock
    ckpt = ctx.out / ".ckpt" / "state.pt"
    if ckpt.is_file():
        state = load_state_dict(ckpt)
        if not agent.set_training_state(state["trainer"]):
            ctx.inexact_resume("its envs cannot be checkpointed (not MiniGrid): the episodes in flight were "
                               "lost and new ones started")
        extra = state["extra"]
        ctx.log.info("%s: resumed at update %d (%d steps)", ctx.node, agent.num_updates, agent.num_timesteps)

    callbacks = [ProgressBarCallback(lambda total: ctx.progress(total=total, desc=f"route {cfg.method}", unit="step")),
                 _RouteCallback(cfg, extra)]
    if cfg.eval_episodes:  # the chapter's periodic greedy episodes, of the policy being trained: with learned
        # returns its return heads end calls (a return where p > 0.5), as in route_evaluate; fixed H has no heads
        callbacks.append(EvalCallback(lambda: make_task_env(meta["env_id"], meta["t_max"]), cfg.eval_every,
                                      cfg.eval_episodes, max_steps=cfg.eval_max_steps, seed=cfg.seed * 1000))
    callbacks.append(ResumeCallback(ckpt, cfg.checkpoint_every, extra=lambda: extra))
    try:  # a curve row every curve_every updates, a checkpoint every checkpoint_every
        agent.learn(cfg.total_timesteps - agent.num_timesteps, callbacks, log_interval=cfg.curve_every,
                    tb_log_name=ctx.node)
    finally:  # interrupted too: the env stepper child is stopped, not left to its owner's exit
        agent.close()
    trainer = agent.trainer
    save_student(ctx.out, router, units, {**meta, "trained_steps": trainer.state.steps, "k_min": trainer.k_min})
    if trainer.return_heads is not None:  # learned returns: route_evaluate runs the heads through the executor
        save_state_dict(ctx.out / RETURN_HEADS_FILE, trainer.return_heads.state_dict())
    curve = pd.DataFrame(trainer.state.curve)
    curve.to_csv(ctx.out / "curve.csv", index=False)
    _plot_curve(curve, ctx.out / "learning_curve.png", ctx.node)
    last = trainer.state.curve[-1] if trainer.state.curve else {}
    forwards, steps = trainer.forwards, max(trainer.forwards["steps"], 1)  # rows forwarded in collection
    return {"steps": trainer.state.steps, "updates": trainer.state.update, "method": cfg.method,
            "env_id": meta["env_id"], "k": meta["k"], "horizon": cfg.horizon, "top_k": meta["top_k"],
            "pool": meta["pool"], "usage_coef": cfg.usage_coef, "reward_scale": cfg.reward_scale, "switch_penalty": cfg.switch_penalty,
            "params": policy.params, "expert_fp_per_step": forwards["unit"] / steps,
            "router_fp_per_step": forwards["router"] / steps,
            "train_success_last": last.get("train_success", 0.0), "train_return_last": last.get("train_return", 0.0),
            "train_wall_s": extra["wall_s"], "train_steps_per_s": trainer.state.steps / max(extra["wall_s"], 1e-9),
            **_returns(trainer, cfg)}


def _returns(trainer, cfg: RouteConfig) -> dict:
    """Training-time returns of hard routing: forced (k_max reached) vs chosen by a unit's return head."""
    if cfg.method != "hard":
        return {}
    forced, chosen = trainer.state.forced_returns, trainer.state.chosen_returns
    out = {"k_min": trainer.k_min, "forced_returns": forced, "chosen_returns": chosen,
           "forced_returns_pct": 100.0 * forced / (forced + chosen) if forced + chosen else None}
    if trainer.learned_returns:  # the termination objective's settings (fixed commitment's metrics unchanged)
        out.update(deliberation_cost=cfg.deliberation_cost, unit_bootstrap=cfg.unit_bootstrap,
                   centre_return_gap=cfg.centre_return_gap)
    return out


class _RouteCallback(BaseCallback):
    """Route 2's part of each update: the switching penalty on the completed calls' rewards (hard
    routing), the training wall clock."""

    def __init__(self, cfg: RouteConfig, extra: dict):
        super().__init__()
        self.cfg, self.extra = cfg, extra

    def on_rollout_start(self) -> None:
        self.start = time.perf_counter()

    def on_rollout_end(self, rollout: dict) -> None:
        if self.cfg.method == "hard" and self.cfg.switch_penalty > 0:
            apply_switch_penalty(rollout["calls"], self.extra["last"], self.cfg.switch_penalty)

    def on_update(self, stats: dict) -> bool:
        self.extra["wall_s"] += time.perf_counter() - self.start
        return True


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
    """Run a routed policy for N episodes: return, success, counted forward passes, routing behaviour (a
    policy trained with learned returns runs its return heads: calls end chosen or forced at k_max)."""
    cfg: RouteEvaluateConfig = ctx.config
    torch.set_num_threads(1)
    policy = load_routed(ctx.inputs["policy"])  # with its units' return heads where it learned returns
    env = make_task_env(policy.meta["env_id"], policy.meta["t_max"])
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
    env = make_task_env(meta["env_id"], meta["t_max"])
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


@report_section("route")
def report_learned_returns(ctx: ReportContext) -> list[str]:
    """The learned-returns table of a pipeline with `route` runs and no `route_evaluate` (else that section has it)."""
    if ctx.nodes("route_evaluate"):
        return []
    from synth.routing.report import _learned_returns

    return _learned_returns(ctx.runs)


@report_section("route_evaluate")
def report_routing(ctx: ReportContext) -> list[str]:
    """Tables 5.8-5.11 analogues from the pipeline's `route_evaluate` runs (:mod:`synth.routing.report`)."""
    from synth.routing.report import routing_section

    return routing_section(ctx)


__all__ = ["route", "route_evaluate", "apply_switch_penalty", "report_routing"]
