"""Route 2's training throughput on MiniGrid beside the fine-tuner's, measured side by side in one run.

Every trainer is the shared graph trainer (GraphPPO) on KeyCorridorS3R3 over K fresh MiniGrid CNN
units and a router, ``n_envs`` envs stepped in this process, torch threads 1; each measurement is
whole updates (collect + PPO update) of ``--steps`` env steps. Rows:

* the fine-tuner: the `finetune` stage's PPO settings (FinetuneConfig: 8 x 128 steps, minibatch 256),
  no imitation term;
* route 2 with the `route` stage's settings (RouteConfig, the chapter's: 8 x 256 steps, minibatch 32,
  usage-threshold penalty), built by the stage's own ``_agent``: ``hard`` on the fast path (the
  default: numpy collection, every unit's minibatch in one grouped call), ``hard`` updating one unit at
  a time (``unit_update: loop``), ``hard`` watched by the stage's old forward-counter hooks and updating
  one unit at a time (every forward in torch: the path before issue #27), ``soft`` (the K units as one stacked call), ``soft`` one call per unit (the path
  before), ``topk``;
* ``hard`` with the fine-tuner's minibatch (256), to tell the method's cost from the chapter's smaller
  minibatches.

The rounds interleave the rows, so a change of load hits all of them; the medians and the ratios
(taken per round) are printed with the CPU, the cores and the load. ``--beside N`` adds N CPU-bound
processes (load 1 + N).

    python bench/bench_route.py [--rounds 3] [--steps 4096] [--k 6] [--beside 0] [--out FILE]
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np
import torch

from synth.finetune.config import FinetuneConfig
from synth.nets.policy import PolicyNet, RouterNet
from synth.ppo.pools import RoutedPolicy, counter_for
from synth.ppo.trainer import GraphPPO
from synth.routing.config import RouteConfig
from synth.routing.stage import _agent
from synth.envs.minigrid import make_teacher_env

from _load import beside, machine  # bench/_load.py, beside this script
from _provenance import tee_output

ENV, SHAPE, N_ACTIONS = "MiniGrid-KeyCorridorS3R3-v0", (7, 7, 3), 7


def pool(k: int) -> tuple[RouterNet, list[PolicyNet]]:
    torch.manual_seed(0)
    return RouterNet("cnn", SHAPE, k), [PolicyNet("cnn", SHAPE, N_ACTIONS) for _ in range(k)]


def route_trainer(method: str, k: int, batched: bool = True, **overrides) -> GraphPPO:
    """The `route` stage's trainer (its ``_agent``), at its config's defaults but ``overrides``."""
    cfg = RouteConfig(method=method, env_id=ENV, k=k, t_max=200, eval_episodes=0, **overrides)
    router, units = pool(k)
    meta = {"env_id": ENV, "t_max": cfg.t_max}
    agent = _agent(cfg, RoutedPolicy(router, units, method, cfg.horizon, cfg.top_k if method == "topk" else None,
                                     meta), meta)
    trainer = agent.trainer
    if method == "soft" and not batched:
        trainer.specialists[0].batched = False
    return trainer


def finetune_trainer(k: int, n_envs: int) -> GraphPPO:
    cfg = FinetuneConfig(n_envs=n_envs, imitation_coef=0.0, env_workers=0)
    router, units = pool(k)
    return GraphPPO(router, units, lambda i: make_teacher_env(ENV, 200), cfg.ppo_config(), horizon=10)


def rate(trainer: GraphPPO, steps: int) -> float:
    """Env steps/s of whole updates (collect + update) over at least ``steps`` steps."""
    per = trainer.cfg.n_envs * trainer.cfg.n_steps
    updates = max(1, -(-steps // per))
    t0 = time.perf_counter()
    for _ in range(updates):
        trainer.update(trainer.collect())
    return updates * per / (time.perf_counter() - t0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--steps", type=int, default=4096, help="env steps of each measurement (whole updates)")
    parser.add_argument("--rounds", type=int, default=3, help="rounds of interleaved measurements")
    parser.add_argument("--k", type=int, default=6)
    parser.add_argument("--n-envs", type=int, default=8)
    parser.add_argument("--beside", type=int, default=0, help="CPU-bound processes beside the bench (load 1 + N)")
    parser.add_argument("--out", help="also write the output to this file, with its provenance beside it")
    args = parser.parse_args()
    with tee_output(args.out), beside(args.beside):
        torch.set_num_threads(1)
        print(machine(args.beside))
        envs = {"n_envs": args.n_envs}
        rows = {"fine-tuner (FinetuneConfig, minibatch 256)": finetune_trainer(args.k, args.n_envs),
                "route hard (fast path, the default)": route_trainer("hard", args.k, **envs),
                "route hard, one unit at a time (unit_update loop)": route_trainer("hard", args.k, unit_update="loop",
                                                                                   **envs),
                "route hard, hooked (torch path: before)": route_trainer("hard", args.k, unit_update="loop", **envs),
                "route hard, minibatch 256": route_trainer("hard", args.k, batch_size=256, **envs),
                "route soft (stacked units, the default)": route_trainer("soft", args.k, **envs),
                "route soft, one call per unit (before)": route_trainer("soft", args.k, batched=False, **envs),
                "route topk (k=2)": route_trainer("topk", args.k, **envs)}
        hooked = rows["route hard, hooked (torch path: before)"]
        with counter_for(hooked.router, hooked.specialists):  # its hooks keep that row on torch's forwards
            rounds = []
            start_load = os.getloadavg()[0]
            for _ in range(args.rounds):
                rounds.append({name: rate(tr, args.steps) for name, tr in rows.items()})
        names = list(rows)
        med = {n: float(np.median([r[n] for r in rounds])) for n in names}
        ft, hard = names[0], names[1]
        print(f"{ENV}, K={args.k}, {args.n_envs} envs in-process, H=10, {args.steps} steps per measurement "
              f"(whole updates), median of {args.rounds} interleaved rounds, torch threads 1, load average (1 min) "
              f"{start_load:.2f} at the start, {os.getloadavg()[0]:.2f} at the end")
        for n in names:
            over_ft = np.median([r[n] / r[ft] for r in rounds])
            over_hard = np.median([r[hard] / r[n] for r in rounds])
            print(f"{n:<46} {med[n]:8.0f} steps/s   {over_ft:5.2f}x the fine-tuner's   "
                  f"cost per step {over_hard:5.2f}x hard routing's")
        forwards = rows[hard].forwards
        print(f"hard routing's counted rows per step: units {forwards['unit'] / forwards['steps']:.2f}, "
              f"router {forwards['router'] / forwards['steps']:.3f}")
        for tr in rows.values():
            tr.close()


if __name__ == "__main__":
    main()
