"""Counted evaluation episodes of a routed pool: hard routing through the policy-graph executor
(:func:`run_hard_episodes`), the per-step mixture stepped directly (:func:`run_mixture_episodes`), each
counting forward passes with :class:`~synth.ppo.pools.ForwardCounter` (module calls, not estimates),
and the metrics of a set of episodes (:func:`episode_metrics`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch

from synth.graph import Executor, call_durations, forced_return_pct, switch_rate, usage_entropy
from synth.ppo.pools import RoutedPolicy, counter_for, hard_graph


EVAL_SEED = 5_000_000  # evaluation episodes never reuse training seeds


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
    from synth.ppo.pools import dominant_units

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
