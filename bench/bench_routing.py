"""Per-step inference wall time of hard routing vs soft MoE vs soft top-2 (Section 5.7), in one run.

K units and a router, each the chapter's CNN (conv 32 8x8 s4, conv 64 4x4 s2, conv 64 3x3 s1,
linear 256) on ViZDoom's 4x84x84 frames, one observation per step (acting, batch 1):

* hard: the policy graph under the executor: one unit forwarded per step, the router once per
  call of H steps (k_min = k_max = H);
* soft: the router and all K units every step, actions sampled from the mixture;
* topk: the router and the k chosen units every step.

Rounds interleave the three methods (the machine is shared) and the medians are printed with
their ratios, beside the counted forward rows per step and, optionally, a raw ViZDoom env step.
``--train-steps N`` adds training throughput: env steps per second of each method's whole PPO loop
(the shared trainer's ``collect`` + ``update`` on ``n_envs`` ViZDoom basic envs, the chapter's PPO
numbers but ``N`` steps per rollout), as a share of raw ViZDoom stepping (one env, random actions),
in interleaved rounds too.
Provenance (command, commit, packages, machine, load, date) goes with the numbers to ``--out``.

    python bench/bench_routing.py [--steps 200] [--rounds 7] [--k 6] [--horizon 10] [--train-steps 256] [--out FILE]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import torch

from synth.ppo.pools import student_graph
from synth.nets.policy import PolicyNet, RouterNet
from synth.graph import Executor
from synth.pipeline.store import package_versions, system_info
from synth.ppo.pools import MixturePolicy, param_count
from synth.ppo.pools import counter_for

OBS_SHAPE, N_ACTIONS = (4, 84, 84), 8


def hard_step_time(router, units, horizon: int, obs: np.ndarray, steps: int) -> float:
    """Seconds per step of hard routing through the executor (a session's act/observe, no env)."""
    session = Executor(student_graph(router, units, horizon, greedy=False, seed=0), record_buffers=False).start(obs)
    t0 = time.perf_counter()
    for _ in range(steps):
        session.act(obs)
        session.observe(0.0, obs, False, False)
    return (time.perf_counter() - t0) / steps


@torch.no_grad()
def mixture_step_time(net: MixturePolicy, obs: np.ndarray, steps: int, rng: np.random.Generator) -> float:
    """Seconds per step of a per-step mixture: forward, then sample from pi_mix."""
    t0 = time.perf_counter()
    for _ in range(steps):
        probs = net.logits_and_value(torch.as_tensor(obs)[None])[0][0].exp().numpy().astype(np.float64)
        rng.choice(len(probs), p=probs / probs.sum())
    return (time.perf_counter() - t0) / steps


def env_step_time(steps: int) -> float | None:
    """Seconds per step of a raw ViZDoom basic env with random actions (None without the extra)."""
    try:
        import gymnasium as gym

        import synth.envs  # noqa: F401
        env = gym.make("synth/VizdoomBasic-v0")
    except Exception:  # noqa: BLE001  (the optional extra is missing: report without the env)
        return None
    env.reset(seed=0)
    t0 = time.perf_counter()
    for _ in range(steps):
        _, _, terminated, truncated, _ = env.step(int(env.action_space.sample()))
        if terminated or truncated:
            env.reset()
    dt = (time.perf_counter() - t0) / steps
    env.close()
    return dt


def make_trainers(router, units, horizon: int, top_k: int, steps: int) -> dict:
    """One shared trainer (GraphPPO) per method on ViZDoom basic, ``steps`` env steps per rollout (4 envs)."""
    from synth.ppo.trainer import GraphPPO
    from synth.routing.config import RouteConfig
    from synth.routing.core import usage_penalty
    from synth.envs.makers import make_task_env

    env_fn = lambda i: make_task_env("synth/VizdoomBasic-v0", None, 0.01)  # noqa: E731
    out = {}
    for method in ("hard", "soft", "topk"):
        cfg = RouteConfig(method=method, env_id="synth/VizdoomBasic-v0", architecture="nature", n_envs=4,
                          n_steps=steps // 4, horizon=horizon, top_k=top_k)
        penalty = lambda probs, choices: usage_penalty(probs.mean(0))  # noqa: E731
        if method == "hard":
            out[method] = GraphPPO(router, units, env_fn, cfg.trainer_config(), horizon, router_loss=penalty)
        else:
            mix = MixturePolicy(router, units, top_k if method == "topk" else None)
            out[method] = GraphPPO(None, [mix], env_fn, cfg.trainer_config(), horizon)
    return out


def train_step_time(trainer, steps: int) -> float:
    """Seconds per env step of one rollout and its PPO update."""
    t0 = time.perf_counter()
    trainer.update(trainer.collect())
    return (time.perf_counter() - t0) / steps


def counted_rows(router, units, horizon: int, top_k: int, obs: np.ndarray, steps: int) -> dict[str, dict]:
    """Forward rows per step of each method, counted by module hooks over ``steps`` steps."""
    out = {}
    with counter_for(router, units) as fc:
        hard_step_time(router, units, horizon, obs, steps)
    out["hard"] = fc.per_step(steps)
    for name, k in (("soft", None), ("topk", top_k)):
        with counter_for(router, units) as fc:
            mixture_step_time(MixturePolicy(router, units, k), obs, steps, np.random.default_rng(0))
        out[name] = fc.per_step(steps)
    return out


def _commit() -> str:
    try:
        return subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--steps", type=int, default=200, help="steps per method per round (a multiple of H)")
    parser.add_argument("--rounds", type=int, default=7, help="interleaved rounds")
    parser.add_argument("--k", type=int, default=6)
    parser.add_argument("--horizon", type=int, default=10)
    parser.add_argument("--top-k", type=int, default=2)
    parser.add_argument("--train-steps", type=int, default=0,
                        help="env steps per training rollout for the training-throughput rounds (0: skip them)")
    parser.add_argument("--out", type=Path, default=None, help="write numbers and provenance as JSON here")
    args = parser.parse_args()
    torch.set_num_threads(1)
    torch.manual_seed(0)
    router = RouterNet("nature", OBS_SHAPE, args.k).eval()
    units = [PolicyNet("nature", OBS_SHAPE, N_ACTIONS).eval() for _ in range(args.k)]
    obs = np.random.default_rng(0).random(OBS_SHAPE, dtype=np.float32)
    soft, topk = MixturePolicy(router, units), MixturePolicy(router, units, args.top_k)
    rng = np.random.default_rng(0)
    hard_step_time(router, units, args.horizon, obs, args.horizon)  # warm-up
    rounds = []
    for _ in range(args.rounds):  # interleaved, so a change of load hits every method alike
        rounds.append({"hard": hard_step_time(router, units, args.horizon, obs, args.steps),
                       "soft": mixture_step_time(soft, obs, args.steps, rng),
                       "topk": mixture_step_time(topk, obs, args.steps, rng),
                       "env": env_step_time(args.steps) or float("nan")})
    med = {m: float(np.median([r[m] for r in rounds])) for m in ("hard", "soft", "topk", "env")}
    train = None
    if args.train_steps:
        trainers = make_trainers(router, units, args.horizon, args.top_k, args.train_steps)
        train_rounds = []
        for _ in range(args.rounds):
            train_rounds.append({m: train_step_time(t, args.train_steps) for m, t in trainers.items()}
                                | {"env": env_step_time(args.train_steps) or float("nan")})
        for t in trainers.values():
            t.close()
        tmed = {m: float(np.median([r[m] for r in train_rounds])) for m in ("hard", "soft", "topk", "env")}
        train = {"median_s_per_step": tmed, "rounds": train_rounds,
                 "steps_per_s": {m: 1 / v for m, v in tmed.items()},
                 "share_of_env_rate": {m: float(np.median([r["env"] / r[m] for r in train_rounds]))
                                       for m in ("hard", "soft", "topk")}}
    ratio = {"soft_over_hard": float(np.median([r["soft"] / r["hard"] for r in rounds])),
             "topk_over_hard": float(np.median([r["topk"] / r["hard"] for r in rounds])),
             "soft_over_topk": float(np.median([r["soft"] / r["topk"] for r in rounds]))}
    rows = counted_rows(router, units, args.horizon, args.top_k, obs, args.steps)
    print(f"K={args.k}, H={args.horizon}, top-{args.top_k}, the chapter's CNN on {OBS_SHAPE} frames, batch 1, "
          f"{args.steps} steps per method per round, median of {args.rounds} interleaved rounds, torch threads 1")
    for m, label in (("hard", "hard routing"), ("topk", f"soft top-{args.top_k}"), ("soft", "soft MoE")):
        print(f"{label:<14} {1e3 * med[m]:8.3f} ms/step   expert rows/step {rows[m]['expert']:.2f}   "
              f"router rows/step {rows[m]['router']:.3f}")
    print(f"soft MoE / hard  {ratio['soft_over_hard']:.2f}x   top-{args.top_k} / hard  {ratio['topk_over_hard']:.2f}x   "
          f"soft MoE / top-{args.top_k}  {ratio['soft_over_topk']:.2f}x")
    if np.isfinite(med["env"]):
        print(f"raw ViZDoom basic env step {1e3 * med['env']:.3f} ms: inference per env step hard "
              f"{med['hard'] / med['env']:.2f}x, soft {med['soft'] / med['env']:.2f}x of it")
    if train:
        print(f"training ({args.train_steps} steps per rollout + PPO update, median of {args.rounds} rounds): "
              + ", ".join(f"{m} {train['steps_per_s'][m]:.1f} steps/s ({100 * train['share_of_env_rate'][m]:.2f}% of "
                          f"raw env stepping)" for m in ("hard", "topk", "soft"))
              + f"; raw env {train['steps_per_s']['env']:.0f} steps/s")
    import os

    result = {"median_s_per_step": med, "training": train, "load_avg": list(os.getloadavg()), "ratios": ratio, "rows_per_step": rows,
              "params": param_count([router, *units]), "rounds": rounds, "args": vars(args) | {"out": str(args.out)},
              "command": " ".join(sys.argv), "commit": _commit(), "packages": package_versions(),
              "system": system_info(), "date": time.strftime("%Y-%m-%dT%H:%M:%S%z")}
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(result, indent=2))
        print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
