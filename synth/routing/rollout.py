"""Routed policies as artifacts, their environments, and counted evaluation episodes.

A `route` run stores its router and units the way a distilled student is stored
(:func:`synth.distill.loading.save_student`: ``student.pt`` + ``student.json``), with ``method``
(``hard``, ``soft`` or ``topk``) and ``top_k`` in the description, so any stage that reads a
student reads a routed pool too. :func:`run_hard_episodes` executes hard routing through the
policy-graph executor; :func:`run_mixture_episodes` steps the per-step mixture. Both count forward
passes with :class:`~synth.routing.core.ForwardCounter` (module calls, not estimates).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import gymnasium as gym
import numpy as np
import torch

from synth.artifacts import load_state_dict
from synth.distill.core import student_graph
from synth.distill.loading import load_student
from synth.distill.nets import PolicyNet, RouterNet
from synth.errors import ArtifactError
from synth.graph import Executor, PolicyGraph, RouterUnit, call_durations, forced_return_pct, switch_rate, usage_entropy
from synth.graph.returning import ReturnHeadUnit, returning_graph
from synth.routing.core import ForwardCounter, MixturePolicy, encoders, param_count

EVAL_SEED = 5_000_000  # evaluation episodes never reuse training seeds
#: The units' "return now" heads of a run trained with learned returns (k_min < k_max), beside ``student.pt``.
RETURN_HEADS_FILE = "return_heads.pt"


def make_route_env(env_id: str, t_max: int | None, reward_scale: float = 1.0) -> gym.Env:
    """MiniGrid ids as the teacher sees them (egocentric codes, ``t_max`` or the chapter's limit);
    any other registered id (``synth/VizdoomBasic-v0``) through ``gym.make``. ``reward_scale`` multiplies
    every reward (training envs only: evaluations report returns in the env's own units)."""
    from synth.envs.minigrid import TEACHER_ENVS, EgocentricImage, make_env, make_teacher_env, resolve_env_id

    full = resolve_env_id(env_id)
    if not full.startswith("MiniGrid-"):
        env = gym.make(full)
    else:
        short = full.removeprefix("MiniGrid-").removesuffix("-v0")
        limit = t_max or TEACHER_ENVS.get(short)
        env = make_teacher_env(full, limit) if limit else EgocentricImage(make_env(full))
    if reward_scale != 1.0:
        env = gym.wrappers.TransformReward(env, lambda r: r * reward_scale)
    return env


@dataclass
class RoutedPolicy:
    """A router and its K units, and how they are combined."""

    router: RouterNet
    units: list[PolicyNet]
    method: str
    horizon: int
    top_k: int | None
    meta: dict = field(default_factory=dict)
    #: One linear "return now" head per unit on its encoder features (learned returns), else None.
    return_heads: list[torch.nn.Linear] | None = None

    @property
    def k_min(self) -> int:
        """Commitment's lower bound: ``horizon`` (fixed commitment) unless trained with learned returns."""
        return int(self.meta.get("k_min") or self.horizon)

    @property
    def mixture(self) -> MixturePolicy:
        return MixturePolicy(self.router, self.units, self.top_k if self.method == "topk" else None)

    @property
    def params(self) -> int:
        return param_count([self.router, *self.units])


def load_routed(run) -> RoutedPolicy:
    """The routed policy of a `route` run (with its units' return heads where it learned returns)."""
    router, units, meta = load_student(run)
    return RoutedPolicy(router, units, meta.get("method", "hard"), meta["horizon"], meta.get("top_k"), meta,
                        load_return_heads(run, units, meta))


def load_return_heads(run, units: list[PolicyNet], meta: dict) -> list[torch.nn.Linear] | None:
    """The return heads of a student trained with ``k_min < horizon`` (``return_heads.pt``), else None."""
    if int(meta.get("k_min") or meta["horizon"]) >= meta["horizon"]:
        return None
    heads = [torch.nn.Linear(net.encoder.out_dim, 1) for net in units]
    try:
        torch.nn.ModuleList(heads).load_state_dict(load_state_dict(run.file(RETURN_HEADS_FILE)))
    except (ArtifactError, KeyError, RuntimeError) as exc:
        raise ArtifactError(f"{run.path}: trained with learned returns (k_min={meta['k_min']} < "
                            f"H={meta['horizon']}) but its return heads cannot be read: {exc}") from exc
    return heads


def hard_graph(router: RouterNet, units: list[PolicyNet], horizon: int, greedy: bool, seed: int,
               return_heads: list[torch.nn.Linear] | None = None, k_min: int | None = None) -> PolicyGraph:
    """The executable hard-routing graph: ``k_min = k_max = H`` (:func:`student_graph`), or with
    ``return_heads`` each unit a :class:`ReturnHeadUnit` bounded ``(k_min, H)`` that acts and decides
    its return from one forward of its encoder."""
    if return_heads is None:
        return student_graph(router, units, horizon, greedy, seed)
    if len(return_heads) != len(units):
        raise ArtifactError(f"{len(return_heads)} return heads for {len(units)} units")
    rng = np.random.default_rng(seed)
    names = [f"s{i}" for i in range(len(units))]

    def scorer(obs, ctx):
        with torch.no_grad():
            return router(torch.as_tensor(np.asarray(obs))[None]).squeeze(0).numpy()

    def heads_of(net: PolicyNet, head: torch.nn.Linear):
        @torch.no_grad()
        def heads(obs):
            h = net.encoder(torch.as_tensor(np.asarray(obs))[None])
            return net.pi(h)[0].numpy(), float(head(h)[0, 0])
        return heads

    units_ = {name: ReturnHeadUnit(heads_of(net, head), greedy=greedy, rng=rng)
              for name, net, head in zip(names, units, return_heads)}
    return returning_graph(RouterUnit(names, scorer, greedy=greedy, rng=rng), units_, k_min or horizon, horizon)


def counter_for(router, units) -> ForwardCounter:
    """Forward rows of the units together (``expert``) and of the router (``router``)."""
    return ForwardCounter({"expert": encoders(units), "router": encoders([router])})


@dataclass
class Episodes:
    """What counted evaluation episodes produced (per-step lists are per episode)."""

    returns: list[float] = field(default_factory=list)
    lengths: list[int] = field(default_factory=list)
    successes: list[bool] = field(default_factory=list)
    acting: list[list[int]] = field(default_factory=list)
    durations: list[int] = field(default_factory=list)
    forced_pct: float = 0.0
    finished_calls: int = 0
    forced_calls: int = 0
    chosen_calls: int = 0
    weights: list[np.ndarray] = field(default_factory=list)
    forwards: dict[str, int] = field(default_factory=dict)
    traces: list[list[dict]] = field(default_factory=list)


def run_hard_episodes(policy: RoutedPolicy, env, episodes: int, seed: int, greedy: bool,
                      max_steps: int) -> Episodes:
    """Hard routing through the executor: one unit forwarded per step, the router once per call (a
    unit whose return head returns is forwarded again by the next unit on the same state)."""
    graph = hard_graph(policy.router, policy.units, policy.horizon, greedy, seed, policy.return_heads, policy.k_min)
    executor = Executor(graph, record_buffers=False)
    out, records = Episodes(), []
    with counter_for(policy.router, policy.units) as fc:
        for i in range(episodes):
            ep = executor.run_episode(env, seed=EVAL_SEED + seed * 10_000 + i, max_steps=max_steps)
            out.returns.append(ep.total_return)
            out.lengths.append(ep.length)
            out.successes.append(ep.success)
            out.acting.append([int(a[1:]) for a in ep.acting])
            records += ep.trace
            if i < 10:
                out.traces.append([r.to_dict() for r in ep.trace])
    out.durations = call_durations(records).tolist()
    out.finished_calls = sum(r.caller is not None and r.ended in ("returned", "forced", "depth_limit") for r in records)
    out.forced_pct = forced_return_pct(records)
    out.forced_calls = sum(r.caller is not None and r.ended == "forced" for r in records)
    out.chosen_calls = sum(r.caller is not None and r.ended == "returned" for r in records)
    out.forwards = dict(fc.rows)
    return out


@torch.no_grad()
def run_mixture_episodes(policy: RoutedPolicy, env, episodes: int, seed: int, greedy: bool,
                         max_steps: int) -> Episodes:
    """The per-step mixture: the router and the mixed units forwarded at every step; the acting
    unit recorded is the highest-weighted one."""
    net, rng, k = policy.mixture, np.random.default_rng(seed), len(policy.units)
    out = Episodes()
    with counter_for(policy.router, policy.units) as fc:
        for i in range(episodes):
            obs, info = env.reset(seed=EVAL_SEED + seed * 10_000 + i)
            total, acting, done, t = 0.0, [], False, 0
            while not done:
                logp, _, idx, log_w = net.mix(torch.as_tensor(np.asarray(obs))[None])
                probs = logp[0].exp().numpy().astype(np.float64)
                action = int(probs.argmax()) if greedy else int(rng.choice(len(probs), p=probs / probs.sum()))
                w = np.zeros(k)
                w[idx[0].numpy()] = log_w[0].exp().numpy()
                out.weights.append(w)
                acting.append(int(w.argmax()))
                obs, reward, terminated, truncated, info = env.step(action)
                total, t = total + float(reward), t + 1
                done = terminated or truncated or t >= max_steps
            out.returns.append(total)
            out.lengths.append(t)
            out.successes.append(bool(info["is_success"]) if "is_success" in info else total > 0)
            out.acting.append(acting)
    out.forwards = dict(fc.rows)
    return out


def run_episodes(policy: RoutedPolicy, env, episodes: int, seed: int, greedy: bool, max_steps: int) -> Episodes:
    """Counted episodes of a routed policy, whichever way it combines its units."""
    fn = run_hard_episodes if policy.method == "hard" else run_mixture_episodes
    return fn(policy, env, episodes, seed, greedy, max_steps)


def episode_metrics(policy: RoutedPolicy, eps: Episodes) -> dict:
    """Table 5.8-5.10 quantities of counted episodes.

    Usage entropy is over the acting unit's step shares under hard routing and over the mean
    mixture weights under soft routing (the chapter's soft-MoE usage); switch rate is changes of
    the acting (highest-weighted) unit per step; calls exist only under hard routing.
    """
    k, steps = len(policy.units), max(sum(eps.lengths), 1)
    if policy.method == "hard":
        counts = np.bincount(np.concatenate([np.asarray(a, np.int64) for a in eps.acting]), minlength=k)
        usage = counts / counts.sum()
    else:
        usage = np.mean(eps.weights, axis=0)
    durations = np.asarray(eps.durations, np.float64)
    fp = {name: rows / steps for name, rows in eps.forwards.items()}
    return {
        "method": policy.method, "k": k, "horizon": policy.horizon, "top_k": policy.top_k,
        "episodes": len(eps.returns), "steps": int(sum(eps.lengths)),
        "return_mean": float(np.mean(eps.returns)), "return_std": float(np.std(eps.returns)),
        "success_rate": float(np.mean(eps.successes)), "success_pct": 100 * float(np.mean(eps.successes)),
        "length_mean": float(np.mean(eps.lengths)),
        "usage": [float(u) for u in usage], "usage_entropy": usage_entropy(usage),
        "switch_rate": switch_rate(eps.acting),
        "call_duration_mean": float(durations.mean()) if durations.size else None,
        "call_duration_std": float(durations.std()) if durations.size else None,
        # a share of finished calls: none finish where every call ends with its episode
        "forced_return_pct": eps.forced_pct if policy.method == "hard" and eps.finished_calls else None,
        "finished_calls": eps.finished_calls,
        # how calls ended: chosen by a unit's return head (k_min <= steps < k_max) or forced at k_max
        "forced_calls": eps.forced_calls if policy.method == "hard" else None,
        "chosen_calls": eps.chosen_calls if policy.method == "hard" else None,
        "k_min": policy.k_min if policy.method == "hard" else None,
        "expert_fp_per_step": fp.get("expert", 0.0), "router_fp_per_step": fp.get("router", 0.0),
        "total_fp_per_step": fp.get("expert", 0.0) + fp.get("router", 0.0),
        "params": policy.params,
    }


@torch.no_grad()
def mixture_states(policy: RoutedPolicy, env, steps: int, seed: int, greedy: bool) -> tuple[np.ndarray, np.ndarray]:
    """``steps`` states of the mixture's own episodes and the unit that dominated its mixture at each."""
    from synth.routing.core import dominant_units

    net, rng = policy.mixture, np.random.default_rng(seed)
    states, dominant = [], []
    obs, _ = env.reset(seed=EVAL_SEED // 2 + seed * 10_000)
    episode = 0
    while len(states) < steps:
        logp, _, idx, log_w = net.mix(torch.as_tensor(np.asarray(obs))[None])
        states.append(np.array(obs, copy=True))
        dominant.append(int(dominant_units(log_w, idx)[0]))
        probs = logp[0].exp().numpy().astype(np.float64)
        action = int(probs.argmax()) if greedy else int(rng.choice(len(probs), p=probs / probs.sum()))
        obs, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            episode += 1
            obs, _ = env.reset(seed=EVAL_SEED // 2 + seed * 10_000 + episode)
    return np.stack(states), np.asarray(dominant, np.int64)
