"""Teacher training throughput vs the raw env stepping rate, side by side in one run.

Measures, on the same vectorised KeyCorridorS3R3 envs (T_max 200):

* raw: the vector env stepped with random actions (what the env alone costs);
* PPO variants: SB3 PPO with the paper's CNN, env steps/s over whole updates (rollout
  collection + optimisation), for SB3's defaults and for the teacher's defaults;
* ``--compare``: the teacher's own PPO (:class:`synth.teacher.training.TeacherPPO`: lean
  collection and update, fused Adam; bit-identical to SB3 collecting with oneDNN off) in-process and at its default (a
  :class:`synth.teacher.vec_env.ForkedVecEnv`: a forked worker steps half the envs), also with
  ``channels_first=True`` (channels-first minibatches, float-rounding-level changes), against SB3's
  PPO on the same settings, each round's PPO updates interleaved with its raw chunks.

Ratios are over raw stepping in one process (SB3's ``DummyVecEnv``, the issue's baseline); the
forked default is also given over raw stepping forked the same way.

Ratios are PPO steps/s over raw steps/s of the same vector env kind, measured in alternating
pairs so that both see the same machine load. Wall-clock time to reach a given validation
success is in the teacher runs' ``curve.csv`` (``wall_s``) and reports/teacher. Usage::

    python bench/bench_teacher.py [--reps 3] [--subproc] [--out reports/teacher/bench_teacher.txt]
    python bench/bench_teacher.py --compare --only 'teacher default' --reps 5 --out reports/teacher/bench_teacher.txt
    python bench/bench_teacher.py --compare --only 'teacher default' --models 'auto,workers' --beside 1   # at load 2
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

from synth.envs.minigrid import make_teacher_env
from synth.pipeline import cores
from synth.teacher.config import TeacherConfig
from synth.teacher.core import policy_kwargs
from synth.teacher.training import TeacherPPO, _vec_step
from synth.teacher.vec_env import ForkedVecEnv

from _load import beside, machine  # bench/_load.py, beside this script
from _provenance import tee_output

ENV = "MiniGrid-KeyCorridorS3R3-v0"
#: ``--compare``: label -> (class, extra kwargs), each updated in turn after the raw chunk
#: (``forked``: on a :class:`ForkedVecEnv`, what the teacher's ``env_workers: auto`` gives on two or more
#: cores; else on the round's vector env kind)
COMPARED = {
    "SB3 PPO": (PPO, {}, False),
    "TeacherPPO default (env_workers auto, resolved at the start: {auto})": (TeacherPPO, {}, "auto"),
    "TeacherPPO, env_workers 0 (in-process; bit-identical to SB3)": (TeacherPPO, {}, False),
    "TeacherPPO, env_workers 1 (forked env worker; bit-identical to SB3)": (TeacherPPO, {}, True),
    "TeacherPPO, channels_first=True, in-process (float-rounding-level changes)": (TeacherPPO, {"channels_first": True},
                                                                                    False),
}
VARIANTS = {
    "sb3-defaults (10 ep, batch 64, ent 0)": dict(n_epochs=10, batch_size=64, ent_coef=0.0),
    "teacher default (4 ep, batch 256, ent 0.01)": dict(n_epochs=4, batch_size=256, ent_coef=0.01),
    "teacher, batch 1024": dict(n_epochs=4, batch_size=1024, ent_coef=0.01),
    "teacher, 16 envs x 1024 steps": dict(n_epochs=4, batch_size=256, ent_coef=0.01, n_envs=16, n_steps=1024),
    "teacher, 16 envs x 1024, 3 ep, batch 512": dict(n_epochs=3, batch_size=512, ent_coef=0.01, n_envs=16,
                                                     n_steps=1024),
}


def vec(kind: str, n_envs: int):
    cls = {"subproc": SubprocVecEnv, "forked": ForkedVecEnv}.get(kind, DummyVecEnv)
    return make_vec_env(make_teacher_env, n_envs=n_envs, seed=0, vec_env_cls=cls,
                        env_kwargs={"env_id": ENV, "t_max": 200})


def raw_rate(env, n_envs: int, steps: int, rng: np.random.Generator, cpu: list | None = None) -> float:
    """Env steps/s of ``env`` stepped with random actions; ``cpu``, if given, gets steps per CPU second."""
    t0, c0 = time.perf_counter(), time.process_time()
    step = env.step if type(env) is not ForkedVecEnv else lambda a: _vec_step(env, a)
    for _ in range(steps // n_envs):
        step(rng.integers(0, 7, size=n_envs))
    done = (steps // n_envs) * n_envs
    if cpu is not None:
        cpu.append(done / (time.process_time() - c0))
    return done / (time.perf_counter() - t0)


def _count(counter) -> None:
    """A CPU-bound neighbour: counts loop turns into ``counter`` (a shared int) until killed."""
    n = 0
    while True:
        n += 1
        if n % 100_000 == 0:
            counter.value = n


def waiter_rows(n_envs: int, steps: int, reps: int) -> None:
    """Forked raw stepping with each way of waiting on the pipe, and how fast a CPU-bound neighbour
    runs beside it: polling always (the poll before issue 27), the default (:class:`_Waiter`: polls
    only while they have the core to themselves) and blocking at once; rounds interleaved."""
    import multiprocessing as mp

    from synth.teacher import vec_env as ve

    modes = {"always poll (before)": (ve.SPIN_S, 0.0), "default (poll while the core is free)": (ve.SPIN_S, ve.OWN_CORE),
             "block at once": (0.0, ve.OWN_CORE)}
    saved = ve.SPIN_S, ve.OWN_CORE
    counter = mp.get_context("fork").Value("q", 0, lock=False)
    neighbour = mp.get_context("fork").Process(target=_count, args=(counter,), daemon=True)
    neighbour.start()
    rng = np.random.default_rng(0)
    env_rate, free = {m: [] for m in modes}, {m: [] for m in modes}
    try:
        for _ in range(reps):
            for mode, (spin, own) in modes.items():
                ve.SPIN_S, ve.OWN_CORE = spin, own
                env = vec("forked", n_envs)
                env.reset()
                raw_rate(env, n_envs, 2048, rng)  # past the waiter's first look
                t0, c0 = time.perf_counter(), counter.value
                env_rate[mode].append(raw_rate(env, n_envs, steps, rng))
                free[mode].append((counter.value - c0) / (time.perf_counter() - t0))
                env.close()
    finally:
        ve.SPIN_S, ve.OWN_CORE = saved
        neighbour.kill()
    print(f"forked raw stepping ({n_envs} envs, {steps} steps, {reps} interleaved rounds, medians) with a CPU-bound "
          f"neighbour, by how the waiting side waits ({machine(0)}):")
    base = np.median(free["always poll (before)"])
    for mode in modes:
        print(f"  {mode:<40} env {np.median(env_rate[mode]):7.0f} steps/s   neighbour "
              f"{np.median(free[mode]) / base:.2f}x its speed beside always-poll")


def compare(kind: str, n_envs: int, reps: int, raw_steps: int, n_steps: int = 2048, compared: dict = COMPARED,
            **kwargs) -> tuple[list[float], list[float], list[list[float]], list[list[float]]]:
    """Raw chunks (``kind``, then forked over two processes), then one update of each of
    :data:`COMPARED`, ``reps`` times in turn: (raws, forked raws, the PPOs' rates, and all of them as
    steps per CPU second of this process, which other load disturbs less; a forked worker's CPU time
    is not counted there)."""
    raw_env, forked_env = vec(kind, n_envs), vec("forked", n_envs)
    raw_env.reset()
    forked_env.reset()
    models = [cls("MlpPolicy", vec("forked" if forked and kind == "dummy" else kind, n_envs), n_steps=n_steps,
                  policy_kwargs=policy_kwargs("cnn"), seed=0, device="cpu", verbose=0, **kwargs, **extra)
              for cls, extra, forked in compared.values()]
    for model in models:
        model.learn(n_steps * n_envs)  # warm-up update
    rng = np.random.default_rng(0)
    raws, forked_raws, rates, cpu = [], [], [[] for _ in models], []
    for _ in range(reps):
        cpu.append([])
        raws.append(raw_rate(raw_env, n_envs, raw_steps, rng, cpu[-1]))
        forked_raws.append(raw_rate(forked_env, n_envs, raw_steps, rng))
        for model, out in zip(models, rates):
            t0, c0, before = time.perf_counter(), time.process_time(), model.num_timesteps
            model.learn(n_steps * n_envs, reset_num_timesteps=False)
            out.append((model.num_timesteps - before) / (time.perf_counter() - t0))
            cpu[-1].append((model.num_timesteps - before) / (time.process_time() - c0))
    for model in models:
        model.get_env().close()
    raw_env.close()
    forked_env.close()
    return raws, forked_raws, rates, cpu


def measure(kind: str, n_envs: int, reps: int, raw_steps: int, n_steps: int = 2048, **kwargs) -> tuple[list[float], list[float]]:
    """Alternate a raw-env chunk and one PPO update (collection + optimisation), ``reps`` times.

    Interleaving keeps both rates under the same machine load (this machine is shared), so
    each pair gives one ratio; the median over pairs is reported.
    """
    raw_env = vec(kind, n_envs)
    raw_env.reset()
    env = vec(kind, n_envs)
    model = PPO("MlpPolicy", env, n_steps=n_steps, policy_kwargs=policy_kwargs("cnn"), seed=0, device="cpu",
                verbose=0, **kwargs)
    rng = np.random.default_rng(0)
    model.learn(n_steps * n_envs)  # warm-up update (first allocations)
    raws, ppos = [], []
    for _ in range(reps):
        raws.append(raw_rate(raw_env, n_envs, raw_steps, rng))
        t0, before = time.perf_counter(), model.num_timesteps
        model.learn(n_steps * n_envs, reset_num_timesteps=False)
        ppos.append((model.num_timesteps - before) / (time.perf_counter() - t0))
    env.close()
    raw_env.close()
    return raws, ppos


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--reps", type=int, default=3, help="raw/PPO pairs per variant (one PPO update each)")
    parser.add_argument("--raw-steps", type=int, default=16_384, help="raw env steps per pair")
    parser.add_argument("--n-envs", type=int, default=8)
    parser.add_argument("--threads", type=int, default=1, help="torch intra-op threads")
    parser.add_argument("--subproc", action="store_true", help="also measure SubprocVecEnv")
    parser.add_argument("--only", default="", help="run only variants whose name contains this")
    parser.add_argument("--models", default="", help="--compare: only the compared PPOs whose label contains "
                        "one of these comma-separated strings (SB3's is always kept: the rows' x SB3 is over it)")
    parser.add_argument("--beside", type=int, default=0, help="CPU-bound processes beside the bench (load 1 + N)")
    parser.add_argument("--waiters", action="store_true", help="only the forked env worker's ways of waiting, "
                        "beside a CPU-bound neighbour")
    parser.add_argument("--compare", action="store_true", help="SB3's PPO vs the teacher's TeacherPPO, "
                        "interleaved, on the variants selected")
    parser.add_argument("--out", help="also write the output to this file, with its provenance "
                        "(command, commit, packages, machine, date) in OUT.provenance.json beside it")
    args = parser.parse_args()
    with tee_output(args.out), beside(args.beside):
        torch.set_num_threads(args.threads)
        auto = TeacherConfig(n_envs=args.n_envs).workers()  # as a stage starting now resolves it
        print(f"{machine(args.beside)}; env_workers auto resolves to {auto} "
              f"({cores.SHARE_ENV}={os.environ.get(cores.SHARE_ENV, 'unset')})")
        if args.waiters:
            waiter_rows(args.n_envs, args.raw_steps, args.reps)
            return
        wanted = [m for m in args.models.split(",") if m]
        compared = {label.format(auto=auto): (cls, extra, bool(auto) if forked == "auto" else forked)
                    for label, (cls, extra, forked) in COMPARED.items()
                    if label == "SB3 PPO" or not wanted or any(m in label for m in wanted)}
        kinds = ["dummy", "subproc"] if args.subproc else ["dummy"]
        print(f"{ENV}, {args.n_envs} envs (unless named), torch threads {args.threads}, n_steps 2048, {args.reps} interleaved "
              f"raw/PPO pairs per variant (medians), load average (1 min) {os.getloadavg()[0]:.2f} at the start")
        for kind in kinds:
            for name, kwargs in VARIANTS.items():
                if args.only not in name:
                    continue
                kwargs = {"n_envs": args.n_envs, **kwargs}
                if args.compare:
                    raws, forked_raws, rates, cpu = compare(kind, kwargs.pop("n_envs"), args.reps, args.raw_steps,
                                                            compared=compared, **kwargs)
                    cpu = np.array(cpu)
                    print(f"[{kind}] {name}: raw {np.median(raws):.0f} steps/s in one process; "
                          f"{np.median(forked_raws):.0f} steps/s forked over two processes")
                    for j, (label, ppos) in enumerate(zip(compared, rates)):
                        ratio = float(np.median(np.array(ppos) / np.array(raws)))
                        forked = compared[label][2] and kind == "dummy"
                        extra = (f"{float(np.median(np.array(ppos) / np.array(forked_raws))):.2f} of forked raw"
                                 if forked else
                                 f"CPU-time ratio {float(np.median(cpu[:, 1 + j] / cpu[:, 0])):.2f}")
                        print(f"  {label:<80} PPO {np.median(ppos):6.0f} steps/s  ratio {ratio:.2f} of raw  "
                              f"({extra}), {float(np.median(np.array(ppos) / np.array(rates[0]))):.2f}x SB3's per round")
                    continue
                raws, ppos = measure(kind, kwargs.pop("n_envs"), args.reps, args.raw_steps, **kwargs)
                ratio = float(np.median(np.array(ppos) / np.array(raws)))
                print(f"[{kind}] {name:<44} raw {np.median(raws):7.0f} steps/s  PPO {np.median(ppos):7.0f} steps/s  "
                      f"ratio {ratio:.2f}")
        print(f"load average (1 min) {os.getloadavg()[0]:.2f} at the end ({machine(args.beside)})")


if __name__ == "__main__":
    main()
