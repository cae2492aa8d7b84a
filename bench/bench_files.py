"""FilesEnv benchmarks: speed, reference agents per task and level, a short PPO curve.

    python bench/bench_files.py speed  [--steps 200]
    python bench/bench_files.py agents [--episodes 3] [--tasks open select ...]
    python bench/bench_files.py ppo    [--timesteps 1536] [--max-steps 10]

``speed`` prints steps/s of one instance (random actions, with the per-step split: action,
settle, view, tree, observe) and the total steps/s of 1 and 4 instances side by side in an
``AsyncVectorEnv``. ``agents`` measures the random and the scripted agent's success on every
registered task and level. ``ppo`` trains SB3 PPO (CnnPolicy, zoomed 96x96) on the easiest
task (select, level 0) and plots its success against the random agent's on the same
configuration. Every command writes CSV (and PNG) under ``--out`` and a provenance record
(command, commit, package versions, machine, date) beside it.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import platform
import subprocess
import sys
import time
from datetime import datetime, timezone
from importlib import metadata
from pathlib import Path

import gymnasium as gym
import numpy as np

import synth.envs  # noqa: F401  (registers the ids)
from synth.envs import FILES_LEVELS

OUT = Path("reports/files")


def provenance(out: Path, name: str, extra: dict | None = None) -> None:
    """Write ``out/<name>_provenance.json``: how, where and from what the numbers came."""
    def run(cmd):
        try:
            return subprocess.run(cmd, capture_output=True, text=True, timeout=10).stdout.strip()
        except (OSError, subprocess.TimeoutExpired):
            return ""

    pkgs = {}
    for p in ("gymnasium", "stable_baselines3", "torch", "numpy", "python-xlib", "pillow"):
        try:
            pkgs[p] = metadata.version(p)
        except metadata.PackageNotFoundError:
            pkgs[p] = None
    deb = run(["dpkg-query", "-W", "-f", "${Package}=${Version}\n", "pcmanfm", "xvfb",
               "bubblewrap", "at-spi2-core", "python3-pyatspi"]).splitlines()
    record = {
        "command": " ".join([sys.executable] + sys.argv),
        "commit": run(["git", "rev-parse", "HEAD"]),
        "dirty": bool(run(["git", "status", "--porcelain", "--untracked-files=no"])),
        "date": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "machine": {"node": platform.node(), "platform": platform.platform(),
                    "python": platform.python_version(), "cpus": os.cpu_count()},
        "python_packages": pkgs, "debian_packages": deb, **(extra or {}),
    }
    out.mkdir(parents=True, exist_ok=True)
    (out / f"{name}_provenance.json").write_text(json.dumps(record, indent=2))


def _split(infos: list[dict]) -> dict[str, float]:
    keys = ("action", "settle", "view", "tree", "observe")
    return {k: float(np.mean([i["timing_ms"].get(k, 0.0) for i in infos])) for k in keys}


def bench_single(steps: int) -> dict:
    env = gym.make("FilesEnv-v0", observation_mode="zoomed", max_steps=10**9)
    env.action_space.seed(0)
    try:
        env.reset(seed=0)
        infos, t = [], time.perf_counter()
        for _ in range(steps):
            _, _, term, trunc, info = env.step(env.action_space.sample())
            infos.append(info)
            if term or trunc:
                env.reset()
        dt = time.perf_counter() - t
    finally:
        env.close()
    return {"bench": "single", "instances": 1, "steps": steps, "seconds": dt,
            "steps_per_s": steps / dt, "restarts": int(infos[-1]["restarts"]), **_split(infos)}


def bench_vector(n: int, steps: int) -> dict:
    from gymnasium.vector import AsyncVectorEnv

    venv = AsyncVectorEnv([lambda: gym.make("FilesEnv-v0", observation_mode="zoomed",
                                            max_steps=10**9) for _ in range(n)])
    rng = np.random.default_rng(0)
    try:
        venv.reset(seed=list(range(n)))
        t = time.perf_counter()
        for _ in range(steps):
            *_, infos = venv.step(rng.integers(venv.single_action_space.n, size=n))
        dt = time.perf_counter() - t
    finally:
        venv.close()
    return {"bench": "vector", "instances": n, "steps": steps * n, "seconds": dt,
            "steps_per_s": steps * n / dt, "restarts": int(np.sum(infos["restarts"]))}


def cmd_speed(args) -> None:
    load = os.getloadavg()[0]
    rows = [bench_single(args.steps)]
    r = rows[0]
    print(f"1 instance, random actions: {r['steps_per_s']:.1f} steps/s (action {r['action']:.1f} "
          f"ms, settle {r['settle']:.1f} ms, view {r['view']:.1f} ms, tree {r['tree']:.1f} ms, "
          f"observe {r['observe']:.1f} ms)", flush=True)
    for n in (1, 4):
        r = bench_vector(n, args.steps // n)
        rows.append(r)
        print(f"{n} instance(s) AsyncVectorEnv: {r['steps_per_s']:.1f} steps/s in all "
              f"({r['restarts']} file manager restarts)", flush=True)
    _write(args.out / "speed.csv", rows)
    provenance(args.out, "speed", {"load_average_1min_at_start": load,
                                   "load_average_1min_at_end": os.getloadavg()[0]})


def cmd_agents(args) -> None:
    from synth.envs.files.agents import RandomAgent, ScriptedAgent, run_episode

    rows = []
    for task in args.tasks:
        for level in range(FILES_LEVELS[task]):
            env = gym.make(f"FilesEnv-{task}-L{level}-v0")
            try:
                for name, agent in (("random", RandomAgent(env, seed=0)),
                                    ("scripted", ScriptedAgent(env))):
                    res = [run_episode(env, agent, seed=10_000 + s) for s in range(args.episodes)]
                    succ = float(np.mean([r["success"] for r in res]))
                    steps = float(np.mean([r["steps"] for r in res]))
                    rows.append({"task": task.lower(), "level": level, "agent": name,
                                 "episodes": args.episodes, "success": succ, "mean_steps": steps,
                                 "max_steps": env.unwrapped.max_steps})
                    print(f"{task} L{level} {name:8s}: success {succ:.2f} over {args.episodes} "
                          f"episodes, {steps:.1f} steps on average", flush=True)
            finally:
                env.close()
    _write(args.out / "agents.csv", rows)
    provenance(args.out, "agents", {"episodes_per_cell": args.episodes,
                                    "load_average_1min_at_end": os.getloadavg()[0]})


def cmd_ppo(args) -> None:
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import SubprocVecEnv

    from synth.envs.files.agents import RandomAgent, run_episode

    torch.set_num_threads(1)
    env_id, kw = "FilesEnv-Select-L0-v0", {"max_steps": args.max_steps}
    args.out.mkdir(parents=True, exist_ok=True)
    episodes_csv = args.out / "ppo_episodes.csv"
    env = gym.make(env_id, **kw)
    try:
        agent = RandomAgent(env, seed=1)
        rnd = [run_episode(env, agent, seed=50_000 + s)["success"]
               for s in range(args.random_episodes)]
    finally:
        env.close()
    random_success = float(np.mean(rnd))
    print(f"random agent on {env_id} {kw}: success {random_success:.3f} over {len(rnd)} "
          "episodes", flush=True)

    class Log(BaseCallback):
        def __init__(self):
            super().__init__()
            self.fh = open(episodes_csv, "w", newline="")
            self.w = csv.writer(self.fh)
            self.w.writerow(["timesteps", "success", "length", "wall_s"])
            self.t0 = time.time()
            self.lengths = np.zeros(args.n_envs, int)

        def _on_step(self) -> bool:
            self.lengths += 1
            for i, done in enumerate(self.locals["dones"]):
                if done:
                    info = self.locals["infos"][i]
                    self.w.writerow([self.num_timesteps, int(bool(info.get("is_success"))),
                                     int(self.lengths[i]), round(time.time() - self.t0, 1)])
                    self.lengths[i] = 0
            self.fh.flush()
            return True

    venv = SubprocVecEnv([lambda: gym.make(env_id, **kw) for _ in range(args.n_envs)])
    model = PPO("CnnPolicy", venv, n_steps=args.n_steps, batch_size=64, n_epochs=4,
                learning_rate=3e-4, ent_coef=0.01, gamma=0.99, seed=args.seed, device="cpu",
                verbose=0)
    t = time.time()
    model.learn(total_timesteps=args.timesteps, callback=Log())
    venv.close()
    wall = time.time() - t
    rows = list(csv.DictReader(open(episodes_csv)))
    _plot(rows, random_success, args.out / "ppo_learning_curve.png", f"{env_id} max_steps={args.max_steps}")
    last = rows[-50:]
    summary = {
        "env_id": env_id, "env_kwargs": kw, "timesteps": args.timesteps, "n_envs": args.n_envs,
        "n_steps": args.n_steps, "wall_s": wall, "episodes": len(rows),
        "random_success": random_success, "random_episodes": len(rnd),
        "ppo_success_first_50_episodes": float(np.mean([int(r["success"]) for r in rows[:50]])),
        "ppo_success_last_50_episodes": float(np.mean([int(r["success"]) for r in last])),
        "ppo_mean_length_last_50": float(np.mean([int(r["length"]) for r in last])),
    }
    (args.out / "ppo_summary.json").write_text(json.dumps(summary, indent=2))
    provenance(args.out, "ppo", {"load_average_1min_at_end": os.getloadavg()[0]})
    print(json.dumps(summary, indent=2), flush=True)


def _plot(rows: list[dict], random_success: float, png: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ts = np.array([int(r["timesteps"]) for r in rows])
    s = np.array([int(r["success"]) for r in rows], float)
    w = 25
    roll = np.convolve(s, np.ones(w) / w, mode="valid") if len(s) >= w else s
    fig, ax = plt.subplots(figsize=(6, 3.5))
    ax.plot(ts[len(ts) - len(roll):], roll, label=f"PPO (CnnPolicy, zoomed 96x96), mean of {w} episodes")
    ax.axhline(random_success, color="gray", ls="--", label=f"random agent ({random_success:.2f})")
    ax.set_xlabel("environment steps")
    ax.set_ylabel("success rate")
    ax.set_ylim(-0.02, 1.02)
    ax.set_title(title)
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    fig.savefig(png, dpi=120)


def _write(path: Path, rows: list[dict]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    keys = sorted({k for r in rows for k in r})
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)
    print(f"wrote {path}")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=OUT)
    sub = p.add_subparsers(dest="cmd", required=True)
    s = sub.add_parser("speed")
    s.add_argument("--steps", type=int, default=200)
    a = sub.add_parser("agents")
    a.add_argument("--episodes", type=int, default=3)
    a.add_argument("--tasks", nargs="+", default=list(FILES_LEVELS), choices=list(FILES_LEVELS))
    o = sub.add_parser("ppo")
    o.add_argument("--timesteps", type=int, default=1536)
    o.add_argument("--n-envs", type=int, default=2)
    o.add_argument("--n-steps", type=int, default=64)
    o.add_argument("--max-steps", type=int, default=10)
    o.add_argument("--seed", type=int, default=0)
    o.add_argument("--random-episodes", type=int, default=40)
    args = p.parse_args(argv)
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    {"speed": cmd_speed, "agents": cmd_agents, "ppo": cmd_ppo}[args.cmd](args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
