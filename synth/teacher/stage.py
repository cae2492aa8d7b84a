"""The ``teacher`` and ``rollouts`` stages: train (or load) pi_T, freeze it, roll out D.

teacher writes ``teacher.zip`` (the frozen best checkpoint, SB3 format), ``evaluation.json``
(200 episodes greedy and sampled), ``curve.csv`` and ``learning_curve.png``. While it trains,
``.ckpt/`` in the work folder holds the last and best checkpoints and the curve so far; a
killed run restarted with the same key resumes from the last one.

rollouts writes ``rollouts.npz`` (the dataset D) and ``episodes.csv``. See docs/ARTIFACTS.md.
"""

from __future__ import annotations

import logging
import os
import time
from pathlib import Path

import numpy as np
import pandas as pd

from synth.artifacts import load_json, save_json, save_npz, sha256_file
from synth.environments import resolve_env_id
from synth.errors import ArtifactError, StageError
from synth.pipeline.registry import StageContext, stage, summary
from synth.pipeline.store import Run
from synth.teacher.config import RolloutsConfig, TeacherConfig
from synth.teacher.core import (
    Episodes, carried_object, evaluate, make_teacher_env, policy_actor, policy_kwargs,
    run_episodes, spaces_mismatch, torch_threads,
)

log = logging.getLogger("synth")

TEACHER_FILE = "teacher.zip"
#: Offsets of the episode seeds of each use of the target env, so they never overlap.
VALIDATION_SEED, EVALUATION_SEED, HELD_OUT_SEED = 1_000_000, 2_000_000, 3_000_000
REPO_ROOT = Path(__file__).resolve().parents[2]
CURVE_COLUMNS = ["timesteps", "phase_env", "val_success", "val_return", "train_return", "wall_s"]


def load_policy(path: str | os.PathLike, env_id: str | None = None, t_max: int = 200):
    """Load an SB3 PPO ``.zip`` on CPU; with ``env_id``, check its spaces against the env's.

    Raises:
        ArtifactError: The file is missing or not a loadable SB3 PPO model.
        StageError: Its observation or action space does not fit ``env_id``.
    """
    from stable_baselines3 import PPO

    path = model_path(path)
    if not path.is_file():
        raise ArtifactError(f"cannot read teacher {path}: no such file")
    try:
        model = PPO.load(path, device="cpu")
    except Exception as exc:  # SB3 raises many types for a bad zip
        raise ArtifactError(f"cannot read teacher {path}: {exc}") from exc
    if env_id is not None:
        env = make_teacher_env(env_id, t_max)
        problem = spaces_mismatch(model.observation_space, model.action_space,
                                  env.observation_space, env.action_space)
        env.close()
        if problem:
            raise StageError(f"teacher {path} does not fit {resolve_env_id(env_id)}: {problem}")
    model.policy.set_training_mode(False)
    return model


def _vec_env(cfg: TeacherConfig, env_id: str, seed: int):
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    cls = SubprocVecEnv if cfg.vec_env == "subproc" else DummyVecEnv
    return make_vec_env(make_teacher_env, n_envs=cfg.n_envs, seed=seed, vec_env_cls=cls,
                        env_kwargs={"env_id": env_id, "t_max": cfg.t_max})


def _new_model(cfg: TeacherConfig, env):
    from stable_baselines3 import PPO

    return PPO("MlpPolicy", env, learning_rate=cfg.learning_rate, n_steps=cfg.n_steps,
               batch_size=cfg.batch_size, n_epochs=cfg.n_epochs, gamma=cfg.gamma,
               gae_lambda=cfg.gae_lambda, clip_range=cfg.clip_range, ent_coef=cfg.ent_coef,
               vf_coef=cfg.vf_coef, max_grad_norm=cfg.max_grad_norm,
               policy_kwargs=policy_kwargs(cfg.architecture), seed=cfg.seed, device="cpu", verbose=0)


def _save_atomic(model, path: Path) -> None:
    tmp = path.with_name(path.stem + ".tmp.zip")
    model.save(tmp)
    os.replace(tmp, path)


class _Trainer:
    """Periodic validation, best-checkpoint selection and checkpointing around ``PPO.learn``."""

    def __init__(self, ctx: StageContext):
        self.ctx, self.cfg = ctx, ctx.config
        self.ckpt = ctx.out / ".ckpt"
        self.ckpt.mkdir(parents=True, exist_ok=True)
        state_path = self.ckpt / "state.json"
        self.state = load_json(state_path) if state_path.is_file() else {
            "next_validation": 0, "best": None, "curve": [], "train_seconds": 0.0,
            "resumes": 0,
        }
        self.recent_returns: list[float] = []
        self.bar = None
        self._t0 = time.time()

    @property
    def resuming(self) -> bool:
        return (self.ckpt / "last.zip").is_file()

    def validate_and_checkpoint(self, model, phase: str) -> None:
        cfg = self.cfg
        t = int(model.num_timesteps)
        val = evaluate(model.policy, cfg.env_id, cfg.t_max, cfg.validate_episodes, cfg.reference_mode,
                       seed=VALIDATION_SEED + cfg.seed)
        elapsed = self.state["train_seconds"] + time.time() - self._t0
        row = {"timesteps": t, "phase_env": phase, "val_success": val.success_rate,
               "val_return": float(val.episode_return.mean()),
               "train_return": float(np.mean(self.recent_returns)) if self.recent_returns else None,
               "wall_s": round(elapsed, 1)}
        self.state["curve"].append(row)
        self.recent_returns = []
        score = [val.success_rate, row["val_return"]]
        if self.state["best"] is None or score > self.state["best"]["score"]:
            self.state["best"] = {"score": score, "timesteps": t}
            _save_atomic(model, self.ckpt / "best.zip")
        _save_atomic(model, self.ckpt / "last.zip")
        self.state["next_validation"] = t + cfg.validate_every
        self.state["train_seconds"] = elapsed
        self._t0 = time.time()
        save_json(self.ckpt / "state.json.tmp", self.state)
        os.replace(self.ckpt / "state.json.tmp", self.ckpt / "state.json")
        log.info("teacher: %d steps (%s) validation success %.2f return %.3f", t, phase,
                 val.success_rate, row["val_return"])

    def callback(self, phase: str):
        from stable_baselines3.common.callbacks import BaseCallback

        trainer = self

        class Validation(BaseCallback):
            def _on_rollout_start(self) -> None:
                if self.model.num_timesteps >= trainer.state["next_validation"]:
                    trainer.validate_and_checkpoint(self.model, phase)

            def _on_step(self) -> bool:
                for info in self.locals.get("infos", ()):
                    if "episode" in info:
                        trainer.recent_returns.append(float(info["episode"]["r"]))
                if trainer.bar is not None:
                    trainer.bar.update(self.training_env.num_envs)
                return True

        return Validation()

    def train(self):
        from stable_baselines3 import PPO

        cfg = self.cfg
        model = None
        if self.resuming:
            self.state["resumes"] += 1
            log.info("teacher: resuming from checkpoint at %d steps", self.state["curve"][-1]["timesteps"])
        self.bar = self.ctx.progress(total=cfg.total_timesteps, desc="teacher", unit="step")
        for index, (phase, end) in enumerate(zip(cfg.curriculum, cfg.phase_ends)):
            if model is not None and model.num_timesteps >= end:
                continue
            # A resumed run reseeds its envs (the episodes in flight at the kill are lost).
            env = _vec_env(cfg, phase.env_id, cfg.seed + 1000 * index + 100_000 * self.state["resumes"])
            if model is None:
                if self.resuming:
                    model = PPO.load(self.ckpt / "last.zip", env=env, device="cpu")
                    self.bar.update(int(model.num_timesteps))
                    if model.num_timesteps >= end:
                        env.close()
                        continue
                else:
                    model = _new_model(cfg, env)
            else:
                model.set_env(env)
            model.learn(end - model.num_timesteps, callback=self.callback(resolve_env_id(phase.env_id)),
                        reset_num_timesteps=False)
            env.close()
        if not self.state["curve"] or self.state["curve"][-1]["timesteps"] < model.num_timesteps:
            self.validate_and_checkpoint(model, resolve_env_id(cfg.curriculum[-1].env_id))
        self.bar.close()
        return model


def _loaded_files(cfg: TeacherConfig) -> dict[str, Path]:
    """``teacher.load`` is keyed on the file's content, not only its path."""
    return {"load": model_path(cfg.load)} if cfg.load is not None else {}


@stage("teacher", config=TeacherConfig, inputs=(), version="1", headline="success_sampled", resumable=True,
       files=_loaded_files)
def run(ctx: StageContext) -> dict:
    """Train a PPO teacher on MiniGrid (or load an SB3 .zip), freeze the best checkpoint, evaluate it."""
    cfg: TeacherConfig = ctx.config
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
        trainer = _Trainer(ctx)
        t0 = time.time()
        final = trainer.train()
        state = trainer.state
        os.replace(trainer.ckpt / "best.zip", ctx.out / TEACHER_FILE)
        curve = pd.DataFrame(state["curve"], columns=CURVE_COLUMNS)
        curve.to_csv(ctx.out / "curve.csv", index=False)
        _plot_curve(curve, ctx.out / "learning_curve.png", cfg)
        metrics.update(total_timesteps=int(final.num_timesteps), best_timesteps=state["best"]["timesteps"],
                       best_val_success=state["best"]["score"][0], resumes=state["resumes"],
                       train_seconds=round(state["train_seconds"], 1),
                       fps=round(final.num_timesteps / max(state["train_seconds"], 1e-9), 1),
                       this_session_seconds=round(time.time() - t0, 1))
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


def model_path(load: str | os.PathLike) -> Path:
    """Where ``teacher.load`` points: the path itself, or the same path under the repo root."""
    path = Path(load)
    if not path.is_file() and not path.is_absolute() and (REPO_ROOT / path).is_file():
        return REPO_ROOT / path
    return path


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


def teacher_of(ctx: StageContext):
    """The frozen teacher of the ``teacher`` input, its manifest metrics and config."""
    if "teacher" not in ctx.inputs:
        raise StageError(f"{ctx.node}: needs a `teacher` input")
    run = ctx.inputs["teacher"]
    model = load_policy(run.file(TEACHER_FILE))
    return model, run.metrics, run.manifest["config"]


@stage("rollouts", config=RolloutsConfig, inputs=("teacher",), version="1", headline="frames")
def rollouts(ctx: StageContext) -> dict:
    """Roll the frozen teacher out on its env and store D (obs, actions, rewards, probs, hidden, ...)."""
    with torch_threads(1):
        return _rollouts(ctx, ctx.config)


def _rollouts(ctx: StageContext, cfg: RolloutsConfig) -> dict:
    model, teacher_metrics, _ = teacher_of(ctx)
    env_id, t_max = teacher_metrics["env_id"], teacher_metrics["t_max"]
    mode = cfg.mode or teacher_metrics["reference_mode"]
    rng = np.random.default_rng(cfg.seed)
    seeds = [cfg.seed * 1_000_003 + i for i in range(10 * cfg.frames)]
    bar = ctx.progress(total=cfg.frames, desc="rollouts", unit="frame")
    eps = run_episodes(lambda: make_teacher_env(env_id, t_max), policy_actor(model.policy, mode, rng, True),
                       seeds, n_parallel=cfg.n_parallel, min_frames=cfg.frames, record=True,
                       probe=carried_object, progress=bar.update)
    bar.close()
    d = dataset_arrays(eps)
    save_npz(ctx.out / "rollouts.npz", **d)
    pd.DataFrame({"episode": np.arange(len(eps.episode_seed)), "seed": eps.episode_seed,
                  "return": eps.episode_return, "length": eps.episode_length,
                  "success": eps.episode_success}).to_csv(ctx.out / "episodes.csv", index=False)
    return {"frames": eps.frames, "episodes": len(eps.episode_seed), "success_rate": eps.success_rate,
            "return_mean": float(eps.episode_return.mean()), "mode": mode, "env_id": env_id}


def dataset_arrays(eps: Episodes) -> dict[str, np.ndarray]:
    """The arrays of ``rollouts.npz`` from recorded episodes (see docs/ARTIFACTS.md)."""
    lengths = eps.episode_length
    episode_index = np.repeat(np.arange(len(lengths), dtype=np.int32), lengths)
    starts = np.concatenate([[0], np.cumsum(lengths)[:-1]]).astype(np.int64)
    step_index = (np.arange(lengths.sum()) - np.repeat(starts, lengths)).astype(np.int32)
    return {
        "obs": eps.steps["obs"].astype(np.uint8),
        "actions": eps.steps["actions"].astype(np.int64),
        "rewards": eps.steps["rewards"].astype(np.float32),
        "episode_starts": step_index == 0,
        "step_index": step_index,
        "episode_index": episode_index,
        "probs": eps.steps["probs"].astype(np.float32),
        "hidden": eps.steps["hidden"].astype(np.float32),
        "carrying": eps.steps["carrying"].astype(np.int8),
        "episode_success": eps.episode_success,
        "episode_return": eps.episode_return,
        "episode_length": lengths,
        "episode_seed": eps.episode_seed,
    }


__all__ = ["run", "describe", "rollouts", "load_policy", "teacher_of", "dataset_arrays"]
