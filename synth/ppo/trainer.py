"""GraphPPO: PPO over a policy graph executed by the policy-graph executor.

Each sub-environment has its own :class:`~synth.graph.Session`, so commitment, forced
returns and the router's call-level transitions come from the executor itself. Collection
forwards only what acts: the router on the envs whose call is due (batched), and each unit
on the envs it acts in (an idle unit is not forwarded); for the conv nets these small forwards
run on numpy copies of the weights, every row through its own unit's weights
(:mod:`synth.ppo.infer`), else one torch forward per acting unit. The counters in
:attr:`GraphPPO.forwards` count those rows (a mixture as the single unit: the rows of its units and
its router).

Updates (after every rollout of ``n_envs * n_steps`` steps), maths in :mod:`synth.ppo.core`:

* units: PPO-clip on each one's own buffer (the steps it acted, in minibatches of
  ``batch_size``), advantages from unit-local GAE
  (:func:`~synth.ppo.core.segment_gae`: a unit's segment bootstraps from its own value of
  the state it returns in; truncation bootstraps, termination does not), plus
  ``imitation_coef * KL(pi_teacher || pi_unit)`` on the visited states; with ``unit_update: stacked``
  every unit's minibatch ``j`` in one grouped forward and backward (the same minibatches and steps);
* router: PPO-clip on the calls completed in the rollout, call-level GAE with ``gamma**dt``,
  plus ``balance_coef * K * sum_i f_i P_i``;
* return heads (learned returns, ``k_min < H``): trained with their unit, a return row's advantage
  :func:`~synth.ppo.core.termination_advantage` ``V_router(s) - V_unit(s) - centre - xi`` (the config's
  ``deliberation_cost``, ``centre_return_gap``; ``unit_bootstrap: router`` bootstraps a unit's segment
  from the router's value where its call returns, :meth:`GraphUpdates._unit_targets`).

**Calls across rollouts.** A call still open when a rollout ends stays open; it is trained in
the rollout in which it returns. The log-probability and value of every call are recomputed
at the start of the update that uses it, with the router as it stands then (for a call made
in the same rollout that is the router that made it, so nothing changes). The stored
log-probability of a straddling call would belong to a router that no longer exists and make
its PPO ratio meaningless; closing it at the boundary instead would bootstrap from the
router's value of a state where the router does not decide, and split one decision into two
transitions. The cost: a straddling call's ratio is taken against the current router, though
an older one sampled it (at most one call per env per rollout, ``H / n_steps`` of the calls).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
import torch
from torch import nn

from synth import numerics
from synth.nets.policy import PolicyNet, RouterNet, stackable, stackable_router
from synth.ppo.config import PPOConfig
from synth.ppo.core import bernoulli_logp, sample_categorical
from synth.ppo.infer import NumpyConvNets, router_heads, unit_heads
from synth.ppo.stepper import make_stepper
from synth.ppo.update import GraphUpdates
from synth.errors import ConfigError
from synth.graph import RETURN, Commitment, Delegate, Executor, PolicyGraph, Unit, two_level_graph


@dataclass(frozen=True)
class _Deferred:
    """What a unit returns to the executor during collection: its action is sampled afterwards."""

    unit: int


class _BatchedUnit(Unit):
    def __init__(self, k: int, trainer: GraphPPO):
        self.k = k
        self.trainer = trainer

    def _decide(self, obs, ctx):
        # a return the unit's head sampled before the step (learned returns), taken once
        returning = self.trainer._returning
        if self.trainer._env_i in returning:
            returning.discard(self.trainer._env_i)
            return RETURN
        return _Deferred(self.k)


class _BatchedRouter(Unit):
    can_act = False

    def __init__(self, trainer: GraphPPO):
        self.trainer = trainer

    def _decide(self, obs, ctx):
        return Delegate(f"s{self.trainer._route(obs)}")


@dataclass
class Call:
    """A router decision: opened at the call, completed when the callee returns."""

    env: int
    obs: np.ndarray
    choice: int
    reward: float = 0.0
    dt: int = 0
    terminated: bool = False
    episode_end: bool = False
    s_return: np.ndarray | None = None
    ended: str = ""
    """How the call ended: ``forced`` (k_max), ``returned`` (the unit's own return), ``episode_end``."""


@dataclass
class TrainState:
    """What a checkpoint holds besides the networks and optimisers."""

    update: int = 0
    steps: int = 0
    curve: list[dict] = field(default_factory=list)
    forced_returns: int = 0
    chosen_returns: int = 0
    recent: list[tuple[float, bool]] = field(default_factory=list)
    """(return, success) of the last 100 training episodes, the curve's ``train_*`` columns."""


class GraphPPO(GraphUpdates):
    """PPO over a router + K units (K = 1 and ``router=None``: a monolithic student).

    Args:
        router: Router network, or None for a single-unit graph.
        specialists: Unit networks (``logits_and_value(obs) -> (logits, value)``).
        env_fn: ``env_fn(i) -> gym.Env`` for sub-environment ``i``.
        config: Hyperparameters.
        horizon: Commitment horizon H: ``k_max``, and ``k_min`` too unless ``config.k_min`` is set
            below it (learned early returns, see :meth:`_decide_returns`).
        teacher_probs: ``f(obs_batch uint8) -> (N, A) probs`` for the imitation term, or None.
        router_loss: ``f(probs, choices) -> scalar`` added to the router's loss on every minibatch
            (``probs`` the router's ``(N, K)`` distribution at the calls, ``choices`` the units
            chosen), e.g. route 2's usage-threshold penalty; None adds nothing.
        fast_paths: The conv nets' fast paths (the default; other architectures have none):
            collection forwards on numpy copies of the weights (:mod:`synth.ppo.infer`) and
            update minibatches laid out channels-first in memory (:meth:`_minibatch`). False: the
            reference path, torch forwards per unit and plain minibatches (the same samples and
            parameters up to float rounding, tests/ppo/test_infer.py).
    """

    def __init__(self, router: RouterNet | None, specialists: Sequence[PolicyNet],
                 env_fn: Callable[[int], object], config: PPOConfig, horizon: int,
                 teacher_probs: Callable[[np.ndarray], np.ndarray] | None = None,
                 router_loss: Callable[[torch.Tensor, torch.Tensor], torch.Tensor] | None = None,
                 fast_paths: bool = True):
        self.router = router
        self.specialists = list(specialists)
        self.k = len(self.specialists)
        if router is None and self.k != 1:
            raise ValueError(f"a graph without router needs exactly one unit, got {self.k}")
        self.cfg = config
        self.horizon = horizon
        self.teacher_probs = teacher_probs if config.imitation_coef > 0 else None
        self.router_loss = router_loss
        self.k_min = horizon if config.k_min is None else config.k_min
        if not 1 <= self.k_min <= horizon:
            raise ConfigError(f"k_min: expected 1 <= k_min <= horizon={horizon}, got {self.k_min}")
        #: Learned early returns: each unit has a Bernoulli "return now" head on its features, sampled
        #: at every step of a call from k_min on (before k_min a return is impossible, at k_max forced).
        self.learned_returns = self.k_min < horizon
        if self.learned_returns and router is None:
            raise ConfigError("k_min < horizon needs a router to return to (a graph of K >= 2 units)")
        self.modules: list[nn.Module] = self.specialists + ([router] if router is not None else [])
        self.rng = np.random.default_rng(config.seed)
        torch.manual_seed(config.seed)
        self.return_heads: nn.ModuleList | None = None
        params = [list(m.parameters()) for m in self.modules]
        if self.learned_returns:
            self.return_heads = nn.ModuleList(nn.Linear(net.encoder.out_dim, 1) for net in self.specialists)
            p0 = 1.0 / (horizon - self.k_min + 1)  # a return about midway between the bounds at first
            with torch.no_grad():
                for head in self.return_heads:
                    head.weight.mul_(0.01)
                    head.bias.fill_(float(np.log(p0 / (1 - p0))))
            for k, head in enumerate(self.return_heads):
                params[k] += list(head.parameters())
        self.optimizers = [numerics.adam(ps, lr=config.learning_rate, eps=1e-5) for ps in params]
        self._params = params
        #: ``unit_update: stacked`` where the units can be stacked (GraphUpdates._stacked_unit_epoch)
        self.stacked_units = config.unit_update == "stacked" and stackable(self.specialists)
        #: the router's minibatches folded into the stacked units' (GraphUpdates._stacked_unit_epoch)
        self.stacked_router = self.stacked_units and router is not None and stackable_router(router, self.specialists)
        #: env stepper processes (0 or 1), ``env_workers`` resolved once, here (``auto``: from the free cores)
        self.env_workers = config.workers()
        self.stepper = make_stepper(env_fn, config.n_envs, config.seed * 1_000_003, self.env_workers)
        self.envs = self.stepper.envs
        # two groups of envs alternate (unless env_workers is 0): with a stepper process one is stepped
        # while the other is forwarded (at the cost of more, smaller forwards). The groups do not depend
        # on where the envs are stepped, so ``auto`` gives the same bytes at any load; the per-step
        # draws make them change nothing sampled, up to float rounding of the smaller batches
        half = config.n_envs // 2
        self._groups = [(0, half), (half, config.n_envs)] if half and config.env_groups == 2 else [(0, config.n_envs)]
        specs = {f"s{i}": _BatchedUnit(i, self) for i in range(self.k)}
        self.graph: PolicyGraph = two_level_graph(_BatchedRouter(self), specs, horizon=horizon)
        if self.learned_returns:
            self.graph = PolicyGraph(self.graph.units, [("router", name) for name in specs], root="router",
                                     commitment={name: Commitment(self.k_min, horizon) for name in specs})
        self._returning: set[int] = set()
        self._env_i = -1
        self.executor = Executor(self.graph, gamma=config.gamma, record_buffers=False)
        self.state = TrainState()
        #: Rows forwarded during collection: ``unit`` (every unit together), ``router``, ``steps``.
        self.forwards = {"unit": 0, "router": 0, "steps": 0}
        self._unit_index = {f"s{i}": i for i in range(self.k)}
        #: numpy copies of the conv nets for collection's small forwards (None: torch forwards)
        self._fast_units = (NumpyConvNets(self.specialists, unit_heads)
                            if fast_paths and NumpyConvNets.supports(self.specialists) else None)
        self._fast_router = (NumpyConvNets([router], router_heads)
                             if fast_paths and router is not None and NumpyConvNets.supports([router]) else None)
        self._conv_units = self._fast_units is not None
        self._numpy_units = self._numpy_router = False  # set at each rollout (collect)
        self._conv_router = self._fast_router is not None
        self._start_episodes()

    @property
    def _episode_seed(self) -> int:
        return self.stepper.episode_seed

    # -- execution --------------------------------------------------------------------------
    def _start_episodes(self) -> None:
        self._obs = self.stepper.reset_all()
        self.sessions = [self.executor.start(self._obs[i].copy()) for i in range(self.cfg.n_envs)]
        self.open_calls: list[list[Call]] = [[] for _ in range(self.cfg.n_envs)]
        self._seen_calls = [0] * self.cfg.n_envs

    def _route(self, obs: np.ndarray) -> int:
        """The router's decision for the env being stepped (its logits prepared, else forwarded alone)."""
        i = self._env_i
        if self.router is None:
            return 0
        logits = self._router_logits.get(i)
        if logits is None:  # a call the trainer could not foresee (a unit's own Return)
            logits = self._forward_router(obs[None])[0]
        choice, _ = sample_categorical(logits[None], u=self._draws[0, i:i + 1])
        self.open_calls[i].append(Call(i, obs, int(choice[0])))  # obs: the copy _choose_units made
        return int(choice[0])

    @torch.no_grad()
    def _forward_router(self, obs: np.ndarray) -> np.ndarray:
        self.forwards["router"] += len(obs)
        if self._numpy_router:
            return self._fast_router(obs)[0].astype(np.float64)
        return self.router(torch.as_tensor(obs)).numpy().astype(np.float64)

    @torch.no_grad()
    def _act_units(self, obs: np.ndarray, units: np.ndarray, u: np.ndarray,
                   known: dict | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Actions, their log-probs and the acting unit's values: each acting unit forwarded once,
        on its rows only; one sampling call for all rows (``u``: their uniform draws). ``known``:
        row -> (logits, value) already forwarded by the same unit on the same state (its return head
        decided to go on), not forwarded again."""
        logits, values = None, np.zeros(len(obs), np.float32)
        known = known or {}
        fresh = np.ones(len(obs), bool)
        fresh[list(known)] = False
        if self._numpy_units:  # every acting unit on its rows, in numpy
            rows = np.flatnonzero(fresh)
            if len(rows):
                out, value = self._fast_units(obs[rows], units[rows])
                logits = np.zeros((len(obs), out.shape[1]), np.float64)
                logits[rows], values[rows] = out, value[:, 0]
                self.forwards["unit"] += len(rows)
        else:
            for k in np.unique(units):
                rows = np.flatnonzero((units == k) & fresh)
                if len(rows) == 0:
                    continue
                out, value = self.specialists[k].logits_and_value(torch.as_tensor(obs[rows]))
                if logits is None:
                    logits = np.zeros((len(obs), out.shape[1]), np.float64)
                logits[rows], values[rows] = out.numpy(), value.numpy()
                self._count_unit_rows(k, len(rows))
        for row, (out, value) in known.items():
            if logits is None:
                logits = np.zeros((len(obs), len(out)), np.float64)
            logits[row], values[row] = out, value
        actions, logp = sample_categorical(logits, u=u)
        return actions, logp.astype(np.float32), values

    def _count_unit_rows(self, k: int, rows: int) -> None:
        """Count unit ``k``'s forward on ``rows`` observations: one unit row each, or, for a unit that
        mixes others (route 2's soft MoE and soft top-k, ``forward_rows``), the rows its units and its
        router are forwarded on (top-k: k unit rows and one router row per observation)."""
        forward_rows = getattr(self.specialists[k], "forward_rows", None)
        unit_rows, router_rows = forward_rows(rows) if forward_rows is not None else (rows, 0)
        self.forwards["unit"] += unit_rows
        self.forwards["router"] += router_rows

    @torch.no_grad()
    def _unit_heads(self, k: int, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Unit ``k``'s action logits, value and return logit (its return head on its features)."""
        net = self.specialists[k]
        h = net.encoder(obs)
        return (nn.functional.linear(h, net.pi.weight, net.pi.bias),
                nn.functional.linear(h, net.v.weight, net.v.bias).squeeze(-1), self.return_heads[k](h).squeeze(-1))

    def _decide_returns(self, lo: int, hi: int, t: int) -> dict:
        """Learned returns: every env of ``lo:hi`` whose unit is between k_min and k_max steps into
        its call forwards that unit (batched per unit) and samples "return now" ~ Bernoulli(sigmoid(head))
        with its third uniform. Returning envs join ``_returning`` and their decision is kept as a
        return row of the unit (``_return_rows``); the others keep the forward for their action
        (returned: row -> (logits, value)), and ``log(1 - beta)`` joins the action's log-prob."""
        known = {}
        deciding: dict[int, list[int]] = {}
        for i in range(lo, hi):
            stack = self.sessions[i].stack
            top = stack[-1]
            if len(stack) > 1 and top.k_min <= top.steps < top.k_max:
                deciding.setdefault(self._unit_index[top.unit], []).append(i)
        for k, envs in deciding.items():
            logits, values, ret = self._unit_heads(k, torch.as_tensor(self._obs[envs]))
            self.forwards["unit"] += len(envs)
            logp_ret, logp_stay = bernoulli_logp(ret.numpy().astype(np.float64))
            total, count = self._return_probs
            self._return_probs = (total + float(np.exp(logp_ret).sum()), count + len(envs))
            for j, i in enumerate(envs):
                if self._draws[2, i] < np.exp(logp_ret[j]):
                    self._returning.add(i)
                    self._return_rows.append({"unit": k, "obs": self._obs[i].copy(), "logp": float(logp_ret[j]),
                                              "value": float(values[j]), "env": i, "t": t})
                else:
                    known[i - lo] = (logits[j].numpy().astype(np.float64), float(values[j]))
                    self._decided[i] = float(logp_stay[j])
        return known

    def _choose_units(self, lo: int, hi: int) -> np.ndarray:
        """Run the sessions of envs ``lo:hi`` to their acting unit (routing where a call is due, or
        where a unit's return head returned); the units' indices."""
        obs = self._obs
        due = ([i for i in range(lo, hi) if self.sessions[i].call_due or i in self._returning]
               if self.router is not None else [])
        self._router_logits = dict(zip(due, self._forward_router(obs[due]))) if due else {}
        units = np.zeros(hi - lo, np.int64)
        for i in range(lo, hi):
            self._env_i = i
            # a copy: a call force-returned here keeps it as its s_return until the update, and
            # ``_obs`` is overwritten by the next step (a view read as the env's last state)
            units[i - lo] = self.sessions[i].act(obs[i].copy()).unit
        return units

    def _close_calls(self, i: int) -> None:
        """Fill the open calls of env ``i`` that the executor has just completed."""
        session = self.sessions[i]
        new = session.call_buffers[self.graph.root][self._seen_calls[i]:]
        self._seen_calls[i] += len(new)
        for tr in new:
            if self.router is None:
                continue
            call = self.open_calls[i].pop(0)
            call.reward, call.dt, call.s_return = float(tr.reward), int(tr.dt), tr.s_return
            call.terminated, call.episode_end = bool(tr.done), tr.ended == "episode_end"
            call.ended = tr.ended
            self._finished.append(call)

    def collect(self) -> dict:
        """One rollout of ``n_steps`` per env; returns the step arrays and completed calls."""
        # oneDNN's set-up costs more than a tiny net's forward on a handful of rows (87 vs 217 us
        # per forward on 2 rows, bench/bench_finetune.py); minibatch updates keep it
        # the numpy copies as the nets are now (updated since the last rollout); nets watched by
        # forward hooks (a forward-pass counter) are forwarded in torch, where the hooks see them
        self._numpy_units, self._numpy_router = (fast is not None and not fast.hooked()
                                                 for fast in (self._fast_units, self._fast_router))
        for fast, used in ((self._fast_units, self._numpy_units), (self._fast_router, self._numpy_router)):
            if used:
                fast.refresh()
        previous = torch.backends.mkldnn.enabled
        torch.backends.mkldnn.enabled = False
        try:
            return self._collect()
        finally:
            torch.backends.mkldnn.enabled = previous

    def _collect(self) -> dict:
        """Each step draws its uniforms for every env first (row 0 the router's, row 1 the action's),
        so the groups, and whether a process steps them, change nothing in what is sampled."""
        n, e = self.cfg.n_steps, self.cfg.n_envs
        shape = self._obs.shape[1:]
        dtype = self._obs.dtype  # uint8 codes (MiniGrid) or float frames in [0, 1] (pixel envs)
        buf = {"obs": np.zeros((n, e, *shape), dtype), "next_obs": np.zeros((n, e, *shape), dtype),
               "actions": np.zeros((n, e), np.int64), "logp": np.zeros((n, e), np.float32),
               "values": np.zeros((n, e), np.float32), "rewards": np.zeros((n, e), np.float32),
               "terminated": np.zeros((n, e), bool), "dones": np.zeros((n, e), bool),
               "units": np.zeros((n, e), np.int64)}
        self._finished: list[Call] = []
        episodes: list[tuple[float, bool]] = []
        learned = self.learned_returns
        marking = learned and self.cfg.unit_bootstrap == "router"
        if learned:
            buf["decided"] = np.zeros((n, e), bool)
            buf["return_rows"] = self._return_rows = []
            self._return_probs = (0.0, 0)  # sum and count of the heads' return probabilities where they decided
        if marking:
            buf["call_end"] = np.zeros((n, e), bool)
        for t in range(n):
            # learned returns draw a third uniform per env (the return head's); fixed commitment does not
            self._draws = self.rng.random((3 if learned else 2, e))
            for lo, hi in self._groups:
                if t > 0:
                    self._absorb(t - 1, lo, hi, buf, episodes)
                buf["obs"][t, lo:hi] = self._obs[lo:hi]
                known = None
                if learned:
                    self._decided = {}
                    known = self._decide_returns(lo, hi, t)
                if marking and t > 0:
                    self._mark_call_ends(lo, hi, buf["call_end"][t - 1])
                units = self._choose_units(lo, hi)
                actions, buf["logp"][t, lo:hi], buf["values"][t, lo:hi] = self._act_units(
                    self._obs[lo:hi], units, self._draws[1, lo:hi], known)
                if learned:
                    for i, logp_stay in self._decided.items():
                        buf["logp"][t, i] += logp_stay
                        buf["decided"][t, i] = True
                buf["units"][t, lo:hi], buf["actions"][t, lo:hi] = units, actions
                for i in range(lo, hi):
                    self.sessions[i].resolve(int(actions[i - lo]))
                self.stepper.send(lo, hi, actions)
        for lo, hi in self._groups:
            self._absorb(n - 1, lo, hi, buf, episodes)
        self.forwards["steps"] += n * e
        buf["calls"], buf["episodes"] = self._finished, episodes
        if learned:
            total, count = self._return_probs
            buf["return_prob"] = total / count if count else float("nan")
        return buf

    def _mark_call_ends(self, lo: int, hi: int, ended: np.ndarray) -> None:
        """Mark in ``ended`` (the previous step's row) the envs of ``lo:hi`` whose call returns now, before
        this step acts: forced (k_max reached) or chosen (the head's return, sampled just before)."""
        for i in range(lo, hi):
            stack = self.sessions[i].stack
            if len(stack) > 1 and (stack[-1].steps >= stack[-1].k_max or i in self._returning):
                ended[i] = True

    def _absorb(self, t: int, lo: int, hi: int, buf: dict, episodes: list) -> None:
        """Read step ``t`` of envs ``lo:hi`` back from the stepper into the sessions and the buffer."""
        out = self.stepper.recv(lo, hi)
        for i in range(lo, hi):
            session = self.sessions[i]
            # copies: the stepper's arrays are overwritten by the next step, and the sessions
            # keep observations (a call's s_return) until the update
            next_obs, reward = out.next_obs[i].copy(), float(out.rewards[i])
            terminated, truncated = bool(out.terminated[i]), bool(out.truncated[i])
            session.observe(reward, next_obs, terminated, truncated)
            self._close_calls(i)
            buf["next_obs"][t, i], buf["rewards"][t, i] = next_obs, reward
            buf["terminated"][t, i], buf["dones"][t, i] = terminated, terminated or truncated
            if terminated or truncated:  # success by the env's own rule where it has one, else a positive last reward
                known = int(out.success[i])
                episodes.append((float(session.trace[0].reward), bool(known) if known >= 0 else reward > 0))
                next_obs = out.reset_obs[i].copy()
                self.sessions[i] = self.executor.start(next_obs)
                self._seen_calls[i] = 0
            self._obs[i] = next_obs


    # -- checkpoints --------------------------------------------------------------------------
    def state_dict(self) -> dict:
        """Everything the next update depends on, between two updates: networks, optimisers, counters,
        the curve, RNG states, and the episodes in flight (each env's seed and actions, the last
        observations, each env's executor session with its open calls, and the router's open calls)
        where the envs can be replayed (:meth:`~synth.ppo.stepper.Stepper.episode_states`; else
        a resumed run starts new episodes). Loads with ``weights_only=True``."""
        episodes = self.stepper.episode_states()
        return {
            "modules": [m.state_dict() for m in self.modules],
            **({"return_heads": self.return_heads.state_dict()} if self.return_heads is not None else {}),
            "optimizers": [o.state_dict() for o in self.optimizers],
            "update": self.state.update, "steps": self.state.steps, "curve": self.state.curve,
            "returns": [self.state.forced_returns, self.state.chosen_returns],
            "rng": self.rng.bit_generator.state, "torch_rng": torch.get_rng_state(),
            "episode_seed": self._episode_seed, "forwards": dict(self.forwards),
            "recent": [list(e) for e in self.state.recent],
            "episodes": None if episodes is None else {
                "envs": episodes, "obs": torch.from_numpy(self._obs.copy()),
                "sessions": [s.state_dict() for s in self.sessions], "seen_calls": list(self._seen_calls),
                "open_calls": [[{"obs": torch.from_numpy(c.obs.copy()), "choice": c.choice} for c in calls]
                               for calls in self.open_calls]},
        }

    def load_state_dict(self, state: dict) -> bool:
        """Restore :meth:`state_dict`; True where the episodes in flight were rebuilt (the run goes on
        exactly), False where they could not be (new episodes start: a resume unlike no resume)."""
        for m, s in zip(self.modules, state["modules"]):
            m.load_state_dict(s)
        if self.return_heads is not None:
            self.return_heads.load_state_dict(state["return_heads"])
        for o, s in zip(self.optimizers, state["optimizers"]):
            o.load_state_dict(s)
        forced, chosen = state.get("returns", [0, 0])
        self.state = TrainState(update=state["update"], steps=state["steps"], curve=list(state["curve"]),
                                forced_returns=forced, chosen_returns=chosen,
                                recent=[(float(r), bool(s)) for r, s in state.get("recent", [])])
        self.rng.bit_generator.state = state["rng"]
        torch.set_rng_state(state["torch_rng"])
        self.stepper.set_episode_seed(state["episode_seed"])
        self.forwards = dict(state.get("forwards", self.forwards))
        episodes = state.get("episodes")
        if episodes is None:  # envs that cannot be replayed: the episodes in flight at the kill are lost
            self._start_episodes()
            return False
        obs = self.stepper.restore_episodes(episodes["envs"])
        if not np.array_equal(obs, episodes["obs"].numpy()):
            raise RuntimeError("the envs replayed their episodes to other observations than the checkpoint's: "
                               "this run cannot be resumed exactly")
        self._obs = obs
        self.sessions = [self.executor.restore(s) for s in episodes["sessions"]]
        self._seen_calls = list(episodes["seen_calls"])
        self.open_calls = [[Call(i, c["obs"].numpy(), int(c["choice"])) for c in calls]
                           for i, calls in enumerate(episodes["open_calls"])]
        return True

    def close(self) -> None:
        self.stepper.close()
