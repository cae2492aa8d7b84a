"""Fine-tuning throughput, measured side by side in one run.

Prints env steps/s for (1) the raw vectorised KeyCorridorS3R3 envs with random actions,
(2) the same envs driven through the policy-graph executor with random units (the cost of
call-and-return bookkeeping), and (3) GraphPPO (collection + update) on a K=5 graph, with the
envs stepped in this process (``env_workers=0``) and in a forked stepper process that overlaps
with the nets' forwards (``env_workers=1``; 0 is the default), and the ratios of (2) and (3) to (1).

    python bench/bench_finetune.py [--steps 4096] [--k 5] [--out FILE]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from synth.distill.nets import PolicyNet, RouterNet
from synth.graph import Executor, two_level_graph
from synth.finetune.config import FinetuneConfig
from synth.finetune.trainer import GraphPPO
from synth.envs.minigrid import make_teacher_env

from _provenance import tee_output  # bench/_provenance.py, beside this script

ENV = "MiniGrid-KeyCorridorS3R3-v0"


def raw_rate(n_envs: int, steps: int) -> float:
    envs = [make_teacher_env(ENV, 200) for _ in range(n_envs)]
    for i, e in enumerate(envs):
        e.reset(seed=i)
    rng = np.random.default_rng(0)
    t0 = time.perf_counter()
    for _ in range(steps // n_envs):
        for e in envs:
            _, _, term, trunc, _ = e.step(int(rng.integers(7)))
            if term or trunc:
                e.reset()
    return steps / (time.perf_counter() - t0)


def executor_rate(n_envs: int, steps: int, k: int) -> float:
    rng = np.random.default_rng(0)
    units = [lambda o, c: int(rng.integers(7)) for _ in range(k)]
    graph = two_level_graph(lambda o, c: rng.normal(size=k), units, horizon=10)
    ex = Executor(graph, record_buffers=True)
    envs = [make_teacher_env(ENV, 200) for _ in range(n_envs)]
    obs = [e.reset(seed=i)[0] for i, e in enumerate(envs)]
    sessions = [ex.start(o) for o in obs]
    t0 = time.perf_counter()
    for _ in range(steps // n_envs):
        for i, e in enumerate(envs):
            a = sessions[i].act(obs[i])
            obs[i], r, term, trunc, _ = e.step(a)
            sessions[i].observe(r, obs[i], term, trunc)
            if term or trunc:
                obs[i] = e.reset()[0]
                sessions[i] = ex.start(obs[i])
    return steps / (time.perf_counter() - t0)


def make_trainer(n_envs: int, k: int, steps: int, env_workers: int = 1) -> GraphPPO:
    cfg = FinetuneConfig(total_timesteps=steps, n_envs=n_envs, n_steps=128, imitation_coef=0.0, env_workers=env_workers)
    specs = [PolicyNet("cnn", (7, 7, 3), 7) for _ in range(k)]
    return GraphPPO(RouterNet("cnn", (7, 7, 3), k), specs, lambda i: make_teacher_env(ENV, 200), cfg, horizon=10)


def ppo_rate(trainer: GraphPPO, steps: int) -> tuple[float, float]:
    """(collect + update, collect only) steps/s over ``steps`` steps of an existing trainer."""
    collect = update = 0.0
    per = trainer.cfg.n_envs * trainer.cfg.n_steps
    for _ in range(max(1, steps // per)):
        t0 = time.perf_counter()
        buf = trainer.collect()
        t1 = time.perf_counter()
        trainer.update(buf)
        collect += t1 - t0
        update += time.perf_counter() - t1
    done = max(1, steps // per) * per
    return done / (collect + update), done / collect


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--steps", type=int, default=8192, help="steps of each measurement")
    parser.add_argument("--rounds", type=int, default=3, help="rounds of interleaved measurements")
    parser.add_argument("--n-envs", type=int, default=8)
    parser.add_argument("--k", type=int, default=5)
    parser.add_argument("--out", help="also write the output to this file, with its provenance "
                        "(command, commit, packages, machine, date) in OUT.provenance.json beside it")
    args = parser.parse_args()
    with tee_output(args.out):
        torch.set_num_threads(1)
        local = make_trainer(args.n_envs, args.k, args.steps, env_workers=0)
        trainer = make_trainer(args.n_envs, args.k, args.steps, env_workers=1)
        rows = []
        # the measurements alternate, round after round, so a change of machine load hits all of them
        for _ in range(args.rounds):
            raw = raw_rate(args.n_envs, args.steps)
            ex = executor_rate(args.n_envs, args.steps, args.k)
            ppo0, collect0 = ppo_rate(local, args.steps)
            ppo, collect = ppo_rate(trainer, args.steps)
            rows.append((raw, ex, collect0, ppo0, collect, ppo))
        med = np.median(np.array(rows), axis=0)
        ratios = np.median(np.array([[v / r[0] for v in r[1:]] for r in rows]), axis=0)
        forwards = trainer.forwards
        trainer.close()
        local.close()
        print(f"{ENV}, {args.n_envs} envs, K={args.k}, H=10, {args.steps} steps per measurement, "
              f"median of {args.rounds} interleaved rounds, torch threads 1")
        print(f"raw env, random actions                      {med[0]:8.0f} steps/s   1.00")
        names = ["executor, random units", "GraphPPO collection only, env_workers=0", "GraphPPO collect + update, env_workers=0",
                 "GraphPPO collection only, env_workers=1", "GraphPPO collect + update, env_workers=1"]
        for name, rate, ratio in zip(names, med[1:], ratios):
            print(f"{name:<44} {rate:8.0f} steps/s   {ratio:.2f} of raw")
        print(f"forward rows per env step in collection: units {forwards['unit'] / forwards['steps']:.2f}, "
              f"router {forwards['router'] / forwards['steps']:.3f}")


if __name__ == "__main__":
    main()
