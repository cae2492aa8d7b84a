"""``synth.PPO``: train, save, load and run a policy graph, the way stable-baselines3 trains a policy.

One class over the shared graph trainer (:class:`~synth.ppo.trainer.GraphPPO`, which the
`finetune` and `route` stages run through it too), built from

* an architecture name (``"cnn"``, ``"mlp"``, ``"nature"``): K fresh units and a fresh router;
* a pool (a list of :class:`~synth.nets.policy.PolicyNet`): a fresh router over them;
* a graph: ``(router, units)`` (``router=None`` with one unit: a monolithic policy);
* a folder holding ``student.pt`` / ``student.json``: what :meth:`PPO.save` writes, and every
  `distill`, `finetune` and `route` run folder;

and a routing ``method``: ``hard`` (the policy graph under the executor: router on call-level
transitions, each unit on its own steps, ``k_min``/``k_max`` commitment), ``soft`` (a per-step
mixture of every unit, trained end to end) or ``topk`` (the ``top_k`` highest-weighted units).

>>> import synth
>>> model = synth.PPO("cnn", "Empty-5x5", k=2, horizon=4, n_envs=2, n_steps=32, batch_size=32)
>>> model.learn(64).num_timesteps
64
"""

from __future__ import annotations

import dataclasses
import inspect
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from torch import nn

from synth.artifacts import load_json, load_state_dict, save_json, save_state_dict
from synth.nets.student import STUDENT_META, load_student, save_student
from synth.nets.policy import ConvEncoder, MLPEncoder, NatureEncoder, PolicyNet, RouterNet
from synth.errors import did_you_mean
from synth.ppo.callbacks import BaseCallback, ProgressBarCallback, as_callback
from synth.ppo.config import PPOConfig
from synth.ppo.trainer import GraphPPO
from synth.graph import Executor, PolicyGraph, TorchUnit, trace_metrics, two_level_graph
from synth.ppo.episodes import EVAL_SEED, episode_metrics, run_episodes
from synth.ppo.pools import RETURN_HEADS_FILE, MixturePolicy, RoutedPolicy, hard_graph
from synth.envs.makers import make_task_env

ARCHITECTURES = ("cnn", "mlp", "nature")
METHODS = ("hard", "soft", "topk")
DEFAULT_K = 6
CONFIG_FILE, TRAINER_FILE = "ppo.json", "trainer.pt"


def executable_graph(router: RouterNet | None, units: Sequence[nn.Module], horizon: int, greedy: bool, seed: int,
                     return_heads: list | None = None, k_min: int | None = None) -> PolicyGraph:
    """The executable graph of a router and K units (with their return heads, bounded ``(k_min,
    horizon)``, where trained with learned returns), or of a single unit (``router=None``: a two-level
    graph whose root always calls it). ``greedy``: argmax actions and routing, else sampled with a
    generator seeded ``seed``."""
    if router is not None:
        return hard_graph(router, list(units), horizon, greedy, seed, return_heads, k_min)
    rng = np.random.default_rng(seed)
    unit = TorchUnit(units[0], greedy=greedy, preprocess=lambda o: torch.as_tensor(np.asarray(o)), rng=rng)
    return two_level_graph(lambda obs, ctx: np.zeros(1), {"s0": unit}, horizon=horizon)


class _Folder:
    """A folder read as a run (``file(name)``), for :func:`~synth.nets.student.load_student`."""

    def __init__(self, path: Path):
        self.path = path

    def file(self, name: str) -> Path:
        return self.path / name


def _describe(net: nn.Module) -> tuple[str, float]:
    """Architecture name and width of a :class:`PolicyNet` / :class:`RouterNet`'s encoder."""
    enc = getattr(net, "encoder", None)
    for cls, name, base in ((ConvEncoder, "cnn", 64), (MLPEncoder, "mlp", 64), (NatureEncoder, "nature", 256)):
        if type(enc) is cls:
            return name, enc.out_dim / base
    raise ValueError(f"expected synth.nets.policy.PolicyNet units (a cnn, mlp or nature encoder), got "
                     f"{type(net).__name__}")


class PPO:
    """PPO over a policy graph (or a soft mixture over a pool), with stable-baselines3's surface.

    Args:
        policy: ``"cnn"``/``"mlp"``/``"nature"`` (fresh units), a list of units (a pool), ``(router,
            units)``, or a folder with ``student.pt`` (see the module's docstring).
        env: An env id (MiniGrid ids as the teacher sees them: ``"KeyCorridorS3R1"``), ``f(i) -> env`` or
            ``f() -> env`` (called once per sub-env), an env (``n_envs=1``), or None (predict only; give
            one to :meth:`set_env` before :meth:`learn`). Box observations, Discrete actions.
        method: ``hard``, ``soft`` or ``topk``; None: the folder's, else ``hard``.
        k: Fresh units (``policy`` an architecture name); default 6.
        horizon: Commitment horizon H (``k_max``; ``k_min`` too unless ``k_min`` is given); None: the
            folder's, else 10.
        top_k: Units mixed per step by ``topk``.
        t_max: Episode limit of MiniGrid env ids (None: the chapter's).
        teacher: Imitation target of the units (``imitation_coef`` > 0): ``f(obs) -> (N, A) probs`` or an
            SB3 model; None: no imitation term.
        router_loss: ``f(probs, choices) -> loss`` added to the hard router's loss on every minibatch,
            e.g. route 2's :func:`~synth.routing.core.usage_router_loss`.
        config: A :class:`~synth.ppo.config.PPOConfig` to start from; ``**hyperparameters``
            (its field names: ``n_envs``, ``n_steps``, ``batch_size``, ``learning_rate``, ``k_min``,
            ``seed``, ...) override it. Unlike the `finetune` stage's default, envs are stepped in this
            process (``env_workers=0``) unless set.
        tensorboard_log: Folder of TensorBoard logs (``learn``'s ``tb_log_name`` below it), or None.
        forward_columns: Names of the two per-step forward-pass diagnostics (unit rows, router rows).
    """

    def __init__(self, policy: Any, env: Any = None, *, method: str | None = None, k: int | None = None,
                 horizon: int | None = None, top_k: int = 2, t_max: int | None = None, teacher: Any = None,
                 router_loss: Callable | None = None, config: PPOConfig | None = None,
                 tensorboard_log: str | Path | None = None,
                 forward_columns: tuple[str, str] = ("unit_forwards_per_step", "router_forwards_per_step"),
                 **hyperparameters):
        fields = {f.name for f in dataclasses.fields(PPOConfig)}
        for name in hyperparameters:
            if name not in fields:
                raise TypeError(f"PPO got an unexpected hyperparameter {name!r}{did_you_mean(name, fields)}")
        base = config if config is not None else PPOConfig(env_workers=0)
        self.config: PPOConfig = dataclasses.replace(base, **hyperparameters) if hyperparameters else base
        self.t_max, self.teacher, self.router_loss = t_max, teacher, router_loss
        self.tensorboard_log = None if tensorboard_log is None else Path(tensorboard_log)
        self.forward_columns = forward_columns
        self.env, self._env_fn, self.env_id = None, None, None
        self.meta: dict = {}
        self.return_heads: list[nn.Linear] | None = None
        self._trainer: GraphPPO | None = None
        self._pending_state: dict | None = None
        self._graphs: dict[bool, Executor] = {}
        #: The last update's diagnostics (losses, KLs, usage, explained variances, forward passes, ...)
        self.last_stats: dict[str, float] = {}
        #: Set by :meth:`learn`: the update count at which it stops.
        self.learning_ends_at = 0
        if env is not None:
            self.set_env(env)
        router, units, meta = self._build(policy, k)
        method = method or meta.get("method") or "hard"
        if method not in METHODS:
            raise ValueError(f"method: expected one of {', '.join(METHODS)}, got {method!r}{did_you_mean(method, METHODS)}")
        if method != "hard" and router is None:
            raise ValueError(f"method {method!r} mixes units through a router: give a pool of 2 or more units")
        self.router, self.units, self.method = router, list(units), method
        self.horizon = int(horizon or self.config.horizon or meta.get("horizon") or 10)
        self.top_k = top_k if method == "topk" else None
        if self.top_k is not None and not 1 <= self.top_k <= len(self.units):
            raise ValueError(f"top_k: expected 1..{len(self.units)} (the number of units), got {top_k}")
        arch, width = _describe(self.units[0])
        self.meta = {**meta, "kind": "graph" if router is not None else "monolithic", "k": len(self.units),
                     "horizon": self.horizon, "method": method, "top_k": self.top_k, "architecture": arch,
                     "n_actions": int(self.units[0].pi.out_features), "reference_mode": meta.get("reference_mode", "greedy")}
        if width != 1.0:
            self.meta["width"] = width
        if self.env_id is not None:
            self.meta.update(env_id=self.env_id, t_max=t_max)
        if router is not None:
            self.meta.setdefault("router_hidden", int(router.head[0].out_features))
            self.meta.setdefault("router_encoder", "shared" if router.shared_encoder else "own")
        self._check_spaces()
        self.mixture = MixturePolicy(router, self.units, self.top_k) if method != "hard" else None

    # -- construction ---------------------------------------------------------------------
    def _build(self, policy: Any, k: int | None) -> tuple[RouterNet | None, list[PolicyNet], dict]:
        if isinstance(policy, str) and policy in ARCHITECTURES:
            obs_shape, n_actions = self._spaces()
            torch.manual_seed(self.config.seed)
            units = [PolicyNet(policy, obs_shape, n_actions) for _ in range(k or DEFAULT_K)]
            router = RouterNet(policy, obs_shape, len(units)) if len(units) > 1 else None
            return router, units, {"obs_shape": list(obs_shape)}
        if isinstance(policy, (str, Path)):
            folder = Path(policy)
            if not (folder / STUDENT_META).is_file():
                raise ValueError(f"policy: expected {', '.join(ARCHITECTURES)}, a list of units, (router, units) "
                                 f"or a folder with {STUDENT_META}; got {str(policy)!r}"
                                 + (did_you_mean(policy, ARCHITECTURES) if isinstance(policy, str) else ""))
            router, units, meta = load_student(_Folder(folder))
            if (folder / RETURN_HEADS_FILE).is_file():
                self.return_heads = [nn.Linear(net.encoder.out_dim, 1) for net in units]
                nn.ModuleList(self.return_heads).load_state_dict(load_state_dict(folder / RETURN_HEADS_FILE))
            return router, units, meta
        if isinstance(policy, tuple) and len(policy) == 2:
            router, units = policy
            units = list(units)
            if router is None and len(units) != 1:
                raise ValueError(f"a graph without router needs exactly one unit, got {len(units)}")
            return router, units, self._shape_meta(units)
        if isinstance(policy, Sequence) and policy and all(isinstance(u, nn.Module) for u in policy):
            units = list(policy)
            arch, _ = _describe(units[0])
            obs_shape = self._shape_meta(units)["obs_shape"]
            torch.manual_seed(self.config.seed)
            return (RouterNet(arch, tuple(obs_shape), len(units)) if len(units) > 1 else None), units, {"obs_shape": obs_shape}
        raise ValueError(f"policy: expected {', '.join(ARCHITECTURES)}, a list of units, (router, units) or a "
                         f"folder with {STUDENT_META}; got {type(policy).__name__}")

    def _shape_meta(self, units: list) -> dict:
        _describe(units[0])
        if self._env_fn is None:
            raise ValueError("a pool or graph of networks needs its env, to know the observation shape: PPO(units, env)")
        return {"obs_shape": list(self._spaces()[0])}

    def set_env(self, env: Any) -> None:
        """The env to train on: an env id, ``f(i) -> env`` / ``f() -> env``, or one env (``n_envs=1``)."""
        if isinstance(env, str):
            self.env_id = env
            t_max = self.t_max
            self._env_fn = lambda i: make_task_env(env, t_max)
        elif isinstance(env, gym.Env):
            if self.config.n_envs != 1:
                raise ValueError(f"an env instance is one env; n_envs={self.config.n_envs} needs its id or a function "
                                 f"that makes one (PPO(policy, lambda: gym.make(...)))")
            self.env = env
            self._env_fn = lambda i: env
        elif callable(env):
            takes_index = bool(inspect.signature(env).parameters)
            self._env_fn = env if takes_index else (lambda i: env())
        else:
            raise ValueError(f"env: expected an env id, a function making an env, or an env; got {type(env).__name__}")
        if self.meta:
            self._check_spaces()

    def make_env(self, env_id: str | None = None) -> gym.Env:
        """One env as this model sees it (``env_id``: another id, the same wrapping)."""
        if env_id is not None:
            return make_task_env(env_id, self.t_max)
        if self._env_fn is None:
            raise ValueError("this model has no env: PPO.load(path, env=...) or model.set_env(env)")
        return self._env_fn(0)

    def _spaces(self) -> tuple[tuple[int, ...], int]:
        """Observation shape and number of actions of the env (made once, then closed)."""
        env = self.make_env()
        try:
            obs, act = env.observation_space, env.action_space
        finally:
            if env is not self.env:
                env.close()
        if not isinstance(obs, gym.spaces.Box) or not isinstance(act, gym.spaces.Discrete):
            raise ValueError(f"PPO takes a Box observation space and a Discrete action space; the env has "
                             f"{type(obs).__name__} observations and {type(act).__name__} actions")
        return tuple(obs.shape), int(act.n)

    def _check_spaces(self) -> None:
        if self._env_fn is None:
            return
        shape, n = self._spaces()
        if list(shape) != list(self.meta["obs_shape"]) or n != self.meta["n_actions"]:
            raise ValueError(f"the env has observations of shape {shape} and {n} actions; the graph takes "
                             f"{tuple(self.meta['obs_shape'])} and {self.meta['n_actions']}")

    # -- training -------------------------------------------------------------------------
    @property
    def trainer(self) -> GraphPPO:
        """The shared graph trainer (made on first use: it starts the envs)."""
        if self._trainer is None:
            if self._env_fn is None:
                raise ValueError("this model has no env to train on: PPO.load(path, env=...) or model.set_env(env)")
            teacher = self.teacher
            if teacher is not None and hasattr(teacher, "policy"):  # an SB3 model
                from synth.nets.sb3 import action_probs

                sb3 = teacher.policy

                def teacher(obs: np.ndarray) -> np.ndarray:
                    with torch.no_grad():
                        return action_probs(sb3, torch.as_tensor(obs, dtype=torch.float32)).numpy()

            if self.method == "hard":
                tr = GraphPPO(self.router, self.units, self._env_fn, self.config, self.horizon, teacher_probs=teacher,
                              router_loss=self.router_loss)
            else:
                tr = GraphPPO(None, [self.mixture], self._env_fn, self.config, self.horizon, teacher_probs=teacher)
            if tr.return_heads is not None and self.return_heads is not None:
                for head, loaded in zip(tr.return_heads, self.return_heads):
                    head.load_state_dict(loaded.state_dict())
            if tr.return_heads is not None:
                self.return_heads = list(tr.return_heads)
            self._trainer = tr
            if self._pending_state is not None:
                tr.load_state_dict(self._pending_state)
                self._pending_state = None
        return self._trainer

    @property
    def num_timesteps(self) -> int:
        """Env steps trained so far."""
        return self._trainer.state.steps if self._trainer is not None else int((self._pending_state or {}).get("steps", 0))

    @property
    def num_updates(self) -> int:
        """PPO updates so far."""
        return self._trainer.state.update if self._trainer is not None else int((self._pending_state or {}).get("update", 0))

    @property
    def steps_per_update(self) -> int:
        return self.config.n_envs * self.config.n_steps

    @property
    def curve(self) -> list[dict]:
        """The learning curve: one row (steps, update, diagnostics) every ``log_interval`` updates."""
        return self._trainer.state.curve if self._trainer is not None else list((self._pending_state or {}).get("curve", []))

    def _forward_stats(self) -> dict[str, float]:
        f = self.trainer.forwards
        unit, router = self.forward_columns
        return {unit: f["unit"] / max(f["steps"], 1), router: f["router"] / max(f["steps"], 1)}

    def learn(self, total_timesteps: int, callback: BaseCallback | Sequence[BaseCallback] | None = None,
              progress_bar: bool = False, log_interval: int = 1, tb_log_name: str = "GraphPPO") -> PPO:
        """Train for ``total_timesteps`` more env steps (whole updates of ``n_envs * n_steps``, rounded up).

        Every update's diagnostics go to TensorBoard (``tensorboard_log/tb_log_name``, ``train/<name>``)
        and :attr:`last_stats`; every ``log_interval`` updates and at the last one a row joins
        :attr:`curve`. The learning rate anneals (``anneal_lr``) to 0 at the end of this call.
        """
        trainer = self.trainer
        per = self.steps_per_update
        target = trainer.state.update + max(0, -(-int(total_timesteps) // per))
        self.learning_ends_at = target
        if target > trainer.state.update:
            trainer.cfg = dataclasses.replace(trainer.cfg, total_timesteps=target * per)
        callbacks = as_callback(callback)
        if progress_bar:
            callbacks = as_callback([callbacks, ProgressBarCallback()])
        callbacks.init_callback(self)
        writer = None
        if self.tensorboard_log is not None:
            from torch.utils.tensorboard import SummaryWriter

            writer = SummaryWriter(log_dir=str(self.tensorboard_log / tb_log_name))
        callbacks.on_training_start()
        try:
            while trainer.state.update < target:
                callbacks.on_rollout_start()
                rollout = trainer.collect()
                callbacks.update_locals({"rollout": rollout})
                callbacks.on_rollout_end(rollout)
                stats = trainer.update(rollout)
                trainer.state.update += 1
                trainer.state.steps += per
                trainer.state.recent = recent = (trainer.state.recent + rollout["episodes"])[-100:]
                stats = {"train_success": float(np.mean([s for _, s in recent])) if recent else 0.0,
                         "train_return": float(np.mean([r for r, _ in recent])) if recent else 0.0,
                         **self._forward_stats(), **{k: float(v) for k, v in stats.items()}}
                final = trainer.state.update == target
                callbacks.update_locals({"stats": stats, "final": final})
                go_on = callbacks.on_update(stats) is not False
                self.last_stats = stats
                if writer is not None:
                    for name, value in stats.items():
                        writer.add_scalar(name if "/" in name else f"train/{name}", value, trainer.state.steps)
                if trainer.state.update % log_interval == 0 or final or not go_on:
                    trainer.state.curve.append({"steps": trainer.state.steps, "update": trainer.state.update, **stats})
                    if writer is not None:
                        writer.flush()
                callbacks.on_update_end()
                if not go_on:
                    break
        finally:
            if writer is not None:
                writer.close()
            callbacks.on_training_end()
        return self

    def training_state(self) -> dict:
        """Everything the next update depends on (:meth:`GraphPPO.state_dict`), episodes in flight too."""
        return self.trainer.state_dict()

    def set_training_state(self, state: dict) -> bool:
        """Restore :meth:`training_state`; True where the episodes in flight were rebuilt (training goes on
        exactly as if never stopped), False where new episodes start (envs that cannot be replayed)."""
        return self.trainer.load_state_dict(state)

    def close(self) -> None:
        """Stop the envs (and their stepper process)."""
        if self._trainer is not None:
            self._trainer.close()

    def __enter__(self) -> PPO:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -- saving ---------------------------------------------------------------------------
    def save(self, path: str | Path) -> Path:
        """Write the model to the folder ``path``: ``student.pt`` / ``student.json`` (the graph, as every
        stage that reads a student reads it), ``return_heads.pt`` (learned returns), ``ppo.json`` (the
        hyperparameters) and ``trainer.pt`` (optimisers, counters, curve: :meth:`learn` goes on from them
        after :meth:`load`; the episodes in flight are not kept). Loads with ``weights_only=True``."""
        path = Path(path)
        path.mkdir(parents=True, exist_ok=True)
        save_student(path, self.router, self.units, {**self.meta, "trained_steps": self.num_timesteps,
                                                     "k_min": self.config.k_min or self.horizon})
        if self.return_heads is not None:
            save_state_dict(path / RETURN_HEADS_FILE, nn.ModuleList(self.return_heads).state_dict())
        save_json(path / CONFIG_FILE, {"config": dataclasses.asdict(self.config), "method": self.method,
                                       "horizon": self.horizon, "top_k": self.top_k, "t_max": self.t_max,
                                       "env_id": self.env_id, "forward_columns": list(self.forward_columns)})
        state = self._trainer.state_dict() if self._trainer is not None else self._pending_state
        if state is not None:
            save_state_dict(path / TRAINER_FILE, {**state, "episodes": None})
        return path

    @classmethod
    def load(cls, path: str | Path, env: Any = None, **kwargs) -> PPO:
        """The model :meth:`save` wrote (``env``: to go on training, or to evaluate on by default);
        ``kwargs`` override its constructor's arguments and hyperparameters."""
        path = Path(path)
        if not (path / CONFIG_FILE).is_file():
            raise ValueError(f"{path} holds no saved model ({CONFIG_FILE} missing): PPO(...).save(path) writes one")
        saved = load_json(path / CONFIG_FILE)
        config = PPOConfig(**saved["config"])
        args = {"method": saved["method"], "horizon": saved["horizon"], "top_k": saved["top_k"] or 2,
                "t_max": saved["t_max"], "forward_columns": tuple(saved["forward_columns"]), "config": config}
        args.update(kwargs)
        model = cls(path, env if env is not None else saved.get("env_id"), **args)
        if (path / TRAINER_FILE).is_file():
            model._pending_state = load_state_dict(path / TRAINER_FILE)
        return model

    # -- acting ---------------------------------------------------------------------------
    def graph(self, deterministic: bool = True, seed: int = 0) -> PolicyGraph:
        """The executable policy graph of the current networks, for :class:`~synth.graph.Executor` (a soft
        mixture: one unit, the mixture, that acts at every step)."""
        if self.mixture is not None:
            return executable_graph(None, [self.mixture], 1, deterministic, seed)
        k_min = self.config.k_min if self.return_heads is not None else None
        return executable_graph(self.router, self.units, self.horizon, deterministic, seed, self.return_heads, k_min)

    def predict(self, observation: np.ndarray, state: list | None = None, episode_start: np.ndarray | None = None,
                deterministic: bool = False) -> tuple[np.ndarray | int, list]:
        """Actions for one observation or a batch, as stable-baselines3's ``predict``.

        ``state`` carries each env's executor session (its open calls: which unit is committed, for how
        many more steps); pass back what the last call returned, with ``episode_start`` True where an
        env's episode has just begun (there a new session starts). Returns ``(actions, state)``.
        """
        obs = np.asarray(observation)
        single = list(obs.shape) == list(self.meta["obs_shape"])
        batch = obs[None] if single else obs
        if list(batch.shape[1:]) != list(self.meta["obs_shape"]):
            raise ValueError(f"observation: expected shape {tuple(self.meta['obs_shape'])} or a batch of them, "
                             f"got {obs.shape}")
        if deterministic not in self._graphs:
            self._graphs[deterministic] = Executor(self.graph(deterministic), record_buffers=False)
        executor = self._graphs[deterministic]
        n = len(batch)
        sessions = list(state) if state is not None else [None] * n
        if len(sessions) != n:
            raise ValueError(f"state: holds {len(sessions)} sessions for {n} observations")
        starts = np.zeros(n, bool) if episode_start is None else np.asarray(episode_start, bool).reshape(n)
        actions = np.zeros(n, np.int64)
        with torch.no_grad():
            for i in range(n):
                s = sessions[i]
                if s is None or starts[i] or s.done or s.ex is not executor:
                    s = sessions[i] = executor.start(batch[i])
                else:
                    s.observe(0.0, batch[i], False, False)
                actions[i] = int(s.act(batch[i]))
        return (int(actions[0]) if single else actions), sessions

    def evaluate(self, env: Any = None, n_episodes: int = 10, deterministic: bool = True, seed: int = 0,
                 max_steps: int = 2000, return_heads: bool = True) -> dict[str, Any]:
        """``n_episodes`` episodes (episode i seeded ``5_000_000 + seed * 10_000 + i``): return, success,
        length, and for a router its usage, switch rate, call durations and forward passes per step.

        Args:
            env: An env, an env id, or None (the model's own).
            return_heads: Run learned returns' heads (False: every call lasts ``k_max`` steps).
        """
        made = not isinstance(env, gym.Env)
        env = self.make_env(env) if made else env
        try:
            if self.router is not None:
                policy = RoutedPolicy(self.router, self.units, self.method, self.horizon, self.top_k,
                                      {**self.meta, "k_min": self.config.k_min if return_heads else None},
                                      self.return_heads if return_heads else None)
                return episode_metrics(policy, run_episodes(policy, env, n_episodes, seed, deterministic, max_steps))
            executor = Executor(self.graph(deterministic, seed), record_buffers=False)
            with torch.no_grad():
                episodes = [executor.run_episode(env, seed=EVAL_SEED + seed * 10_000 + i, max_steps=max_steps)
                            for i in range(n_episodes)]
            return trace_metrics(episodes, ["s0"])
        finally:
            if made:
                env.close()


__all__ = ["PPO", "executable_graph"]
