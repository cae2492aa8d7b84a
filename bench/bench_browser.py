"""BrowserEnv benchmarks: speed, reference agents, and a short PPO learning curve.

    python bench/bench_browser.py speed  [--steps 300] [--out reports/browser]
    python bench/bench_browser.py agents [--episodes 50] [--levels 0 1 2 3 4]
    python bench/bench_browser.py ppo    [--timesteps 30000] [--n-envs 4]
    python bench/bench_browser.py replot [--level 0]   # curve vs agents.csv's random agent
    python bench/bench_browser.py miniwob [--episodes 50] [--tasks click-test ...]
    python bench/bench_browser.py ab     [--rounds 7]   # each change vs the old path, one run
    python bench/bench_browser.py targets [--rounds 3]  # the issue's absolute targets, PASS / FAIL

``speed`` prints steps/s for one instance in each observation mode (cursor nudges, the
commonest action, and a random action mix) with the per-step split (action, events,
screenshot, observe), then the total steps/s of 1, 2 and 4 instances side by side in an
``AsyncVectorEnv``. ``agents`` measures the random and scripted agents' success on the form
task. ``ppo`` trains SB3 PPO (CnnPolicy, zoomed 96x96) on the easiest form level and plots
its success against the random agent's. ``miniwob`` runs ``check_env`` on every
``BrowserEnv-MiniWoB-*`` id and measures the random and scripted agents on each. ``ab``
measures each speed change against the old path in one run (interleaved rounds, medians):
the zoomed frame from a screenshot clip vs cropped from the full shot, a click in one driver
call vs three; then 4 instances side by side. ``targets`` measures the two absolute targets of
#14 (4 zoomed instances in an ``AsyncVectorEnv`` >= 50 steps/s in all; one zoomed instance with
random actions >= 25 steps/s), each with the default capture and with ``zoomed_clip``, in
interleaved rounds (medians), and prints PASS or FAIL for each with the load before and after. Every command writes CSV (and PNG) under ``--out``,
each file with ``<file>.provenance.json`` beside it (command, commit, packages, machine, date).
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

import synth.envs  # noqa: F401
from _provenance import write_beside  # bench/_provenance.py, beside this script

OUT = Path("reports/browser")


def _split(infos: list[dict]) -> dict[str, float]:
    keys = ("action", "events", "screenshot", "observe")
    return {k: float(np.mean([i["timing_ms"].get(k, 0.0) for i in infos])) for k in keys}


def bench_single(mode: str, steps: int, policy: str, zoomed_clip: bool = False) -> dict:
    env = gym.make("BrowserEnv-v0", observation_mode=mode, max_steps=10**9, zoomed_clip=zoomed_clip)
    rng = np.random.default_rng(0)
    try:
        env.reset(seed=0)
        for _ in range(10):  # warm up
            env.step(int(rng.integers(8)))
        infos = []
        t = time.perf_counter()
        for i in range(steps):
            if policy == "nudge":
                a = int(rng.integers(8))
            else:
                a = env.action_space.sample()
            _, _, term, trunc, info = env.step(a)
            infos.append(info)
            if term or trunc:
                env.reset()
        dt = time.perf_counter() - t
    finally:
        env.close()
    return {"bench": "single", "mode": mode, "policy": policy, "instances": 1, "zoomed_clip": zoomed_clip,
            "steps": steps, "seconds": dt, "steps_per_s": steps / dt, **_split(infos)}


def bench_vector(n: int, steps: int, mode: str = "zoomed", policy: str = "nudge",
                 zoomed_clip: bool = False) -> dict:
    from gymnasium.vector import AsyncVectorEnv

    venv = AsyncVectorEnv(
        [lambda: gym.make("BrowserEnv-v0", observation_mode=mode, max_steps=10**9,
                          zoomed_clip=zoomed_clip) for _ in range(n)]
    )
    rng = np.random.default_rng(0)
    venv.action_space.seed(0)

    def act():
        return rng.integers(8, size=n) if policy == "nudge" else venv.action_space.sample()

    try:
        venv.reset(seed=list(range(n)))
        for _ in range(5):
            venv.step(act())
        t = time.perf_counter()
        for _ in range(steps):
            venv.step(act())
        dt = time.perf_counter() - t
    finally:
        venv.close()
    return {"bench": "vector", "mode": mode, "policy": policy, "instances": n, "zoomed_clip": zoomed_clip,
            "steps": steps * n, "seconds": dt, "steps_per_s": steps * n / dt}


def cmd_speed(args) -> None:
    rows = []
    for mode in ("full", "zoomed", "both"):
        for policy in ("nudge", "random"):
            r = bench_single(mode, args.steps, policy)
            rows.append(r)
            print(f"1 instance  {mode:6s} {policy:6s}: {r['steps_per_s']:6.1f} steps/s  "
                  f"(action {r['action']:.1f} ms, events {r['events']:.1f} ms, "
                  f"screenshot {r['screenshot']:.1f} ms, observe {r['observe']:.1f} ms)", flush=True)
    for n in (1, 2, 4):
        r = bench_vector(n, args.steps // 2)
        rows.append(r)
        print(f"{n} instance(s) AsyncVectorEnv zoomed: {r['steps_per_s']:6.1f} steps/s in all", flush=True)
    _write(args.out / "speed.csv", rows)


def cmd_agents(args) -> None:
    from synth.envs.browser.agents import RandomAgent, ScriptedAgent, run_episode

    rows = []
    for level in args.levels:
        env = gym.make(f"BrowserEnv-Form-L{level}-v0")
        try:
            for name, agent in (("random", RandomAgent(env, seed=0)), ("scripted", ScriptedAgent(env))):
                results = [run_episode(env, agent, seed=10_000 + s) for s in range(args.episodes)]
                succ = float(np.mean([r["success"] for r in results]))
                steps = float(np.mean([r["steps"] for r in results]))
                rows.append({"task": "form", "level": level, "agent": name, "episodes": args.episodes,
                             "success": succ, "mean_steps": steps})
                print(f"form L{level} {name:8s}: success {succ:.2f} over {args.episodes} episodes, "
                      f"{steps:.1f} steps on average", flush=True)
        finally:
            env.close()
    _write(args.out / "agents.csv", rows)


def _capture_variants(u) -> dict:
    """Ways to get the zoomed frame: the full shot cropped (the env's path) or a clip."""
    import base64
    import io

    from PIL import Image

    from synth.envs.common import foveate

    def grab(params):
        data = u._chromium.cdp.send("Page.captureScreenshot", params)["data"]
        img = Image.open(io.BytesIO(base64.b64decode(data)))
        return np.asarray(img.convert("RGB"))

    def full(fmt):
        def f(x, y):
            p = {"format": fmt, "optimizeForSpeed": True, **({"quality": 90} if fmt == "jpeg" else {})}
            return foveate(grab(p), x, y, 96, 96)
        return f

    def clip(fmt):
        def f(x, y):
            w, h = u.config.viewport
            left, top = x - 48, y - 48
            x0, y0, x1, y1 = max(left, 0), max(top, 0), min(left + 96, w), min(top + 96, h)
            sx, sy = u._scroll
            p = {"format": fmt, "optimizeForSpeed": True, **({"quality": 90} if fmt == "jpeg" else {}),
                 "clip": {"x": x0 + sx, "y": y0 + sy, "width": x1 - x0, "height": y1 - y0, "scale": 1}}
            out = np.zeros((96, 96, 3), np.uint8)
            out[y0 - top:y1 - top, x0 - left:x1 - left] = grab(p)
            return out
        return f

    return {"full_jpeg_crop": full("jpeg"), "clip_jpeg": clip("jpeg"),
            "full_png_crop": full("png"), "clip_png": clip("png")}


def cmd_ab(args) -> None:
    """Each change against the old path, in one run, interleaved rounds, medians."""
    rows = []
    print(f"load before: {open('/proc/loadavg').read().strip()}", flush=True)
    # 1. Captures: the zoomed frame from a clip vs from the full shot (same page, same env).
    env = gym.make("BrowserEnv-v0", observation_mode="zoomed", max_steps=10**9)
    env.reset(seed=0)
    u = env.unwrapped
    variants = _capture_variants(u)
    points = [(320, 240), (10, 5), (630, 470), (200, 100)]
    same = {name: all(np.array_equal(variants["full_png_crop"](x, y), variants[name](x, y))
                      for x, y in points) for name in variants}
    times = {k: [] for k in variants}
    for _ in range(args.rounds):
        for name, fn in variants.items():
            t = time.perf_counter()
            for i in range(args.captures):
                x, y = points[i % len(points)]
                u._chromium.page.mouse.move(x, y)
                fn(x, y)
            times[name].append((time.perf_counter() - t) / args.captures * 1e3)
    base = float(np.median(times["full_jpeg_crop"]))
    for name, ts in times.items():
        med = float(np.median(ts))
        rows.append({"bench": "capture", "variant": name, "ms_per_frame": med,
                     "ratio_vs_full_jpeg_crop": base / med, "identical_to_full_png_crop": same[name],
                     "rounds": args.rounds, "n": args.captures})
        print(f"capture {name:15s}: {med:6.1f} ms (move + capture + decode + crop), speed ratio vs "
              f"full_jpeg_crop {base / med:.2f}, identical to the PNG crop: {same[name]}", flush=True)
    env.close()
    # 2. Whole steps, one zoomed instance, random actions, the same env switching paths between
    # rounds: a click in one driver call vs move/down/up; zoomed_clip vs the cropped full shot.
    env = gym.make("BrowserEnv-v0", observation_mode="zoomed", max_steps=10**9, zoomed_clip=True)
    env.reset(seed=0)
    env.action_space.seed(0)
    u = env.unwrapped
    for _ in range(10):  # warm up
        env.step(env.action_space.sample())
    paths = {"old (3-call click, full shot)": (False, False), "merged click": (True, False),
             "merged click + zoomed_clip": (True, True)}
    rates = {k: [] for k in paths}
    for _ in range(args.rounds):
        for name, (merged, clip) in paths.items():
            u.merged_click, u._clip = merged, clip
            t = time.perf_counter()
            for _ in range(args.steps):
                _, _, term, trunc, _ = env.step(env.action_space.sample())
                if term or trunc:
                    env.reset()
            rates[name].append(args.steps / (time.perf_counter() - t))
    env.close()
    old = np.array(rates["old (3-call click, full shot)"])
    for name in paths:
        ratio = float(np.median(np.array(rates[name]) / old))
        rows.append({"bench": "single_zoomed_random", "variant": name,
                     "steps_per_s": float(np.median(rates[name])), "ratio_vs_old": ratio,
                     "rounds": args.rounds, "n": args.steps})
        print(f"1 zoomed instance, random actions, {name:30s}: {np.median(rates[name]):5.1f} steps/s, "
              f"ratio vs old (median of rounds) {ratio:.3f}", flush=True)
    # 3. Four instances side by side (the defaults; and with zoomed_clip), nudges and random actions.
    for clip in (False, True):
        for policy in ("nudge", "random"):
            r = bench_vector(4, args.steps, policy=policy, zoomed_clip=clip)
            rows.append(r)
            print(f"4 instances AsyncVectorEnv zoomed {policy}{' zoomed_clip' if clip else ''}: "
                  f"{r['steps_per_s']:.1f} steps/s in all", flush=True)
    print(f"load after: {open('/proc/loadavg').read().strip()}", flush=True)
    _write(args.out / "speed_ab.csv", rows)


def cmd_miniwob(args) -> None:
    """check_env on every MiniWoB++ id, then random- and scripted-agent success on each."""
    import warnings

    from gymnasium.utils.env_checker import check_env

    from synth.envs import MINIWOB_NAMES
    from synth.envs.browser.agents import MiniWoBScriptedAgent, RandomAgent, run_episode
    from synth.envs.browser.miniwob import MINIWOB_TASKS

    rows = []
    names = args.tasks or list(MINIWOB_NAMES)
    for name in names:
        env_id = f"BrowserEnv-MiniWoB-{name}-v0"
        env = gym.make(env_id)
        t = time.perf_counter()
        try:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                check_env(env.unwrapped)
            check = "pass" if not caught else "warnings: " + "; ".join(str(w.message) for w in caught)
            agent = RandomAgent(env, seed=0)  # one agent: its action stream runs across episodes
            rnd = [run_episode(env, agent, seed=20_000 + s) for s in range(args.episodes)]
            scripted = [run_episode(env, MiniWoBScriptedAgent(env), seed=30_000 + s)
                        for s in range(args.scripted_episodes)]
        finally:
            env.close()
        row = {
            "env_id": env_id, "family": MINIWOB_TASKS[name].family, "check_env": check,
            "max_steps": MINIWOB_TASKS[name].max_steps, "episodes": args.episodes,
            "random_success": float(np.mean([r["success"] for r in rnd])),
            "random_return": float(np.mean([r["return"] for r in rnd])),
            "random_steps": float(np.mean([r["steps"] for r in rnd])),
            "scripted_episodes": args.scripted_episodes,
            "scripted_success": float(np.mean([r["success"] for r in scripted])) if scripted else float("nan"),
            "scripted_return": float(np.mean([r["return"] for r in scripted])) if scripted else float("nan"),
            "restarts": int(sum(len(r["warnings"]) for r in rnd + scripted)),
            "wall_s": time.perf_counter() - t,
        }
        rows.append(row)
        print(f"{env_id:40s} check_env {check:4s}  random success {row['random_success']:.2f} "
              f"(return {row['random_return']:+.2f}, {row['random_steps']:.1f} steps)  scripted "
              f"{row['scripted_success']:.2f} (return {row['scripted_return']:+.2f})  {row['wall_s']:.0f} s",
              flush=True)
        _write(args.out / "miniwob.csv", rows)  # after every task: a partial run keeps its rows


def cmd_ppo(args) -> None:
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import SubprocVecEnv

    from synth.envs.browser.agents import RandomAgent, run_episode

    torch.set_num_threads(1)
    env_id = f"BrowserEnv-Form-L{args.level}-v0"
    args.out.mkdir(parents=True, exist_ok=True)
    episodes_csv = args.out / "ppo_episodes.csv"

    # Random-agent baseline on the same level, same episode length.
    env = gym.make(env_id)
    try:
        agent = RandomAgent(env, seed=1)  # one agent: its action stream continues across episodes
        rnd = [run_episode(env, agent, seed=50_000 + s)["success"]
               for s in range(args.random_episodes)]
    finally:
        env.close()
    random_success = float(np.mean(rnd))
    print(f"random agent on {env_id}: success {random_success:.3f} over {len(rnd)} episodes",
          flush=True)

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

    venv = SubprocVecEnv([lambda: gym.make(env_id) for _ in range(args.n_envs)])
    model = PPO("CnnPolicy", venv, n_steps=args.n_steps, batch_size=128, n_epochs=4,
                learning_rate=3e-4, ent_coef=0.01, gamma=0.99, seed=args.seed, device="cpu",
                verbose=0)
    t = time.time()
    model.learn(total_timesteps=args.timesteps, callback=Log())
    venv.close()
    wall = time.time() - t
    model.save(args.out / "ppo_form_l0.zip")
    _plot(episodes_csv, random_success, args.out / "ppo_learning_curve.png", env_id)
    rows = list(csv.DictReader(open(episodes_csv)))
    last = rows[-100:]
    summary = {
        "env_id": env_id, "timesteps": args.timesteps, "n_envs": args.n_envs, "wall_s": wall,
        "episodes": len(rows), "random_success": random_success,
        "ppo_success_last_100_episodes": float(np.mean([int(r["success"]) for r in last])),
        "ppo_mean_length_last_100": float(np.mean([int(r["length"]) for r in last])),
        "first_100_success": float(np.mean([int(r["success"]) for r in rows[:100]])),
    }
    (args.out / "ppo_summary.json").write_text(json.dumps(summary, indent=2))
    for name in ("ppo_summary.json", "ppo_episodes.csv", "ppo_learning_curve.png", "ppo_form_l0.zip"):
        write_beside(args.out / name)
    print(json.dumps(summary, indent=2), flush=True)


def _plot(episodes_csv: Path, random_success: float, png: Path, env_id: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = list(csv.DictReader(open(episodes_csv)))
    ts = np.array([int(r["timesteps"]) for r in rows])
    s = np.array([int(r["success"]) for r in rows], float)
    w = 50
    roll = np.convolve(s, np.ones(w) / w, mode="valid") if len(s) >= w else s
    fig, ax = plt.subplots(figsize=(6, 3.5))
    ax.plot(ts[len(ts) - len(roll):], roll, label=f"PPO (CnnPolicy, zoomed 96x96), mean of {w} episodes")
    ax.axhline(random_success, color="gray", ls="--", label=f"random agent ({random_success:.2f})")
    ax.set_xlabel("environment steps")
    ax.set_ylabel("success rate")
    ax.set_ylim(-0.02, 1.02)
    ax.set_title(env_id)
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    fig.savefig(png, dpi=120)


def cmd_replot(args) -> None:
    """Re-draw the learning curve against a random-agent success measured separately."""
    if args.random_success is not None:
        random_success, source = args.random_success, args.random_source
    else:
        rows = list(csv.DictReader(open(args.out / "agents.csv")))
        match = [r for r in rows if r["agent"] == "random" and int(r["level"]) == args.level]
        if not match:
            raise SystemExit(f"no random-agent row for level {args.level} in agents.csv")
        random_success = float(match[0]["success"])
        source = f"agents.csv: random agent, level {args.level}, {match[0]['episodes']} episodes"
    env_id = f"BrowserEnv-Form-L{args.level}-v0"
    _plot(args.out / "ppo_episodes.csv", random_success, args.out / "ppo_learning_curve.png", env_id)
    summary_path = args.out / "ppo_summary.json"
    summary = json.loads(summary_path.read_text()) if summary_path.exists() else {}
    eps = list(csv.DictReader(open(args.out / "ppo_episodes.csv")))
    summary.update({
        "env_id": env_id,
        "timesteps_logged": int(eps[-1]["timesteps"]),
        "episodes": len(eps),
        "wall_s_logged": float(eps[-1]["wall_s"]),
        "first_100_success": float(np.mean([int(r["success"]) for r in eps[:100]])),
        "ppo_success_last_100_episodes": float(np.mean([int(r["success"]) for r in eps[-100:]])),
        "ppo_mean_length_last_100": float(np.mean([int(r["length"]) for r in eps[-100:]])),
    })
    summary["random_success"] = random_success
    summary["random_success_source"] = source
    summary_path.write_text(json.dumps(summary, indent=2))
    for path in (summary_path, args.out / "ppo_learning_curve.png"):
        write_beside(path)
    print(json.dumps(summary, indent=2))


TARGETS = {"4 instances, AsyncVectorEnv, zoomed, nudges": 50.0, "4 instances, AsyncVectorEnv, zoomed, random": 50.0,
           "1 instance, zoomed, random": 25.0}


def cmd_targets(args) -> None:
    """The absolute targets, default capture and zoomed_clip, interleaved rounds, medians, PASS / FAIL."""
    load_before = open("/proc/loadavg").read().strip()
    print(f"load before: {load_before} on {os.cpu_count()} cores", flush=True)
    rates: dict[tuple[str, bool], list[float]] = {}
    for r in range(args.rounds):
        for clip in (False, True):
            for name in TARGETS:
                if name.startswith("4"):
                    res = bench_vector(4, args.steps // 4, policy=name.rsplit(" ", 1)[-1], zoomed_clip=clip)
                else:
                    res = bench_single("zoomed", args.steps, "random", zoomed_clip=clip)
                rates.setdefault((name, clip), []).append(res["steps_per_s"])
                print(f"round {r + 1}: {name}{', zoomed_clip' if clip else ''}: {res['steps_per_s']:.1f} steps/s",
                      flush=True)
    load_after = open("/proc/loadavg").read().strip()
    rows = []
    for (name, clip), rs in rates.items():
        med = float(np.median(rs))
        ok = med >= TARGETS[name]
        rows.append({"bench": "target", "target": name, "zoomed_clip": clip, "steps_per_s": med,
                     "rounds": args.rounds, "steps_per_round": args.steps, "goal_steps_per_s": TARGETS[name],
                     "pass": ok, "load_before": load_before, "load_after": load_after, "cores": os.cpu_count()})
        print(f"{'PASS' if ok else 'FAIL'}  {name}{', zoomed_clip' if clip else ''}: {med:.1f} steps/s "
              f"(median of {args.rounds}; target {TARGETS[name]:.0f})", flush=True)
    print(f"load after: {load_after}", flush=True)
    _write(args.out / "speed_targets.csv", rows)


def _write(path: Path, rows: list[dict]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    keys = sorted({k for r in rows for k in r})
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)
    write_beside(path)
    print(f"wrote {path} (provenance beside it)")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=OUT)
    sub = p.add_subparsers(dest="cmd", required=True)
    s = sub.add_parser("speed")
    s.add_argument("--steps", type=int, default=300)
    a = sub.add_parser("agents")
    a.add_argument("--episodes", type=int, default=50)
    a.add_argument("--levels", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    b = sub.add_parser("ab")
    b.add_argument("--rounds", type=int, default=7)
    b.add_argument("--steps", type=int, default=60)
    b.add_argument("--captures", type=int, default=20)
    t = sub.add_parser("targets")
    t.add_argument("--rounds", type=int, default=3)
    t.add_argument("--steps", type=int, default=300, help="env steps per measurement (all instances together)")
    m = sub.add_parser("miniwob")
    m.add_argument("--episodes", type=int, default=50)
    m.add_argument("--scripted-episodes", type=int, default=10)
    m.add_argument("--tasks", nargs="*", default=None, help="MiniWoB++ page names (default: all)")
    o = sub.add_parser("ppo")
    o.add_argument("--timesteps", type=int, default=30_000)
    o.add_argument("--n-envs", type=int, default=4)
    o.add_argument("--n-steps", type=int, default=128)
    o.add_argument("--level", type=int, default=0)
    o.add_argument("--seed", type=int, default=0)
    o.add_argument("--random-episodes", type=int, default=200)
    r = sub.add_parser("replot")
    r.add_argument("--level", type=int, default=0)
    r.add_argument("--random-success", type=float, default=None)
    r.add_argument("--random-source", default="given on the command line")
    args = p.parse_args(argv)
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    {"speed": cmd_speed, "agents": cmd_agents, "ppo": cmd_ppo, "replot": cmd_replot,
     "miniwob": cmd_miniwob, "ab": cmd_ab, "targets": cmd_targets}[args.cmd](args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
