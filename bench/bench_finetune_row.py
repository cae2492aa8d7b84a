"""Wall time of one whole fine-tuning row: 1M steps of PPO on KeyCorridorS3R3, as the `finetune` stage trains.

A K=5 graph (fresh MiniGrid CNN units and router, horizon 10) fine-tuned with the stage's defaults
(FinetuneConfig: 8 envs x 128 steps, minibatch 256, 4 epochs, Switch balance 0.1) and its imitation
term against the committed zoo teacher (``zoo/keycorridor-s3r3-seed0/teacher.zip``), through
:class:`synth.PPO` with ``env_workers`` as given. Run it under ``taskset -c 0`` for one core; the
header prints the cores this process may use, the CPU and the load.

    python bench/bench_finetune_row.py [--steps 1000000] [--env-workers 0] [--torch-threads 1] [--out FILE]
    python bench/profiled.py avx2 bench/bench_finetune_row.py ...   # under the stages' numerics profile
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import torch

from synth import PPO
from synth.finetune.config import FinetuneConfig
from synth.nets.policy import PolicyNet, RouterNet

from _load import machine  # bench/_load.py, beside this script
from _provenance import tee_output

ENV = "MiniGrid-KeyCorridorS3R3-v0"
TEACHER = Path(__file__).resolve().parents[1] / "zoo" / "keycorridor-s3r3-seed0" / "teacher.zip"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--steps", type=int, default=1_000_000)
    parser.add_argument("--k", type=int, default=5)
    parser.add_argument("--env-workers", default="0", help="0, 1 or auto")
    parser.add_argument("--torch-threads", type=int, default=1, help="torch threads (the stage's torch_threads)")
    parser.add_argument("--out", help="also write the output to this file, with its provenance beside it")
    args = parser.parse_args()
    workers = args.env_workers if args.env_workers == "auto" else int(args.env_workers)
    with tee_output(args.out):
        torch.set_num_threads(args.torch_threads)
        from stable_baselines3 import PPO as SB3PPO

        teacher = SB3PPO.load(TEACHER, device="cpu")
        torch.manual_seed(0)
        units = [PolicyNet("cnn", (7, 7, 3), 7) for _ in range(args.k)]
        cfg = FinetuneConfig(total_timesteps=args.steps, env_workers=workers,
                             torch_threads=args.torch_threads).ppo_config()
        agent = PPO((RouterNet("cnn", (7, 7, 3), args.k), units), ENV, teacher=teacher, config=cfg, t_max=200)
        print(f"{machine(0)}; this process may use cores {sorted(os.sched_getaffinity(0))}; "
              f"env_workers={args.env_workers} resolves to {agent.trainer.env_workers}")
        t0, c0 = time.perf_counter(), time.process_time()
        agent.learn(args.steps)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        done = agent.num_timesteps
        agent.close()
        print(f"{ENV}, K={args.k}, {done} steps of fine-tuning (FinetuneConfig, imitation on, torch threads "
              f"{args.torch_threads}): "
              f"{wall:.1f} s wall ({done / wall:.0f} steps/s), {cpu:.1f} s CPU of this process; "
              f"load average {os.getloadavg()[0]:.2f} at the end")


if __name__ == "__main__":
    main()
