"""Configs of the ``teacher`` and ``rollouts`` stages (Section 5.6, "Experimental design").

Budgets and T_max per environment follow Table 5.2 (KeyCorridorS3R3 3M / 200, FourRooms
1M / 300, UnlockPickup 3M / 500, MemoryS13 1.5M / 200). The teacher's training budget is a
curriculum: a list of ``(env_id, steps)`` phases whose steps add up to the budget; the last
phase's env is usually the target env. Derived values (the total budget, ...) are properties.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Literal

from synth.errors import ConfigError
from synth.envs.families import env_family
from synth.envs.minigrid import resolve_env_id
from synth.pipeline.config import UNKEYED, check_positive
from synth.pipeline.cores import env_worker_pays, share_of_cores

Architecture = Literal["cnn", "mlp", "nature"]
ActionMode = Literal["sampled", "greedy"]
VecEnvKind = Literal["dummy", "subproc"]


def check_teacher_env(env_id: str, field_name: str = "env_id") -> str:
    """The full id of ``env_id`` if the synthesis stages can take it (an env family takes it,
    :func:`synth.envs.families.env_family`: a MiniGrid env through its 7x7x3 egocentric view, or one of
    gymnasium's own envs with a Box observation and a Discrete action space), else one ConfigError line
    naming what it is and what is supported."""
    return env_family(env_id, field_name).env_id


@dataclass(frozen=True)
class CurriculumPhase:
    """One phase of the teacher's training: train on ``env_id`` for ``steps`` env steps."""

    env_id: str
    """Env trained on in this phase: a MiniGrid env (short ids such as ``KeyCorridorS3R1`` accepted) or one of
    gymnasium's own Box/Discrete envs (``CartPole-v1``)."""
    steps: int
    """Environment steps of this phase (summed over the vectorised envs)."""

    def __post_init__(self):
        check_teacher_env(self.env_id, "curriculum")
        if self.steps < 1:
            raise ConfigError(f"curriculum: steps of {self.env_id} must be positive, got {self.steps}")


#: The recipe that made a competent KeyCorridorS3R3 teacher here at the paper's 3M budget:
#: 400k steps on S3R1, 600k on S3R2, then 2M on the target S3R3.
KEYCORRIDOR_CURRICULUM = (
    CurriculumPhase("MiniGrid-KeyCorridorS3R1-v0", 400_000),
    CurriculumPhase("MiniGrid-KeyCorridorS3R2-v0", 600_000),
    CurriculumPhase("MiniGrid-KeyCorridorS3R3-v0", 2_000_000),
)


@dataclass(frozen=True)
class TeacherConfig:
    """A PPO teacher (stable-baselines3) on a MiniGrid task's 7x7x3 egocentric image, or on the observation of
    any env an env family takes (:mod:`synth.envs.families`: CartPole's 4-vector with ``architecture: mlp``)."""

    env_id: str = "MiniGrid-KeyCorridorS3R3-v0"
    """Target env: validation, the 200-episode reference and every later stage run on it (a MiniGrid env or one
    of gymnasium's own Box/Discrete envs; one of the curriculum's envs)."""
    curriculum: tuple[CurriculumPhase, ...] = KEYCORRIDOR_CURRICULUM
    """Training phases ``[{env_id, steps}, ...]`` run in order; their steps add up to the budget."""
    t_max: int = 200
    """Episode step limit T_max (Table 5.2), applied to every phase and every evaluation."""
    architecture: Architecture = "cnn"
    """``cnn``: the paper's conv16 2x2 / conv32 2x2 / fc64 (an image ``(H, W, C)``, MiniGrid's view); ``mlp``:
    memoryless fc64 / fc64 (MemoryS13, and vector observations such as CartPole's); ``nature``: the chapter's
    pixel CNN (conv 32 8x8 s4 / 64 4x4 s2 / 64 3x3 s1 / fc 256) on channel-first frames (ViZDoom basic)."""
    load: str | None = None
    """Path of an existing SB3 PPO ``.zip`` to use instead of training (spaces are checked)."""
    n_envs: int = 8
    """Parallel training envs."""
    vec_env: VecEnvKind = "dummy"
    """SB3 vector env: ``dummy`` (one process) or ``subproc`` (one process per env)."""
    env_workers: int | Literal["auto"] = field(default="auto", metadata=UNKEYED)
    """``dummy`` only. 0: every env stepped in this process; 1: a forked process steps the upper half of
    the envs while this one steps the lower half, on the second core (the same episodes, samples and
    parameters either way, so not part of the cache key); ``auto`` (default): 1 where the stage has a
    second core free when it starts (its ``-j`` share and affinity mask hold two or more cores and other
    processes leave them free: :func:`synth.pipeline.cores.env_worker_pays`), else 0."""
    learning_rate: float = 3e-4
    """Adam learning rate (constant)."""
    n_steps: int = 2048
    """Rollout length per env between PPO updates."""
    batch_size: int = 256
    """PPO minibatch size."""
    n_epochs: int = 4
    """PPO epochs per update."""
    gamma: float = 0.99
    """Discount factor."""
    gae_lambda: float = 0.95
    """GAE lambda."""
    clip_range: float = 0.2
    """PPO clipping epsilon."""
    ent_coef: float = 0.01
    """Entropy bonus coefficient (SB3's default 0.0 never leaves 0% success on KeyCorridorS3R3)."""
    vf_coef: float = 0.5
    """Value loss coefficient."""
    max_grad_norm: float = 0.5
    """Gradient clipping norm."""
    validate_every: int = 100_000
    """Env steps between short validations on ``env_id`` (the best one is frozen); also the checkpoint period."""
    validate_episodes: int = 40
    """Episodes per short validation, in ``reference_mode``."""
    eval_episodes: int = 200
    """Episodes of the final re-evaluation of the frozen best checkpoint, greedy and sampled."""
    stop_at_success: float | None = None
    """Stopping rule of a teacher of a given strength: stop at the first validation on ``env_id``
    (``validate_episodes`` episodes in ``reference_mode``, every ``validate_every`` steps) whose success
    reaches this value, and freeze that checkpoint (not the best one). None trains the whole budget."""
    reference_mode: ActionMode = "sampled"
    """Action mode later stages roll the teacher out in (MiniGrid policies often loop when greedy)."""
    torch_threads: int = 1
    """torch intra-op threads while training (small nets are fastest single-threaded)."""
    seed: int = 0
    """Seed of PPO, of the training envs and of the evaluations."""

    def __post_init__(self):
        target = check_teacher_env(self.env_id)
        shape = env_family(target).observation_shape
        if self.architecture in ("cnn", "nature") and len(shape) != 3:
            layout = "(H, W, C)" if self.architecture == "cnn" else "(C, H, W)"
            raise ConfigError(f"architecture: {self.architecture} takes an image observation {layout}; {target}'s "
                              f"is {tuple(shape)}: set architecture mlp")
        if not self.curriculum and self.load is None:
            raise ConfigError("curriculum: needs at least one {env_id, steps} phase (or set `load`)")
        trained = list(dict.fromkeys(resolve_env_id(p.env_id) for p in self.curriculum))
        if self.load is None and target not in trained:  # else it trains on one env and is validated on another
            raise ConfigError(f"curriculum: trains on {', '.join(trained)} but env_id is {target} (validation, the "
                              "reference and every later stage run on env_id): set both, e.g. --set "
                              f"teacher.curriculum.{len(self.curriculum) - 1}.env_id={self.env_id}")
        check_positive(self, "t_max", "n_envs", "n_steps", "batch_size", "n_epochs", "validate_every",
                       "validate_episodes", "eval_episodes", "torch_threads")
        if self.batch_size > self.n_steps * self.n_envs:
            raise ConfigError(f"batch_size: expected at most n_steps * n_envs = {self.n_steps * self.n_envs}, "
                              f"got {self.batch_size}")
        for name in ("gamma", "gae_lambda"):
            if not 0.0 < getattr(self, name) <= 1.0:
                raise ConfigError(f"{name}: expected a value in (0, 1], got {getattr(self, name)}")
        if self.stop_at_success is not None and not 0.0 < self.stop_at_success <= 1.0:
            raise ConfigError(f"stop_at_success: expected a success rate in (0, 1] or null, got {self.stop_at_success}")
        if self.learning_rate <= 0:
            raise ConfigError(f"learning_rate: expected a positive value, got {self.learning_rate}")
        if self.env_workers not in (0, 1, "auto"):
            raise ConfigError(f"env_workers: expected 0, 1 or auto, got {self.env_workers!r}")
        if self.env_workers == 1 and (self.vec_env != "dummy" or self.n_envs < 2):
            raise ConfigError(f"env_workers: 1 splits a `dummy` vec_env of at least 2 envs, got vec_env "
                              f"{self.vec_env!r} with {self.n_envs} envs (set env_workers 0 or auto)")

    def workers(self, load: bool = True) -> int:
        """``env_workers`` resolved: 0 or 1 (``auto``: 1 for a ``dummy`` vec_env of two or more envs where
        a second core is free, :func:`~synth.pipeline.cores.env_worker_pays`; ``load`` False: where the
        stage's share of the cores holds two, whatever their load). A stage resolves it once, at its
        start (:meth:`resolved`)."""
        if self.env_workers == "auto":
            if self.vec_env != "dummy" or self.n_envs < 2:
                return 0
            return int(env_worker_pays() if load else share_of_cores() >= 2)
        return int(self.env_workers)

    def resolved(self) -> TeacherConfig:
        """This config with ``env_workers`` resolved (:meth:`workers`), as a run uses it throughout."""
        return dataclasses.replace(self, env_workers=self.workers())

    @property
    def total_timesteps(self) -> int:
        """The training budget: the curriculum's steps added up."""
        return sum(p.steps for p in self.curriculum)

    @property
    def phase_ends(self) -> tuple[int, ...]:
        """Cumulative env-step count at which each curriculum phase ends."""
        ends, total = [], 0
        for phase in self.curriculum:
            total += phase.steps
            ends.append(total)
        return tuple(ends)


@dataclass(frozen=True)
class RolloutsConfig:
    """Rolls the frozen teacher out on its target env and stores the dataset D."""

    frames: int = 76_000
    """Frames to collect: whole episodes are added until at least this many (Table 5.3: ~76k)."""
    mode: ActionMode | None = None
    """Action mode; None uses the teacher's ``reference_mode``."""
    n_parallel: int = 16
    """Episodes stepped side by side (one batched forward pass per step)."""
    seed: int = 0
    """Episode i is reset with seed ``seed * 1_000_003 + i``; actions are sampled from a generator seeded ``seed``."""

    def __post_init__(self):
        check_positive(self, "frames", "n_parallel")
