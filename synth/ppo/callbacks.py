"""Callbacks of :meth:`synth.PPO.learn`, in stable-baselines3's spirit.

A callback sees the model (``self.model``) at six points of training: ``on_training_start``, then
per update ``on_rollout_start``, ``on_rollout_end(rollout)`` (before the PPO update; the rollout's
completed router calls may still be changed, e.g. a switching penalty on their rewards),
``on_update(stats)`` (after it: ``stats`` is the update's diagnostics, which the model writes to
TensorBoard and its learning curve next; add entries to log them too; return False to stop) and
``on_update_end()`` (after they are written: checkpoints), and ``on_training_end``. ``self.locals``
holds the update's ``rollout``, ``stats`` and ``final`` (True at the last update of this ``learn``).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from synth.ppo.agent import PPO


class BaseCallback:
    """A training callback: override the hooks you need (every one does nothing by default)."""

    def __init__(self):
        self.model: PPO | None = None
        self.locals: dict[str, Any] = {}

    def init_callback(self, model: PPO) -> None:
        self.model = model

    def update_locals(self, values: dict[str, Any]) -> None:
        self.locals.update(values)

    def on_training_start(self) -> None:
        pass

    def on_rollout_start(self) -> None:
        pass

    def on_rollout_end(self, rollout: dict) -> None:
        pass

    def on_update(self, stats: dict[str, float]) -> bool | None:
        """After each PPO update; False stops training (after this update's logging)."""
        return True

    def on_update_end(self) -> None:
        pass

    def on_training_end(self) -> None:
        pass


class CallbackList(BaseCallback):
    """Several callbacks called in order (``on_update`` goes on only if every one does)."""

    def __init__(self, callbacks: Sequence[BaseCallback]):
        super().__init__()
        self.callbacks = list(callbacks)

    def init_callback(self, model: PPO) -> None:
        super().init_callback(model)
        for c in self.callbacks:
            c.init_callback(model)

    def update_locals(self, values: dict[str, Any]) -> None:
        for c in self.callbacks:
            c.update_locals(values)

    def on_training_start(self) -> None:
        for c in self.callbacks:
            c.on_training_start()

    def on_rollout_start(self) -> None:
        for c in self.callbacks:
            c.on_rollout_start()

    def on_rollout_end(self, rollout: dict) -> None:
        for c in self.callbacks:
            c.on_rollout_end(rollout)

    def on_update(self, stats: dict[str, float]) -> bool:
        go_on = True
        for c in self.callbacks:
            go_on = c.on_update(stats) is not False and go_on
        return go_on

    def on_update_end(self) -> None:
        for c in self.callbacks:
            c.on_update_end()

    def on_training_end(self) -> None:
        for c in self.callbacks:
            c.on_training_end()


def as_callback(callback: BaseCallback | Sequence[BaseCallback] | None) -> BaseCallback:
    """One callback of ``None``, a callback or a list of them."""
    if callback is None:
        return BaseCallback()
    if isinstance(callback, BaseCallback):
        return callback
    return CallbackList(callback)


class ProgressBarCallback(BaseCallback):
    """A progress bar over the env steps of ``learn`` (``learn(progress_bar=True)`` adds one).

    Args:
        make_bar: ``make_bar(total) -> bar`` with ``update(n)`` and ``close()``; default tqdm.
    """

    def __init__(self, make_bar: Callable[[int], Any] | None = None):
        super().__init__()
        self.make_bar = make_bar
        self.bar = None

    def on_training_start(self) -> None:
        model = self.model
        total = model.learning_ends_at * model.steps_per_update
        if self.make_bar is None:
            from tqdm.auto import tqdm

            self.bar = tqdm(total=total, unit="step", desc="PPO")
        else:
            self.bar = self.make_bar(total)
        self.bar.update(model.num_timesteps)

    def on_update(self, stats: dict[str, float]) -> bool:
        self.bar.update(self.model.steps_per_update)
        return True

    def on_training_end(self) -> None:
        if self.bar is not None:
            self.bar.close()


class CheckpointCallback(BaseCallback):
    """Save the model every ``save_freq`` updates, as ``save_path/<name_prefix>_<steps>_steps``
    (a folder :meth:`synth.PPO.load` reads), and at the end of ``learn``."""

    def __init__(self, save_freq: int, save_path: str | Path, name_prefix: str = "graph_ppo"):
        super().__init__()
        if save_freq < 1:
            raise ValueError(f"save_freq: expected a positive number of updates, got {save_freq}")
        self.save_freq, self.save_path, self.name_prefix = save_freq, Path(save_path), name_prefix
        self.saved: list[Path] = []

    def on_update_end(self) -> None:
        model = self.model
        if model.num_updates % self.save_freq == 0 or self.locals.get("final"):
            path = self.save_path / f"{self.name_prefix}_{model.num_timesteps}_steps"
            model.save(path)
            self.saved.append(path)


class ResumeCallback(BaseCallback):
    """Write the whole training state (networks, optimisers, counters, RNG states, the episodes in
    flight with their open calls) to one file every ``save_freq`` updates and at the end of ``learn``;
    :meth:`synth.PPO.set_training_state` of it goes on exactly as a run never stopped.

    Args:
        path: The checkpoint file (overwritten each time, atomically).
        save_freq: Updates between checkpoints.
        extra: ``extra() -> dict`` of a caller's own state saved beside it (the file then holds
            ``{"trainer": ..., "extra": ...}``); None saves the training state alone.
    """

    def __init__(self, path: str | Path, save_freq: int, extra: Callable[[], dict] | None = None):
        super().__init__()
        if save_freq < 1:
            raise ValueError(f"save_freq: expected a positive number of updates, got {save_freq}")
        self.path, self.save_freq, self.extra = Path(path), save_freq, extra

    def on_update_end(self) -> None:
        from synth.artifacts import save_state_dict

        if self.model.num_updates % self.save_freq == 0 or self.locals.get("final"):
            state = self.model.training_state()
            save_state_dict(self.path, state if self.extra is None else {"trainer": state, "extra": self.extra()})


class EvalCallback(BaseCallback):
    """Evaluate the model every ``eval_freq`` env steps; ``eval_return`` and ``eval_success`` join
    that update's diagnostics (TensorBoard, learning curve).

    Args:
        eval_env: An env id, ``f() -> env`` (made for each evaluation, then closed), or an env.
        eval_freq: Env steps between evaluations (an update crossing a multiple of it evaluates).
        n_eval_episodes: Episodes per evaluation.
        deterministic: Greedy actions and routing (else sampled).
        max_steps: Longest evaluation episode.
        seed: Evaluation ``j`` (at ``j * eval_freq`` steps) runs :meth:`synth.PPO.evaluate` with seed
            ``seed + j``.
        best_model_save_path: Where to save the model whenever its mean return is the best so far.
        return_heads: Run learned returns' heads (False: every call lasts ``k_max`` steps, a policy that
            learned returns never ran; route 2's learning curve ran so until issue #29).
    """

    def __init__(self, eval_env, eval_freq: int = 10_000, n_eval_episodes: int = 5, deterministic: bool = True,
                 max_steps: int = 2000, seed: int = 0, best_model_save_path: str | Path | None = None,
                 return_heads: bool = True):
        super().__init__()
        if eval_freq < 1 or n_eval_episodes < 1:
            raise ValueError(f"eval_freq and n_eval_episodes: expected positive values, got {eval_freq}, "
                             f"{n_eval_episodes}")
        self.eval_env, self.eval_freq, self.n_eval_episodes = eval_env, eval_freq, n_eval_episodes
        self.deterministic, self.max_steps, self.seed = deterministic, max_steps, seed
        self.best_model_save_path = None if best_model_save_path is None else Path(best_model_save_path)
        self.return_heads = return_heads
        self.best_mean_reward = -math.inf
        #: ``(steps, mean return, success rate)`` of every evaluation
        self.evaluations: list[tuple[int, float, float]] = []

    def on_update(self, stats: dict[str, float]) -> bool:
        model = self.model
        steps = model.num_timesteps
        if steps // self.eval_freq <= (steps - model.steps_per_update) // self.eval_freq:
            return True
        env = self.eval_env
        made = isinstance(env, str) or (callable(env) and not hasattr(env, "step"))
        if made:
            env = model.make_env(env) if isinstance(env, str) else env()
        try:
            m = model.evaluate(env, self.n_eval_episodes, deterministic=self.deterministic,
                               seed=self.seed + steps // self.eval_freq, max_steps=self.max_steps,
                               return_heads=self.return_heads)
        finally:
            if made:
                env.close()
        stats["eval_return"], stats["eval_success"] = float(m["return_mean"]), float(m["success_rate"])
        self.evaluations.append((steps, stats["eval_return"], stats["eval_success"]))
        if self.best_model_save_path is not None and stats["eval_return"] > self.best_mean_reward:
            model.save(self.best_model_save_path)
        self.best_mean_reward = max(self.best_mean_reward, stats["eval_return"])
        return True


__all__ = ["BaseCallback", "CallbackList", "CheckpointCallback", "EvalCallback", "ProgressBarCallback",
           "ResumeCallback", "as_callback"]
