"""PPO fine-tuning of a flat student graph, executed by the policy-graph executor.

Each sub-environment has its own :class:`~synth.graph.Session`, so commitment, forced
returns and the router's call-level transitions come from the executor itself. Networks run
batched over the sub-environments once per step; the units of the executed graph read their
row of those outputs and sample from it.

Updates (after every rollout of ``n_envs * n_steps`` steps):

* specialists: PPO-clip on the steps each one acted (its unit-local buffer), advantages from
  GAE over each environment's step sequence using the acting unit's value head, plus
  ``imitation_coef * KL(pi_teacher || pi_unit)`` on the visited states;
* router: once per epoch, PPO-clip on all completed calls ``(s_call, i, R, done, s_return, dt)`` with the
  macro-step TD error ``R + gamma**dt V(s_return) (1 - done) - V(s_call)`` and GAE across the
  calls of an episode, plus ``balance_coef * K * sum_i f_i P_i`` (Switch Transformer's
  load-balancing loss: f_i the share of calls routed to i, P_i the mean routing probability).

Episodes that hit T_max are treated as ends (no bootstrap), as in CleanRL.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from synth.distill.nets import PolicyNet, RouterNet
from synth.graph import Delegate, Executor, PolicyGraph, Unit, two_level_graph
from synth.finetune.config import FinetuneConfig


def _log_softmax_np(logits: np.ndarray) -> np.ndarray:
    z = logits - logits.max(axis=-1, keepdims=True)
    return z - np.log(np.exp(z).sum(axis=-1, keepdims=True))


class _BatchedSpecialist(Unit):
    """A specialist of the executed graph that reads its env's row of the batched logits."""

    def __init__(self, trainer: GraphPPO, k: int):
        self.trainer, self.k = trainer, k

    def _decide(self, obs, ctx):
        return self.trainer._sample_action(self.k)


class _BatchedRouter(Unit):
    can_act = False

    def __init__(self, trainer: GraphPPO):
        self.trainer = trainer

    def _decide(self, obs, ctx):
        return Delegate(f"s{self.trainer._sample_route()}")


@dataclass
class _Call:
    env: int
    obs: np.ndarray
    choice: int
    logp: float
    value: float
    reward: float = 0.0
    dt: int = 0
    done: bool = False
    s_return: np.ndarray | None = None


@dataclass
class TrainState:
    """What a checkpoint holds besides the networks and optimisers."""

    update: int = 0
    steps: int = 0
    curve: list[dict] = field(default_factory=list)


class GraphPPO:
    """PPO over a router + K specialists (K = 1 and ``router=None``: a monolithic student).

    Args:
        router: Router network, or None for a single-unit graph.
        specialists: Specialist networks.
        env_fn: ``env_fn(i) -> gym.Env`` for sub-environment ``i``.
        config: Hyperparameters.
        horizon: Commitment horizon H.
        teacher_probs: ``f(obs_batch uint8) -> (N, A) probs`` for the imitation term, or None.
    """

    def __init__(self, router: RouterNet | None, specialists: Sequence[PolicyNet],
                 env_fn: Callable[[int], object], config: FinetuneConfig, horizon: int,
                 teacher_probs: Callable[[np.ndarray], np.ndarray] | None = None):
        self.router = router
        self.specialists = list(specialists)
        self.k = len(self.specialists)
        if router is None and self.k != 1:
            raise ValueError(f"a graph without router needs exactly one unit, got {self.k}")
        self.cfg = config
        self.horizon = horizon
        self.teacher_probs = teacher_probs if config.imitation_coef > 0 else None
        self.modules: list[nn.Module] = self.specialists + ([router] if router is not None else [])
        self.optimizers = [torch.optim.Adam(m.parameters(), lr=config.learning_rate, eps=1e-5)
                           for m in self.modules]
        self.rng = np.random.default_rng(config.seed)
        torch.manual_seed(config.seed)
        self.envs = [env_fn(i) for i in range(config.n_envs)]
        self.graph = self._graph()
        self.executor = Executor(self.graph, gamma=config.gamma, record_buffers=False)
        self.state = TrainState()
        self._episode_seed = config.seed * 1_000_003
        self._obs = np.stack([self._reset(i) for i in range(config.n_envs)])
        self.sessions = [self.executor.start(self._obs[i]) for i in range(config.n_envs)]
        self.open_calls: list[list[_Call]] = [[] for _ in range(config.n_envs)]
        self._seen_calls = [0] * config.n_envs

    # -- execution --------------------------------------------------------------------------
    def _graph(self) -> PolicyGraph:
        specs = {f"s{i}": _BatchedSpecialist(self, i) for i in range(self.k)}
        return two_level_graph(_BatchedRouter(self), specs, horizon=self.horizon)

    def _reset(self, i: int) -> np.ndarray:
        self._episode_seed += 1
        obs, _ = self.envs[i].reset(seed=self._episode_seed)
        return obs

    def _sample(self, logits: np.ndarray) -> tuple[int, float]:
        logp = _log_softmax_np(logits)
        choice = int(self.rng.choice(len(logp), p=np.exp(logp) / np.exp(logp).sum()))
        return choice, float(logp[choice])

    def _sample_action(self, k: int) -> int:
        i = self._env_i
        action, logp = self._sample(self._spec_logits[k][i])
        self._step_unit, self._step_logp, self._step_value = k, logp, float(self._spec_values[k][i])
        return action

    def _sample_route(self) -> int:
        i = self._env_i
        if self.router is None:
            return 0
        choice, logp = self._sample(self._router_logits[i])
        self.open_calls[i].append(_Call(i, self._obs[i].copy(), choice, logp, float(self._router_values[i])))
        return choice

    @torch.no_grad()
    def _forward_all(self, obs: np.ndarray) -> None:
        x = torch.as_tensor(obs)
        outs = [m.logits_and_value(x) for m in self.specialists]
        self._spec_logits = [o[0].numpy().astype(np.float64) for o in outs]
        self._spec_values = [o[1].numpy() for o in outs]
        if self.router is not None:
            logits, values = self.router.logits_and_value(x)
            self._router_logits, self._router_values = logits.numpy().astype(np.float64), values.numpy()

    def collect(self) -> dict[str, np.ndarray]:
        """One rollout of ``n_steps`` per env; returns the step arrays and completed calls."""
        n, e = self.cfg.n_steps, self.cfg.n_envs
        obs_shape = self._obs.shape[1:]
        buf = {
            "obs": np.zeros((n, e, *obs_shape), dtype=np.uint8), "actions": np.zeros((n, e), np.int64),
            "logp": np.zeros((n, e), np.float32), "values": np.zeros((n, e), np.float32),
            "rewards": np.zeros((n, e), np.float32), "dones": np.zeros((n, e), np.float32),
            "units": np.zeros((n, e), np.int64),
        }
        teacher = []
        finished: list[_Call] = []
        episodes = []
        for t in range(n):
            self._forward_all(self._obs)
            if self.teacher_probs is not None:
                teacher.append(self.teacher_probs(self._obs))
            for i in range(e):
                self._env_i = i
                session = self.sessions[i]
                action = session.act(self._obs[i])
                next_obs, reward, terminated, truncated, info = self.envs[i].step(action)
                session.observe(reward, next_obs, terminated, truncated)
                # calls end in act() (forced return at H) or in observe() (episode end)
                new = session.call_buffers["router"][self._seen_calls[i]:]
                self._seen_calls[i] += len(new)
                for tr in new:
                    call = self.open_calls[i].pop(0) if self.router is not None else None
                    if call is not None:
                        call.reward, call.dt, call.done, call.s_return = tr.reward, tr.dt, tr.done or tr.truncated, tr.s_return
                        finished.append(call)
                buf["obs"][t, i] = self._obs[i]
                buf["actions"][t, i] = action
                buf["logp"][t, i], buf["values"][t, i] = self._step_logp, self._step_value
                buf["units"][t, i] = self._step_unit
                buf["rewards"][t, i] = reward
                done = terminated or truncated
                buf["dones"][t, i] = float(done)
                if done:
                    episodes.append((float(session.trace[0].reward), bool(reward > 0)))
                    next_obs = self._reset(i)
                    self.sessions[i] = self.executor.start(next_obs)
                    self._seen_calls[i] = 0
                self._obs[i] = next_obs
        self._forward_all(self._obs)
        last_units = buf["units"][-1]
        buf["last_values"] = np.array([self._spec_values[last_units[i]][i] for i in range(e)], np.float32)
        buf["teacher"] = np.stack(teacher) if teacher else None
        buf["calls"] = finished
        buf["episodes"] = episodes
        return buf

    # -- learning ---------------------------------------------------------------------------
    def _gae(self, buf) -> tuple[np.ndarray, np.ndarray]:
        g, lam = self.cfg.gamma, self.cfg.gae_lambda
        adv = np.zeros_like(buf["rewards"])
        last = np.zeros(self.cfg.n_envs, np.float32)
        for t in reversed(range(self.cfg.n_steps)):
            next_v = buf["last_values"] if t == self.cfg.n_steps - 1 else buf["values"][t + 1]
            nonterminal = 1.0 - buf["dones"][t]
            delta = buf["rewards"][t] + g * next_v * nonterminal - buf["values"][t]
            last = delta + g * lam * nonterminal * last
            adv[t] = last
        return adv, adv + buf["values"]

    @torch.no_grad()
    def _router_targets(self, calls: list[_Call]) -> tuple[np.ndarray, np.ndarray]:
        g, lam = self.cfg.gamma, self.cfg.gae_lambda
        v_next = self.router.logits_and_value(torch.as_tensor(np.stack([c.s_return for c in calls])))[1].numpy()
        adv = np.zeros(len(calls), np.float32)
        by_env: dict[int, list[int]] = {}
        for j, c in enumerate(calls):
            by_env.setdefault(c.env, []).append(j)
        for idxs in by_env.values():
            running = 0.0
            for j in reversed(idxs):
                c = calls[j]
                discount = g ** c.dt * (1.0 - float(c.done))
                delta = c.reward + discount * v_next[j] - c.value
                running = delta + discount * lam * running
                adv[j] = running
        values = np.array([c.value for c in calls], np.float32)
        return adv, adv + values

    def _ppo_terms(self, logits, values, actions, old_logp, adv, returns):
        logp_all = F.log_softmax(logits, dim=-1)
        logp = logp_all.gather(1, actions[:, None]).squeeze(1)
        ratio = torch.exp(logp - old_logp)
        clip = self.cfg.clip_range
        policy = -torch.min(ratio * adv, torch.clamp(ratio, 1 - clip, 1 + clip) * adv).mean()
        value = F.mse_loss(values, returns)
        entropy = -(logp_all.exp() * logp_all).sum(-1).mean()
        return policy + self.cfg.vf_coef * value - self.cfg.ent_coef * entropy, logp_all

    def update(self, buf) -> dict[str, float]:
        """PPO epochs over the rollout; returns mean losses."""
        cfg = self.cfg
        adv, returns = self._gae(buf)
        flat = lambda a: a.reshape(-1, *a.shape[2:])  # noqa: E731
        obs, actions, old_logp = flat(buf["obs"]), flat(buf["actions"]), flat(buf["logp"])
        units, adv_f, ret_f = flat(buf["units"]), flat(adv), flat(returns)
        teacher = flat(buf["teacher"]) if buf["teacher"] is not None else None
        calls = buf["calls"] if self.router is not None else []
        if calls:
            r_adv, r_ret = self._router_targets(calls)
            r_obs = torch.as_tensor(np.stack([c.obs for c in calls]))
            r_act = torch.as_tensor([c.choice for c in calls])
            r_logp = torch.as_tensor([c.logp for c in calls], dtype=torch.float32)
        stats = {"loss_units": 0.0, "loss_router": 0.0, "imitation_kl": 0.0, "balance": 0.0}
        n = len(obs)
        batches = 0
        spec_opts = self.optimizers[:self.k]
        for _ in range(cfg.n_epochs):
            order = self.rng.permutation(n)
            for start in range(0, n, cfg.batch_size):
                idx = order[start:start + cfg.batch_size]
                loss = torch.zeros(())
                b_adv = torch.as_tensor(adv_f[idx])
                b_adv = (b_adv - b_adv.mean()) / (b_adv.std() + 1e-8) if len(idx) > 1 else b_adv
                for k, net in enumerate(self.specialists):
                    mask = units[idx] == k
                    if not mask.any():
                        continue
                    sel = idx[mask]
                    logits, values = net.logits_and_value(torch.as_tensor(obs[sel]))
                    terms, logp_all = self._ppo_terms(logits, values, torch.as_tensor(actions[sel]),
                                                      torch.as_tensor(old_logp[sel]), b_adv[torch.as_tensor(mask)],
                                                      torch.as_tensor(ret_f[sel]))
                    share = mask.mean()
                    loss = loss + share * terms
                    if teacher is not None:
                        p_t = torch.as_tensor(teacher[sel], dtype=torch.float32)
                        kl = (p_t * (torch.log(p_t.clamp_min(1e-8)) - logp_all)).sum(-1).mean()
                        loss = loss + share * cfg.imitation_coef * kl
                        stats["imitation_kl"] += kl.item() * share
                stats["loss_units"] += loss.item()
                self._step(loss, self.specialists, spec_opts)
                batches += 1
            if calls:  # the router's call-level batch is small: one step per epoch on all of it
                logits, values = self.router.logits_and_value(r_obs)
                ra = torch.as_tensor(r_adv)
                ra = (ra - ra.mean()) / (ra.std() + 1e-8) if len(ra) > 1 else ra
                terms, logp_all = self._ppo_terms(logits, values, r_act, r_logp, ra, torch.as_tensor(r_ret))
                f = torch.bincount(r_act, minlength=self.k).float() / len(r_act)
                balance = self.k * (f * logp_all.exp().mean(0)).sum()
                router_loss = terms + cfg.balance_coef * balance
                self._step(router_loss, [self.router], self.optimizers[self.k:])
                stats["loss_router"] += router_loss.item() / cfg.n_epochs
                stats["balance"] += balance.item() / cfg.n_epochs
        stats["loss_units"] /= max(batches, 1)
        stats["imitation_kl"] /= max(batches, 1)
        return stats

    def _step(self, loss: torch.Tensor, modules: list[nn.Module], optimizers: list) -> None:
        for opt in optimizers:
            opt.zero_grad()
        loss.backward()
        for m in modules:
            nn.utils.clip_grad_norm_(m.parameters(), self.cfg.max_grad_norm)
        for opt in optimizers:
            opt.step()

    # -- checkpoints --------------------------------------------------------------------------
    def state_dict(self) -> dict:
        return {
            "modules": [m.state_dict() for m in self.modules],
            "optimizers": [o.state_dict() for o in self.optimizers],
            "update": self.state.update, "steps": self.state.steps, "curve": self.state.curve,
            "rng": self.rng.bit_generator.state, "torch_rng": torch.get_rng_state(),
            "episode_seed": self._episode_seed,
        }

    def load_state_dict(self, state: dict) -> None:
        for m, s in zip(self.modules, state["modules"]):
            m.load_state_dict(s)
        for o, s in zip(self.optimizers, state["optimizers"]):
            o.load_state_dict(s)
        self.state = TrainState(update=state["update"], steps=state["steps"], curve=list(state["curve"]))
        self.rng.bit_generator.state = state["rng"]
        torch.set_rng_state(state["torch_rng"])
        self._episode_seed = state["episode_seed"]
        self._obs = np.stack([self._reset(i) for i in range(self.cfg.n_envs)])
        self.sessions = [self.executor.start(self._obs[i]) for i in range(self.cfg.n_envs)]
        self.open_calls = [[] for _ in range(self.cfg.n_envs)]
        self._seen_calls = [0] * self.cfg.n_envs

    def close(self) -> None:
        for env in self.envs:
            env.close()
