"""Saliency throughput: one batched captum call per 4096 frames vs a per-frame loop, in one run.

Frames are real KeyCorridorS3R3 observations (random-action episodes); the policy is the
paper's CNN teacher (untrained weights: speed does not depend on them). Usage::

    python bench/bench_saliency.py [--frames 80000] [--loop-frames 2000] [--out reports/teacher/bench_saliency.txt]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env

from synth.saliency.core import saliency_maps
from synth.envs.minigrid import make_teacher_env
from synth.nets.sb3 import action_probs
from synth.teacher.core import policy_kwargs

from _provenance import tee_output  # bench/_provenance.py, beside this script


def frames(n: int) -> np.ndarray:
    env = make_teacher_env("KeyCorridorS3R3", 200)
    rng = np.random.default_rng(0)
    obs, _ = env.reset(seed=0)
    out = []
    while len(out) < n:
        out.append(obs)
        obs, _, term, trunc, _ = env.step(int(rng.integers(0, 7)))
        if term or trunc:
            obs, _ = env.reset(seed=len(out))
    return np.stack(out)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--frames", type=int, default=80_000)
    parser.add_argument("--loop-frames", type=int, default=2_000, help="frames timed one by one")
    parser.add_argument("--batch-size", type=int, default=4096)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--out", help="also write the output to this file, with its provenance "
                        "(command, commit, packages, machine, date) in OUT.provenance.json beside it")
    args = parser.parse_args()
    with tee_output(args.out):
        torch.set_num_threads(args.threads)
        env = make_vec_env(make_teacher_env, 1, env_kwargs={"env_id": "KeyCorridorS3R3", "t_max": 200})
        policy = PPO("MlpPolicy", env, policy_kwargs=policy_kwargs("cnn"), device="cpu", seed=0).policy
        policy.set_training_mode(False)
        forward = lambda x: action_probs(policy, x)  # noqa: E731
        obs = frames(args.frames)
        targets = np.random.default_rng(1).integers(0, 7, size=len(obs))
        saliency_maps(forward, obs[:256], targets[:256])  # warm-up
        t0 = time.perf_counter()
        saliency_maps(forward, obs, targets, batch_size=args.batch_size)
        batched = len(obs) / (time.perf_counter() - t0)
        n = args.loop_frames
        t0 = time.perf_counter()
        for i in range(n):
            saliency_maps(forward, obs[i:i + 1], targets[i:i + 1])
        looped = n / (time.perf_counter() - t0)
        print(f"saliency, paper CNN, torch threads {args.threads}")
        print(f"batched ({args.batch_size}/call, {len(obs)} frames): {batched:9.0f} frames/s "
              f"({len(obs) / batched:.2f} s)")
        print(f"per-frame loop ({n} frames):         {looped:9.0f} frames/s")
        print(f"ratio batched / per-frame: {batched / looped:.1f}x")


if __name__ == "__main__":
    main()
