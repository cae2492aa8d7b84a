"""The ``teacher`` stage: train (or load) pi_T and freeze it (the ``rollouts`` stage, which rolls it
out, is :mod:`synth.teacher.rollouts`).

teacher writes ``teacher.zip`` (the frozen best checkpoint, SB3 format), ``evaluation.json``
(200 episodes greedy and sampled), ``curve.csv`` and ``learning_curve.png``. While it trains,
``.ckpt/`` in the work folder holds the last and best checkpoints and the curve so far; a
killed run restarted with the same key resumes from the last one and ends with the same bytes
(:mod:`synth.teacher.training`).

rollouts writes ``rollouts.npz`` (the dataset D) and ``episodes.csv``. See docs/ARTIFACTS.md.
"""

from __future__ import annotations

import logging
import os
import time
from pathlib import Path

import pandas as pd

from synth.artifacts import save_json, sha256_file
from synth.envs.minigrid import resolve_env_id
from synth.pipeline.registry import StageContext, report_section, stage, summary
from synth.pipeline.store import TENSORBOARD_DIR, Run
from synth.report.context import ReportContext, short_key
from synth.teacher.config import TeacherConfig
from synth.teacher.core import (
    EVALUATION_SEED,
    evaluate,
    torch_threads,
)
from synth.teacher.loading import TEACHER_FILE, load_policy, model_path
from synth.teacher.report import paper_teacher_line, teacher_section_across
from synth.teacher.training import CURVE_COLUMNS, TeacherTrainer

log = logging.getLogger(__name__)



def _loaded_files(cfg: TeacherConfig) -> dict[str, Path]:
    """``teacher.load`` is keyed on the file's content, not only its path."""
    return {"load": model_path(cfg.load)} if cfg.load is not None else {}


def _loaded_code(cfg: TeacherConfig) -> tuple[str, ...] | None:
    """A loaded teacher depends on the loading code only: it keeps hitting when training code changes."""
    return ("synth.teacher.loading",) if cfg.load is not None else None


def _cpus(cfg: TeacherConfig) -> int:
    """Cores a run uses: one per env with subprocess envs, else its torch threads (and one more for a
    forked env worker)."""
    if cfg.load is not None:
        return cfg.torch_threads
    return cfg.n_envs if cfg.vec_env == "subproc" else cfg.torch_threads + cfg.workers(load=False)


@stage("teacher", config=TeacherConfig, inputs=(), version="1", headline="success_sampled", resumable=True,
       files=_loaded_files, code=_loaded_code, num_cpus=_cpus)
def run(ctx: StageContext) -> dict:
    """Train a PPO teacher on MiniGrid (or load an SB3 .zip), freeze the best checkpoint, evaluate it."""
    cfg: TeacherConfig = ctx.config.resolved()  # env_workers: auto looks at the cores once, now
    with torch_threads(cfg.torch_threads):
        return _teacher(ctx, cfg)


def _teacher(ctx: StageContext, cfg: TeacherConfig) -> dict:
    metrics: dict = {"env_id": resolve_env_id(cfg.env_id), "reference_mode": cfg.reference_mode,
                     "t_max": cfg.t_max}
    if cfg.load is not None:
        model = load_policy(cfg.load, cfg.env_id, cfg.t_max)
        model.save(ctx.out / TEACHER_FILE)
        metrics.update(loaded_from=str(cfg.load), loaded_sha256=sha256_file(model_path(cfg.load)),
                       total_timesteps=int(model.num_timesteps))
    else:
        trainer = TeacherTrainer(cfg, ctx.out / ".ckpt", progress=ctx.progress,
                                 tensorboard_log=str(ctx.out / TENSORBOARD_DIR / ctx.node))  # tb/<node>: TensorBoard names it
        t0 = time.time()
        final = trainer.train()
        state = trainer.state
        os.replace(trainer.best_path, ctx.out / TEACHER_FILE)
        curve = pd.DataFrame(state["curve"], columns=CURVE_COLUMNS)
        curve.to_csv(ctx.out / "curve.csv", index=False)
        _plot_curve(curve, ctx.out / "learning_curve.png", cfg)
        # a stopped run counts the steps it trained to its last checkpoint (the vector step after it that
        # sees the stop is not training, and a run resumed after the stop never takes it)
        steps = (state.get("stopped") or {}).get("timesteps", int(final.num_timesteps))
        metrics.update(total_timesteps=steps, best_timesteps=state["best"]["timesteps"],
                       validation_wall_s=[row["wall_s"] for row in state["curve"]],
                       best_val_success=state["best"]["score"][0], resumes=state["resumes"],
                       stopped_at=(state.get("stopped") or {}).get("timesteps"),
                       train_seconds=round(state["train_seconds"], 1),
                       fps=round(steps / max(state["train_seconds"], 1e-9), 1),
                       this_session_seconds=round(time.time() - t0, 1), env_workers=cfg.workers())
        model = load_policy(ctx.out / TEACHER_FILE)
    evaluation = {}
    for mode in ("greedy", "sampled"):
        eps = evaluate(model.policy, cfg.env_id, cfg.t_max, cfg.eval_episodes, mode,
                       seed=EVALUATION_SEED + cfg.seed)
        evaluation[mode] = {"success": eps.episode_success.tolist(), "return": eps.episode_return.tolist(),
                            "length": eps.episode_length.tolist(), "seed": eps.episode_seed.tolist()}
        metrics[f"success_{mode}"] = eps.success_rate
        metrics[f"return_{mode}"] = float(eps.episode_return.mean())
        metrics[f"length_{mode}"] = float(eps.episode_length.mean())
    metrics["eval_episodes"] = cfg.eval_episodes
    metrics["success_reference"] = metrics[f"success_{cfg.reference_mode}"]
    save_json(ctx.out / "evaluation.json", evaluation)
    return metrics


def _plot_curve(curve: pd.DataFrame, path: Path, cfg: TeacherConfig) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 3.5))
    ax.plot(curve["timesteps"], curve["val_success"], marker="o", ms=3,
            label=f"validation success ({cfg.reference_mode}, {cfg.validate_episodes} ep.)")
    for end in cfg.phase_ends[:-1]:
        ax.axvline(end, color="grey", ls=":", lw=1)
    ax.set_xlabel("env steps")
    ax.set_ylabel(f"success on {resolve_env_id(cfg.env_id)}")
    ax.set_ylim(-0.02, 1.02)
    ax.legend(loc="upper left", fontsize=8)
    ax.set_title("teacher learning curve (dotted: curriculum phase ends)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


@summary("teacher")
def describe(run: Run) -> str:
    """The 200-episode evaluation and where the learning curve is."""
    m = run.metrics
    lines = [f"teacher on {m['env_id']} (T_max {m['t_max']}), {m.get('total_timesteps', '?')} steps"]
    if "loaded_from" in m:
        lines.append(f"loaded from {m['loaded_from']} (sha256 {m['loaded_sha256'][:12]})")
    else:
        lines.append(f"best checkpoint at {m['best_timesteps']} steps (validation success "
                     f"{m['best_val_success']:.2f}); {m['fps']:.0f} steps/s, {m['resumes']} resumes")
    for mode in ("greedy", "sampled"):
        lines.append(f"{mode:>8}: success {m[f'success_{mode}']:.1%}  return {m[f'return_{mode}']:.3f}  "
                     f"length {m[f'length_{mode}']:.1f}  over {m['eval_episodes']} episodes")
    lines.append(f"later stages roll the teacher out {m['reference_mode']} (reference_mode)")
    if (run.path / "learning_curve.png").is_file():
        lines.append(f"learning curve: {run.path / 'learning_curve.png'}")
    return "\n".join(lines)


@report_section("teacher")
def report(ctx: ReportContext) -> list[str]:
    """Each teacher node: greedy and sampled evaluation, reference mode, learning curve."""
    md: list[str] = []
    for name in ctx.nodes("teacher"):
        run = ctx.runs[name]
        m = run.metrics
        md += [f"## Teacher `{name}`", "",
               "| env | budget (steps) | mode | return | success (%) | episodes | key |", "|---|---|---|---|---|---|---|"]
        for mode in ("greedy", "sampled"):
            md.append(f"| {m.get('env_id')} | {m.get('total_timesteps', m.get('steps', '-'))} | {mode} | "
                      f"{m.get(f'return_{mode}', float('nan')):.3f} | {100 * m.get(f'success_{mode}', float('nan')):.1f} | "
                      f"{m.get('eval_episodes', '-')} | `{short_key(run)}` |")
        md += ["", f"Later stages roll the teacher out **{m.get('reference_mode')}** (its reference mode).", ""]
        md += paper_teacher_line(m.get("env_id"))
        from synth.teacher.report import teacher_figure  # read-only: enters no key (synth/pipeline/code.py)

        fig = teacher_figure(ctx, name, run)
        if fig:
            md += [f"![teacher learning curve]({fig})", ""]
        ctx.data.setdefault("teacher", {})[name] = m
    return md


@report_section("teacher", across=True)
def report_across(ctx: ReportContext) -> list[str]:
    """Every run of the report's teacher nodes: references, learning curves, time to a validation success."""
    return teacher_section_across(ctx)
