"""Fine-tuning throughput, measured side by side in one run.

Prints env steps/s for (1) the raw vectorised KeyCorridorS3R3 envs with random actions,
(2) the same envs driven through the policy-graph executor with random units (the cost of
call-and-return bookkeeping), and (3) GraphPPO (collection + update) on a K=5 graph, with its
fast paths (the default: collection's forwards in numpy, update minibatches laid out channels-first)
and without (``fast_paths=False``: torch forwards per unit, plain minibatches, the path before), the
envs stepped in this process (``env_workers=0``, the stage's default) or in a forked stepper process that
overlaps with the nets' forwards on a second core (``env_workers=1``; ``auto`` forwards the same two env
groups as 1 and steps them in a forked process where a second core is free when it starts, else in
this process: the header names which; ``--beside N`` adds N CPU-bound processes), and the ratios of (2)
and (3) to (1). Every GraphPPO measurement is paired with a raw chunk measured just
before it (its ratio is to that chunk), so a change of machine load hits both.

    python bench/bench_finetune.py [--rounds 5] [--steps 4096] [--k 5] [--out FILE]
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np
import torch

from synth.nets.policy import PolicyNet, RouterNet
from synth.graph import Executor, two_level_graph
from synth.finetune.config import FinetuneConfig
from synth.ppo.trainer import GraphPPO
from synth.envs.minigrid import make_teacher_env
from synth.pipeline import cores

from _load import beside, machine  # bench/_load.py, beside this script
from _provenance import tee_output

ENV = "MiniGrid-KeyCorridorS3R3-v0"


def raw_rate(n_envs: int, steps: int, cpu: list | None = None) -> float:
    """Env steps/s (wall clock); ``cpu``, if given, gets the steps per CPU second of this process."""
    envs = [make_teacher_env(ENV, 200) for _ in range(n_envs)]
    for i, e in enumerate(envs):
        e.reset(seed=i)
    rng = np.random.default_rng(0)
    t0, c0 = time.perf_counter(), time.process_time()
    for _ in range(steps // n_envs):
        for e in envs:
            _, _, term, trunc, _ = e.step(int(rng.integers(7)))
            if term or trunc:
                e.reset()
    if cpu is not None:
        cpu.append(steps / (time.process_time() - c0))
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


def make_trainer(n_envs: int, k: int, steps: int, env_workers: int | str = 1, fast_paths: bool = True) -> GraphPPO:
    cfg = FinetuneConfig(total_timesteps=steps, n_envs=n_envs, n_steps=128, imitation_coef=0.0, env_workers=env_workers)
    torch.manual_seed(0)
    specs = [PolicyNet("cnn", (7, 7, 3), 7) for _ in range(k)]
    return GraphPPO(RouterNet("cnn", (7, 7, 3), k), specs, lambda i: make_teacher_env(ENV, 200), cfg, horizon=10,
                    fast_paths=fast_paths)


def ppo_rate(trainer: GraphPPO, steps: int, cpu: list | None = None) -> tuple[float, float]:
    """(collect + update, collect only) steps/s over ``steps`` steps of an existing trainer; ``cpu``, if
    given, gets the collect + update steps per CPU second of this process (a stepper child's not counted)."""
    collect = update = 0.0
    per = trainer.cfg.n_envs * trainer.cfg.n_steps
    c0 = time.process_time()
    for _ in range(max(1, steps // per)):
        t0 = time.perf_counter()
        buf = trainer.collect()
        t1 = time.perf_counter()
        trainer.update(buf)
        collect += t1 - t0
        update += time.perf_counter() - t1
    done = max(1, steps // per) * per
    if cpu is not None:
        cpu.append(done / (time.process_time() - c0))
    return done / (collect + update), done / collect


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--steps", type=int, default=8192, help="steps of each measurement")
    parser.add_argument("--rounds", type=int, default=3, help="rounds of interleaved measurements")
    parser.add_argument("--n-envs", type=int, default=8)
    parser.add_argument("--k", type=int, default=5)
    parser.add_argument("--fast-only", action="store_true", help="leave out the reference path's rows")
    parser.add_argument("--beside", type=int, default=0, help="CPU-bound processes beside the bench (load 1 + N)")
    parser.add_argument("--out", help="also write the output to this file, with its provenance "
                        "(command, commit, packages, machine, date) in OUT.provenance.json beside it")
    args = parser.parse_args()
    with tee_output(args.out), beside(args.beside):
        torch.set_num_threads(1)
        auto = FinetuneConfig(env_workers="auto").workers()  # as a stage starting now resolves auto
        print(f"{machine(args.beside)}; env_workers auto resolves to {auto} "
              f"({cores.SHARE_ENV}={os.environ.get(cores.SHARE_ENV, 'unset')})")
        variants = {  # name -> (env_workers, fast_paths)
            f"fast paths, env_workers=auto (two env groups, stepper {auto})": ("auto", True),
            "fast paths, env_workers=0 (the default)": (0, True), "reference path, env_workers=0": (0, False),
            "fast paths, env_workers=1": (1, True), "reference path, env_workers=1": (1, False)}
        if args.fast_only:
            variants = {name: v for name, v in variants.items() if v[1]}
        trainers = {name: make_trainer(args.n_envs, args.k, args.steps, w, f) for name, (w, f) in variants.items()}
        rows, ratios, cpu_ratios = [], [], []
        load = os.getloadavg()[0]
        # the measurements alternate, round after round, so a change of machine load hits all of them
        for _ in range(args.rounds):
            raw = raw_rate(args.n_envs, args.steps)
            ex = executor_rate(args.n_envs, args.steps, args.k)
            row, ratio, cpu_ratio = [raw, ex], [ex / raw], []
            for name, trainer in trainers.items():
                cpu: list[float] = []
                pair_raw = raw_rate(args.n_envs, args.steps, cpu)
                ppo, collect = ppo_rate(trainer, args.steps, cpu)
                row += [pair_raw, collect, ppo]
                ratio += [collect / pair_raw, ppo / pair_raw]
                if variants[name][0] == 0:
                    cpu_ratio.append(cpu[1] / cpu[0])
            rows.append(row)
            ratios.append(ratio)
            cpu_ratios.append(cpu_ratio)
        med, rat = np.median(np.array(rows), axis=0), np.median(np.array(ratios), axis=0)
        cpu_rat = np.median(np.array(cpu_ratios), axis=0)
        print(f"{ENV}, {args.n_envs} envs, K={args.k}, H=10, {args.steps} steps per measurement, "
              f"median of {args.rounds} interleaved rounds, torch threads 1, "
              f"load average (1 min) {load:.2f} at the start, {os.getloadavg()[0]:.2f} at the end")
        print(f"env_workers=auto resolved to {auto} at the start ({machine(args.beside)})")
        print(f"{'raw env, random actions':<56} {med[0]:8.0f} steps/s   1.00")
        print(f"{'executor, random units':<56} {med[1]:8.0f} steps/s   {rat[0]:.2f} of raw")
        for j, name in enumerate(trainers):
            print(f"GraphPPO {name} (paired raw {med[2 + 3 * j]:.0f} steps/s)")
            print(f"{'  collection only':<56} {med[3 + 3 * j]:8.0f} steps/s   {rat[1 + 2 * j]:.2f} of raw")
            print(f"{'  collect + update':<56} {med[4 + 3 * j]:8.0f} steps/s   {rat[2 + 2 * j]:.2f} of raw")
        in_process = [name for name in trainers if variants[name][0] == 0]
        print("collect + update over raw in CPU time of this process (in-process stepping only; less "
              "sensitive to other load): " + ", ".join(f"{name.split(',')[0]} {r:.2f}" for name, r in zip(in_process, cpu_rat)))
        forwards = trainers["fast paths, env_workers=0 (the default)"].forwards
        print(f"forward rows per env step in collection: units {forwards['unit'] / forwards['steps']:.2f}, "
              f"router {forwards['router'] / forwards['steps']:.3f}")
        for trainer in trainers.values():
            trainer.close()


if __name__ == "__main__":
    main()
