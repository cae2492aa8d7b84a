"""The one PPO dataclass: every hyperparameter of the graph trainer (:class:`synth.ppo.trainer.GraphPPO`)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Literal

from synth.errors import ConfigError
from synth.pipeline.config import check_positive
from synth.pipeline.cores import env_worker_pays


@dataclass(frozen=True)
class PPOConfig:
    """PPO over a policy graph: the router on macro-transitions, each unit on its own steps (Section 5.3's
    training template). The fine-tuning stage's defaults (Table 5.2); the `finetune` and `route` stage configs
    are this dataclass with fields of their own, and the browser teacher's PPO phase builds one."""

    total_timesteps: int = 1_000_000
    """Environment steps of fine-tuning (Table 5.2: 1M for KeyCorridorS3R3)."""
    n_envs: int = 8
    """Environments stepped side by side."""
    n_steps: int = 128
    """Steps per env between updates."""
    n_epochs: int = 4
    """PPO epochs per update."""
    batch_size: int = 256
    """Minibatch size (steps for specialists, calls for the router)."""
    learning_rate: float = 2.5e-4
    """Adam learning rate of every unit."""
    gamma: float = 0.99
    """Discount; router transitions are discounted by gamma**dt."""
    gae_lambda: float = 0.95
    """GAE lambda (per step for specialists, per call for the router)."""
    clip_range: float = 0.2
    """PPO clipping epsilon."""
    ent_coef: float = 0.01
    """Entropy bonus of every unit."""
    vf_coef: float = 0.5
    """Value-loss coefficient."""
    max_grad_norm: float = 0.5
    """Gradient clipping per unit."""
    imitation_coef: float = 0.1
    """Weight of the auxiliary KL(pi_teacher || pi_unit) on visited states; 0 turns it off."""
    balance_coef: float = 0.1
    """Router load-balancing weight: Switch-style K * sum_i f_i P_i over each router minibatch (1 when
    uniform, K when collapsed). 0.01 let the KeyCorridor router collapse (0.97) by ~400k steps; 0.1 held
    it at 0.03 with the same success (docs/ARTIFACTS.md, finetune)."""
    target_kl: float | None = None
    """Stop a module's PPO epochs early once its mean approx KL over an epoch exceeds this (CleanRL's
    ``target_kl``); None never stops."""
    anneal_lr: bool = False
    """Anneal every learning rate linearly to 0 over the updates (CleanRL's ``anneal_lr``)."""
    horizon: int | None = None
    """Commitment horizon H; None keeps the distilled graph's H."""
    k_min: int | None = None
    """Learned early returns: from ``k_min`` steps into a call each unit's return head (Bernoulli,
    trained with the unit's PPO) may return; at ``k_max = horizon`` the return is forced. None:
    ``k_min = k_max = horizon``, fixed commitment, no head."""
    deliberation_cost: float = 0.0
    """Learned returns: the margin xi taken off every chosen return's termination advantage,
    ``A_beta(s) = V_router(s) - V_unit(s) - xi`` (Harb et al. 2018's deliberation cost, in the form their
    termination gradient takes it): a unit returns only where the router expects more than xi above the
    unit's own value. A margin, not a cost in the router's reward: the router's critic and the success it
    is judged by stay the env's, and forced returns (the engine's, at k_max) cost nothing. 0: the plain
    option-critic advantage; no effect under fixed commitment."""
    unit_bootstrap: Literal["own", "router"] = "own"
    """Learned returns: what a unit's segment bootstraps from where its call ends (a chosen or forced
    return, the episode going on). ``own``: the unit's own value of the return state (unit-local GAE, as
    under fixed commitment); ``router``: the router's value of that state (option-critic's
    ``U(w, s') = V_Omega(s')`` at a termination), so that V_unit(s) estimates the graph's discounted
    return of going on with the unit from s, on the targets V_router is fit to. No effect under fixed
    commitment."""
    centre_return_gap: bool = False
    """Learned returns: take off every termination advantage the rollout's mean gap
    ``V_router - V_unit`` over its decision states (every state where a head decided: returns and
    go-ons), so that a systematic offset between the two critics does not make returning look better
    everywhere; the head learns where to return, ``deliberation_cost`` how often. No effect under fixed
    commitment."""
    checkpoint_every: int = 10
    """Updates between checkpoints (a killed run resumes from the last one)."""
    log_every: int | None = None
    """Updates between learning-curve rows (the last update always has one); None: every
    ``checkpoint_every``, so that each checkpoint has its row."""
    eval_episodes: int = 20
    """Short validation episodes at each checkpoint (sampled actions), for the learning curve."""
    env_workers: int | Literal["auto"] = 0
    """0 (default): every env stepped in this process, forwarded as one batch; 1: a forked process steps
    the envs, in two groups that alternate with the nets' forwards on the other core; ``auto``: the two
    groups, stepped by a forked process where the stage has a second core free when it starts (its
    ``-j`` share and affinity mask hold two or more cores and other processes leave them free:
    :func:`synth.pipeline.cores.env_worker_pays`), else in this process. ``auto`` and 1 give the same
    bytes whichever way ``auto`` resolves; 0 forwards other batches, so differs by float rounding. The
    default is 0 since MiniGrid's view is computed in numpy: the forked stepper then collects and
    updates at 0.89x of in-process even on an idle machine (bench/results/issue27/finetune_load0.txt)."""
    torch_threads: int = 1
    """torch threads (tiny nets are fastest single-threaded)."""
    unit_update: Literal["loop", "stacked"] = "loop"
    """``loop``: each unit's PPO minibatches one unit at a time; ``stacked``: minibatch ``j`` of every unit
    in one grouped forward and backward (MiniGrid-CNN units of one shape, no return heads, no imitation
    term; otherwise the loop), and the router's minibatch ``j`` in the same call where its encoder has the
    units' shape and is its own (not ``shared_encoder``). The same minibatches, clipping and Adam steps, up
    to float summation order, in fewer and larger calls (bench/bench_route.py)."""
    seed: int = 0
    """Seed of the envs, the action sampling and the minibatch order."""

    def __post_init__(self):
        check_positive(self, "n_envs", "n_steps", "n_epochs", "batch_size", "checkpoint_every",
                       "torch_threads")
        if self.total_timesteps < 0:
            raise ConfigError(f"total_timesteps: expected a value >= 0, got {self.total_timesteps}")
        if self.target_kl is not None and self.target_kl <= 0:
            raise ConfigError(f"target_kl: expected a positive value or null, got {self.target_kl}")
        if self.log_every is not None and (isinstance(self.log_every, bool) or not isinstance(self.log_every, int)
                                           or self.log_every < 1):
            raise ConfigError(f"log_every: expected a positive number of updates or null, got {self.log_every!r}")
        if self.k_min is not None and self.k_min < 1:
            raise ConfigError(f"k_min: expected a positive integer or null, got {self.k_min}")
        if self.env_workers not in (0, 1, "auto"):
            raise ConfigError(f"env_workers: expected 0, 1 or auto, got {self.env_workers}")
        if self.horizon is not None and self.horizon < 1:
            raise ConfigError(f"horizon: expected a positive integer or null, got {self.horizon}")
        for name in ("imitation_coef", "balance_coef", "ent_coef", "vf_coef", "eval_episodes", "deliberation_cost"):
            if getattr(self, name) < 0:
                raise ConfigError(f"{name}: expected a value >= 0, got {getattr(self, name)}")
        if not 0 < self.gamma <= 1 or not 0 < self.gae_lambda <= 1:
            raise ConfigError(f"gamma and gae_lambda: expected values in (0, 1], got {self.gamma}, {self.gae_lambda}")

    def ppo_config(self) -> PPOConfig:
        """This config's PPO fields alone: what the trainer takes from a stage config that extends this one."""
        return PPOConfig(**{f.name: getattr(self, f.name) for f in dataclasses.fields(PPOConfig)})

    def workers(self) -> int:
        """``env_workers`` resolved to a process count: 0 or 1 (``auto``: 1 where a second core is free,
        :func:`~synth.pipeline.cores.env_worker_pays`). The trainer resolves it once, when it starts."""
        if self.env_workers == "auto":
            return int(env_worker_pays())
        return int(self.env_workers)

    @property
    def curve_every(self) -> int:
        """Updates between learning-curve rows: ``log_every``, else ``checkpoint_every``."""
        return self.log_every or self.checkpoint_every

    @property
    def env_groups(self) -> int:
        """Groups of envs forwarded in turn during collection: 1 for ``env_workers`` 0, else 2."""
        return 1 if self.env_workers == 0 else 2

    @property
    def updates(self) -> int:
        """Number of PPO updates: total steps over steps per rollout (rounded up)."""
        per = self.n_envs * self.n_steps
        return -(-self.total_timesteps // per)
