"""The `finetune` and `evaluate` stages of the synthesis pipeline."""

from __future__ import annotations

import numpy as np
import pandas as pd
import torch

from synth.artifacts import load_state_dict, save_json, save_state_dict
from synth.nets.student import load_student, save_student
from synth.graph import Executor, PolicyGraph, format_metrics, format_trace, trace_metrics
from synth.pipeline.registry import StageContext, report_section, stage, summary
from synth.pipeline.store import TENSORBOARD_DIR, Run
from synth.finetune.config import EvaluateConfig, FinetuneConfig
from synth.finetune.report import evaluation_section
from synth.ppo.agent import PPO
from synth.ppo.agent import executable_graph as build_graph
from synth.ppo.callbacks import BaseCallback, ProgressBarCallback, ResumeCallback
from synth.report.context import ReportContext
from synth.ppo.episodes import EVAL_SEED  # evaluation episodes never reuse training or rollout seeds
from synth.ppo.pools import load_return_heads
from synth.envs.families import env_family, make_stage_env
from synth.errors import ConfigError

VALIDATION_EVAL_SEED = 6_000_000  # episodes for choosing settings, disjoint from the reported ones
#: Parameter counts a student artifact states; every evaluation copies them into its metrics.
PARAM_FIELDS = ("student_params", "pool_params", "router_params", "router_frozen_params", "match",
                "matched_params", "router_encoder")



def _teacher_probs_fn(ctx: StageContext):
    from synth.nets.sb3 import action_probs
    from synth.teacher.loading import TEACHER_FILE, load_policy

    policy = load_policy(ctx.inputs["teacher"].file(TEACHER_FILE)).policy

    def probs(obs: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            return action_probs(policy, torch.as_tensor(obs, dtype=torch.float32)).numpy()

    return probs


class ReturnSuccess(BaseCallback):
    """Counts a training episode successful by its env family's return threshold (CartPole-v1: a return of 475)
    rather than by the trainer's own rule (its last reward positive: MiniGrid's, which every CartPole episode
    meets), before the episode joins the curve's ``train_success``."""

    def __init__(self, threshold: float):
        super().__init__()
        self.threshold = threshold

    def on_rollout_end(self, rollout: dict) -> None:
        rollout["episodes"] = [(r, r >= self.threshold) for r, _ in rollout["episodes"]]


def _success_callbacks(env_id: str) -> list[BaseCallback]:
    """:class:`ReturnSuccess` where the env's family counts success by a return threshold, else none."""
    try:
        threshold = env_family(env_id).return_threshold
    except ConfigError:  # an env no family takes (a route 2 pool's): the trainer's rule
        return []
    return [] if threshold is None else [ReturnSuccess(threshold)]


@stage("finetune", config=FinetuneConfig, inputs=("student", "teacher"), version="2",
       headline="success_rate_last", resumable=True)
def finetune(ctx: StageContext) -> dict:
    """PPO on the whole graph: router on call-level transitions, specialists on unit-local steps."""
    cfg: FinetuneConfig = ctx.config
    torch.set_num_threads(cfg.torch_threads)
    router, specialists, meta = load_student(ctx.inputs["student"])
    horizon = cfg.horizon or meta["horizon"]
    env_id, t_max = meta["env_id"], meta["t_max"]
    agent = PPO((router, specialists), lambda i: make_stage_env(env_id, t_max), config=cfg, horizon=horizon,
                teacher=_teacher_probs_fn(ctx) if cfg.imitation_coef > 0 else None,
                tensorboard_log=ctx.out / TENSORBOARD_DIR)  # tb/<node>: TensorBoard names it
    ckpt = ctx.out / ".ckpt" / "state.pt"
    if ckpt.is_file():
        if not agent.set_training_state(load_state_dict(ckpt)):
            ctx.inexact_resume("its envs cannot be checkpointed (not MiniGrid): the episodes in flight were "
                               "lost and new ones started")
        ctx.log.info("%s: resumed at update %d (%d steps)", ctx.node, agent.num_updates, agent.num_timesteps)
    try:  # a curve row every curve_every updates, a checkpoint every checkpoint_every
        agent.learn(cfg.total_timesteps - agent.num_timesteps, log_interval=cfg.curve_every, tb_log_name=ctx.node,
                    callback=[*_success_callbacks(env_id),
                              ProgressBarCallback(lambda total: ctx.progress(total=total, desc="finetune", unit="step")),
                              ResumeCallback(ckpt, cfg.checkpoint_every)])
    finally:  # interrupted too: the env stepper child is stopped, not left to its owner's exit
        agent.close()
    trainer = agent.trainer
    meta = {**meta, "horizon": horizon, "finetuned_steps": trainer.state.steps, "k_min": trainer.k_min}
    save_student(ctx.out, router, specialists, meta)
    if trainer.return_heads is not None:
        save_state_dict(ctx.out / "return_heads.pt", trainer.return_heads.state_dict())
    curve = pd.DataFrame(trainer.state.curve)
    curve.to_csv(ctx.out / "curve.csv", index=False)
    _plot_curve(curve, ctx.out / "learning_curve.png", ctx.node)
    last = trainer.state.curve[-1] if trainer.state.curve else {}
    forced, chosen = trainer.state.forced_returns, trainer.state.chosen_returns
    return {"steps": trainer.state.steps, "updates": trainer.state.update, "horizon": horizon, "k_min": trainer.k_min,
            "success_rate_last": last.get("train_success", 0.0), "return_last": last.get("train_return", 0.0),
            "forced_returns": forced, "chosen_returns": chosen, "env_workers": trainer.env_workers,
            "forced_returns_pct": 100.0 * forced / (forced + chosen) if forced + chosen else None}


def _plot_curve(curve: pd.DataFrame, path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 3.2))
    if len(curve):
        ax.plot(curve["steps"], curve["train_success"], label="success (last 100 train episodes)")
        ax.plot(curve["steps"], curve["train_return"], label="return")
    ax.set_xlabel("fine-tuning env steps")
    ax.set_title(title)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


@stage("evaluate", config=EvaluateConfig, inputs=("student", "teacher"), version="1", headline="success_rate")
def evaluate(ctx: StageContext) -> dict:
    """Run the student graph for N episodes in the teacher's reference mode and measure its traces."""
    cfg: EvaluateConfig = ctx.config
    torch.set_num_threads(1)
    router, specialists, meta = load_student(ctx.inputs["student"])
    heads = load_return_heads(ctx.inputs["student"], specialists, meta)  # None unless k_min < horizon
    if cfg.unit is not None:
        router, specialists, heads, meta = _one_unit(cfg.unit, specialists, meta)
    mode = meta["reference_mode"] if cfg.mode == "reference" else cfg.mode
    base = (VALIDATION_EVAL_SEED if cfg.split == "validation" else EVAL_SEED) + cfg.seed * 10_000
    graph = build_graph(router, specialists, meta["horizon"], greedy=mode == "greedy", seed=cfg.seed,
                        return_heads=heads, k_min=meta.get("k_min"))
    episodes = _episodes(ctx, graph, meta, base, cfg.episodes, "evaluate")
    units = [f"s{i}" for i in range(len(specialists))]
    metrics = trace_metrics(episodes, units)
    alone = {"unit": cfg.unit, "env_id": meta["env_id"]} if cfg.unit is not None else {}
    metrics.update(mode=mode, kind=meta["kind"], k=meta["k"], horizon=meta["horizon"], split=cfg.split,
                   success_pct=100 * metrics["success_rate"], **alone, **{f: meta[f] for f in PARAM_FIELDS if f in meta})
    metrics[f"success_pct_{mode}"], metrics[f"return_{mode}"] = metrics["success_pct"], metrics["return_mean"]
    if cfg.both_modes:
        other = "sampled" if mode == "greedy" else "greedy"
        graph_other = build_graph(router, specialists, meta["horizon"], greedy=other == "greedy", seed=cfg.seed,
                                  return_heads=heads, k_min=meta.get("k_min"))
        m_other = trace_metrics(_episodes(ctx, graph_other, meta, base, cfg.episodes, f"evaluate ({other})"), units)
        metrics[f"success_pct_{other}"], metrics[f"return_{other}"] = 100 * m_other["success_rate"], m_other["return_mean"]
    save_json(ctx.out / "metrics.json", metrics)
    pd.DataFrame({"episode": range(len(episodes)), "return": [e.total_return for e in episodes],
                  "length": [e.length for e in episodes], "success": [e.success for e in episodes]}
                 ).to_csv(ctx.out / "episodes.csv", index=False)
    save_json(ctx.out / "traces.json", [{"episode": i, "calls": [r.to_dict() for r in e.trace], "acting": e.acting}
                                        for i, e in enumerate(episodes[:20])])
    if cfg.strip_frames and router is not None:
        _call_trace_strip(ctx, graph, meta, base, cfg, episodes)
    return metrics


def _one_unit(unit: int, specialists: list, meta: dict) -> tuple[None, list, None, dict]:
    """``EvaluateConfig.unit``: the student's unit ``unit`` alone (no router, no return head), as a
    single-unit student of the same env and reference mode."""
    if meta["kind"] != "graph" or not 0 <= unit < len(specialists):
        raise ConfigError(f"unit: expected a unit of a graph student (0 <= unit < {len(specialists)}), got {unit} "
                          f"for a {meta['kind']} student")
    net = specialists[unit]
    rest = {f: v for f, v in meta.items() if f not in PARAM_FIELDS}
    return None, [net], None, {**rest, "kind": "unit", "k": 1, "k_min": None,
                               "student_params": sum(p.numel() for p in net.parameters())}


def _episodes(ctx: StageContext, graph: PolicyGraph, meta: dict, base: int, n: int, desc: str) -> list:
    """``n`` episodes of ``graph`` on the student's env, episode i seeded ``base + i``."""
    env = make_stage_env(meta["env_id"], meta["t_max"])
    executor = Executor(graph, record_buffers=False)
    episodes = [executor.run_episode(env, seed=base + i) for i in ctx.progress(range(n), desc=desc, unit="ep")]
    env.close()
    return episodes


def _call_trace_strip(ctx, graph, meta, base, cfg, episodes) -> None:
    """Fig. 5.12 analogue: frames of one episode with the active specialist over time."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pick = next((i for i, e in enumerate(episodes) if e.success), 0)
    env = make_stage_env(meta["env_id"], meta["t_max"])
    env.unwrapped.render_mode = "rgb_array"
    ep = Executor(graph, record_buffers=False).run_episode(env, seed=base + pick,
                                                           keep_frames=True)
    env.close()
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch

    from synth.report.style import BODY_PT, UNIT_COLOURS, regime_name, unit_colour

    k = meta["k"]
    at = np.linspace(0, max(ep.length - 1, 0), num=min(cfg.strip_frames, ep.length or 1)).astype(int)
    # drawn 10 in wide at 100 dpi, the width REPORT.html shows it at, so its text is the page's body size
    per_row = min(len(at), 6)
    rows = -(-len(at) // per_row)
    frame_h = 10 / per_row * ep.frames[0].shape[0] / ep.frames[0].shape[1]
    height = rows * (frame_h + 0.35) + 1.5
    fig = plt.figure(figsize=(10, height))
    for j, t in enumerate(at):
        row, col = divmod(j, per_row)
        top = 1 - (row * (frame_h + 0.35) + 0.3) / height
        ax = fig.add_axes([col / per_row + 0.003, top - frame_h / height, 1 / per_row - 0.006, frame_h / height])
        ax.imshow(ep.frames[t])
        unit = ep.acting[t] if t < len(ep.acting) else ep.acting[-1]
        ax.set_title(f"t={t}: {unit}", fontsize=BODY_PT, color=unit_colour(unit), pad=2)
        ax.axis("off")
    ax = fig.add_axes([0.03, 0.75 / height, 0.94, 0.3 / height])
    ax.imshow(np.array([[int(u[1:]) for u in ep.acting]]), aspect="auto", cmap=ListedColormap(UNIT_COLOURS),
              vmin=-0.5, vmax=len(UNIT_COLOURS) - 0.5, interpolation="nearest")
    ax.plot(at, np.full(len(at), -0.5), "kv", ms=5, clip_on=False)  # the frames shown above
    ax.set_yticks([])
    ax.tick_params(labelsize=BODY_PT - 1)
    ax.set_xlabel(f"step; colour: the acting unit over {ep.length} steps (K={k}, H={meta['horizon']}, "
                  f"{'success' if ep.success else 'failure'}; triangles: the frames above)", fontsize=BODY_PT)
    ax.legend(handles=[Patch(color=unit_colour(i), label=f"s{i} = {regime_name(i).split(' (')[0]}") for i in range(k)],
              loc="lower center", bbox_to_anchor=(0.5, 1.0), ncol=min(k, 6), fontsize=BODY_PT - 1, frameon=False)
    fig.savefig(ctx.out / "call_trace.png", dpi=100)
    plt.close(fig)
    (ctx.out / "call_trace.txt").write_text(format_trace(ep.trace) + "\n")


@summary("finetune")
def describe_finetune(run: Run) -> str:
    m = run.metrics
    returns = ""
    if m.get("forced_returns_pct") is not None:  # calls completed in training, those cut by an episode's end aside
        returns = (f"; forced returns {m['forced_returns_pct']:.1f}% of {m['forced_returns'] + m['chosen_returns']} "
                   f"(k_min={m.get('k_min', m['horizon'])}, k_max={m['horizon']})")
    return (f"{m['steps']} steps in {m['updates']} updates (H={m['horizon']}); last 100 training episodes: "
            f"success {m['success_rate_last']:.3f}, return {m['return_last']:.3f}{returns}")


@report_section("finetune")
def report_finetune(ctx: ReportContext) -> list[str]:
    """The learning curves of each fine-tuning row (its seeds together, the teacher's level marked), and the
    trainer's diagnostics over them (:func:`synth.finetune.report.finetune_section`)."""
    # imported here: the module's import lines enter its runs' keys, this function does not (synth/pipeline/code.py)
    from synth.finetune.report import finetune_section

    return finetune_section(ctx)


@summary("evaluate")
def describe_evaluate(run: Run) -> str:
    m = run.metrics
    return (f"{m['kind']} K={m['k']} H={m['horizon']} over {m['episodes']} episodes ({m['mode']}): "
            f"success {m['success_pct']:.1f}%, return {m['return_mean']:.3f}\n{format_metrics(m)}")


@report_section("evaluate")
def report_evaluate(ctx: ReportContext) -> list[str]:
    """Table 5.4 / 5.5 analogues (``report.tables`` of the pipeline) and the call traces."""
    return evaluation_section(ctx)


__all__ = ["finetune", "evaluate", "build_graph"]
