"""Loading a frozen teacher: an SB3 PPO ``.zip`` from a path or from a finished teacher run.

Other stages load their teacher through here, so importing a loader registers no stage.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

from synth.envs.families import env_family
from synth.envs.minigrid import resolve_env_id
from synth.errors import ArtifactError, StageError
from synth.teacher.core import spaces_mismatch

if TYPE_CHECKING:
    from synth.pipeline.registry import StageContext

TEACHER_FILE = "teacher.zip"
"""The frozen best checkpoint inside a teacher run."""
REPO_ROOT = Path(__file__).resolve().parents[2]


def model_path(load: str | os.PathLike) -> Path:
    """Where ``teacher.load`` points: the path itself, or the same path under the repo root."""
    path = Path(load)
    if not path.is_file() and not path.is_absolute() and (REPO_ROOT / path).is_file():
        return REPO_ROOT / path
    return path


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
        env = env_family(env_id).make(t_max)
        problem = spaces_mismatch(model.observation_space, model.action_space,
                                  env.observation_space, env.action_space)
        env.close()
        if problem:
            raise StageError(f"teacher {path} does not fit {resolve_env_id(env_id)}: {problem}")
    model.policy.set_training_mode(False)
    return model


def teacher_of(ctx: StageContext) -> tuple[Any, dict, dict]:
    """The frozen teacher of a stage's ``teacher`` input, its manifest metrics and config."""
    if "teacher" not in ctx.inputs:
        raise StageError(f"{ctx.node}: needs a `teacher` input")
    run = ctx.inputs["teacher"]
    model = load_policy(run.file(TEACHER_FILE))
    return model, run.metrics, run.manifest["config"]
