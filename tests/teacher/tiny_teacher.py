"""A tiny real teacher: the `quick` pipeline shrunk to a few seconds of PPO (shared by test folders)."""

from __future__ import annotations

from synth.pipeline.runner import load_pipeline, run_pipeline

#: Overrides that shrink the quick pipeline to a few seconds of real training.
TINY = [
    "teacher.curriculum=[{env_id: KeyCorridorS3R1, steps: 2048}, {env_id: KeyCorridorS3R2, steps: 2048}]",
    "teacher.n_envs=4", "teacher.n_steps=256", "teacher.batch_size=256",
    "teacher.validate_every=2048", "teacher.validate_episodes=4", "teacher.eval_episodes=6",
    "rollouts.frames=600", "rollouts.n_parallel=4",
    "masking.episodes=6", "masking.n_parallel=6",
]


def run_quick(root, targets, extra=()):
    """Run the tiny quick pipeline under ``root`` up to ``targets``."""
    pipeline = load_pipeline("quick", overrides=[*TINY, *extra], root=str(root))
    return run_pipeline(pipeline, targets, quiet=True)
