"""Teacher training throughput vs the raw env stepping rate, side by side in one run.

Measures, on the same vectorised KeyCorridorS3R3 envs (T_max 200):

* raw: the vector env stepped with random actions (what the env alone costs);
* PPO variants: SB3 PPO with the paper's CNN, env steps/s over a whole number of updates
  (rollout collection + optimisation), for SB3's defaults and for the teacher's defaults.

Ratios are PPO steps/s over raw steps/s of the same vector env kind. Usage::

    python bench/bench_teacher.py [--steps 49152] [--n-envs 8]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

from synth.teacher.core import make_teacher_env, policy_kwargs

ENV = "MiniGrid-KeyCorridorS3R3-v0"
VARIANTS = {
    "sb3-defaults (10 ep, batch 64, ent 0)": dict(n_epochs=10, batch_size=64, ent_coef=0.0),
    "teacher default (4 ep, batch 256, ent 0.01)": dict(n_epochs=4, batch_size=256, ent_coef=0.01),
    "teacher, batch 1024": dict(n_epochs=4, batch_size=1024, ent_coef=0.01),
}


def vec(kind: str, n_envs: int):
    cls = SubprocVecEnv if kind == "subproc" else DummyVecEnv
    return make_vec_env(make_teacher_env, n_envs=n_envs, seed=0, vec_env_cls=cls,
                        env_kwargs={"env_id": ENV, "t_max": 200})


def raw_rate(kind: str, n_envs: int, steps: int) -> float:
    env = vec(kind, n_envs)
    env.reset()
    rng = np.random.default_rng(0)
    t0 = time.perf_counter()
    for _ in range(steps // n_envs):
        env.step(rng.integers(0, 7, size=n_envs))
    rate = (steps // n_envs) * n_envs / (time.perf_counter() - t0)
    env.close()
    return rate


def ppo_rate(kind: str, n_envs: int, steps: int, **kwargs) -> float:
    env = vec(kind, n_envs)
    model = PPO("MlpPolicy", env, n_steps=2048, policy_kwargs=policy_kwargs("cnn"), seed=0, device="cpu",
                verbose=0, **kwargs)
    t0 = time.perf_counter()
    model.learn(steps)
    rate = model.num_timesteps / (time.perf_counter() - t0)
    env.close()
    return rate


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--steps", type=int, default=3 * 2048 * 8, help="PPO env steps per variant")
    parser.add_argument("--n-envs", type=int, default=8)
    parser.add_argument("--threads", type=int, default=1, help="torch intra-op threads")
    parser.add_argument("--subproc", action="store_true", help="also measure SubprocVecEnv")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    kinds = ["dummy", "subproc"] if args.subproc else ["dummy"]
    print(f"{ENV}, {args.n_envs} envs, torch threads {args.threads}, {args.steps} PPO steps per variant")
    for kind in kinds:
        raw = raw_rate(kind, args.n_envs, 40_000)
        print(f"[{kind}] raw env, random actions: {raw:8.0f} steps/s")
        for name, kwargs in VARIANTS.items():
            rate = ppo_rate(kind, args.n_envs, args.steps, **kwargs)
            print(f"[{kind}] PPO {name:<44}: {rate:8.0f} steps/s  ratio {rate / raw:.2f} of raw")
        raw_after = raw_rate(kind, args.n_envs, 40_000)
        print(f"[{kind}] raw env again (load drift check): {raw_after:8.0f} steps/s")


if __name__ == "__main__":
    main()
