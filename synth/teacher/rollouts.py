"""The ``rollouts`` stage: roll the frozen teacher out on its env and store the dataset D.

It lives apart from :mod:`synth.teacher.stage` so that its code-aware key (synth/pipeline/code.py)
covers what rolling a teacher out runs (the episode loop, the loading code, the env), not the PPO
training code: a change to the teacher's trainer does not rerun the rollouts of a loaded teacher.
rollouts writes ``rollouts.npz`` (the dataset D) and ``episodes.csv``. See docs/ARTIFACTS.md.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from synth.artifacts import save_npz
from synth.envs.families import env_family
from synth.pipeline.registry import StageContext, stage
from synth.teacher.config import RolloutsConfig
from synth.teacher.core import (
    dataset_arrays,
    policy_actor,
    run_episodes,
    torch_threads,
)
from synth.teacher.loading import teacher_of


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
    plugin = env_family(env_id)  # the env, its success rule and its probe (MiniGrid: what the agent carries)
    bar = ctx.progress(total=cfg.frames, desc="rollouts", unit="frame")
    eps = run_episodes(plugin.make_fn(t_max), policy_actor(model.policy, mode, rng, True),
                       seeds, n_parallel=cfg.n_parallel, min_frames=cfg.frames, record=True,
                       probe=plugin.probe, progress=bar.update, success=plugin.success)
    bar.close()
    d = dataset_arrays(eps, model.observation_space.dtype)
    save_npz(ctx.out / "rollouts.npz", **d)
    pd.DataFrame({"episode": np.arange(len(eps.episode_seed)), "seed": eps.episode_seed,
                  "return": eps.episode_return, "length": eps.episode_length,
                  "success": eps.episode_success}).to_csv(ctx.out / "episodes.csv", index=False)
    return {"frames": eps.frames, "episodes": len(eps.episode_seed), "success_rate": eps.success_rate,
            "return_mean": float(eps.episode_return.mean()), "mode": mode, "env_id": env_id}


