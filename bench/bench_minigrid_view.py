"""Raw MiniGrid stepping through the teacher's wrapper: MiniGrid's ``gen_obs`` against the numpy view.

Measures, on SB3 ``DummyVecEnv``s of the teacher's env (``make_teacher_env``: KeyCorridorS3R3,
T_max 200, 8 envs by default) stepped with random actions:

* before: :class:`synth.envs.minigrid.EgocentricImage` with ``numpy_view=False`` (MiniGrid's own
  observation builder, what every MiniGrid stage used before issue 27);
* after: the default, :class:`synth.envs.minigrid_view.NumpyView` (the same bytes);
* the observation builder alone: ``MiniGridEnv.gen_obs`` against ``NumpyView`` on the same states;
* a floor: the env with a constant observation (no view at all), the most any view could give.

Both vector envs are made from the same seed and stepped with the same actions, so they also
check each other: every observation, reward and done is compared (the bench stops if one
differs). Rounds alternate the kinds so that both see the same machine load; the load average
and CPU model are printed beside the figures. Usage::

    python bench/bench_minigrid_view.py [--env KeyCorridorS3R3] [--n-envs 8] [--reps 5] [--out FILE]
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np
from stable_baselines3.common.env_util import make_vec_env

from synth.envs.minigrid import EgocentricImage, make_env, make_teacher_env
from synth.envs.minigrid_view import NumpyView
from minigrid.minigrid_env import MiniGridEnv

from _load import cpu_model  # bench/_load.py, beside this script
from _provenance import tee_output


def load() -> str:
    return "load %.2f %.2f %.2f" % os.getloadavg()


class _Constant(EgocentricImage):
    """The teacher's env with a constant observation: what stepping costs without any view."""

    def __init__(self, env):
        super().__init__(env, numpy_view=False)
        image = np.zeros(self.observation_space.shape, np.uint8)
        core = env.unwrapped
        core.gen_obs = lambda: {"image": image.copy(), "direction": core.agent_dir, "mission": core.mission}


def vec(kind: str, env_id: str, n_envs: int):
    def one():
        base = make_env(env_id, max_steps=200)
        if kind == "floor":
            return _Constant(base)
        return EgocentricImage(base, numpy_view=kind == "after")
    return make_vec_env(one, n_envs=n_envs, seed=0)


def builder_rates(env_id: str, states: int, seed: int = 0) -> tuple[float, float]:
    """Views/s of ``MiniGridEnv.gen_obs`` and of ``NumpyView`` on the same ``states`` random states."""
    env = make_teacher_env(env_id, 200)
    core = env.unwrapped
    view = core.__dict__["gen_obs"]
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    t_mg = t_np = 0.0
    for action in rng.integers(0, 7, size=states):
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()
        t0 = time.perf_counter()
        ref = MiniGridEnv.gen_obs(core)["image"]
        t1 = time.perf_counter()
        mine = view.image()
        t2 = time.perf_counter()
        if not np.array_equal(ref, mine):
            raise SystemExit(f"the numpy view differs from gen_obs at a state of {env_id}")
        t_mg, t_np = t_mg + t1 - t0, t_np + t2 - t1
    return states / t_mg, states / t_np


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--env", default="MiniGrid-KeyCorridorS3R3-v0")
    parser.add_argument("--n-envs", type=int, default=8)
    parser.add_argument("--steps", type=int, default=4000, help="env steps per kind per round")
    parser.add_argument("--reps", type=int, default=5, help="interleaved rounds")
    parser.add_argument("--out", default=None, help="also write what is printed to this file")
    args = parser.parse_args()
    with tee_output(args.out):
        print(f"{args.env}, {args.n_envs} envs (DummyVecEnv), random actions, {args.reps} interleaved rounds of "
              f"{args.steps} steps per kind; {cpu_model()}, {os.cpu_count()} CPUs")
        print(f"at start: {load()}")
        kinds = ("before", "after", "floor")
        envs = {k: vec(k, args.env, args.n_envs) for k in kinds}
        obs = {k: e.reset() for k, e in envs.items()}
        if not np.array_equal(obs["before"], obs["after"]):
            raise SystemExit("first observations differ")
        rng = np.random.default_rng(0)
        seconds = {k: [] for k in kinds}
        for rnd in range(args.reps):
            actions = rng.integers(0, 7, size=(args.steps // args.n_envs, args.n_envs))
            outs = {}
            for kind in (kinds if rnd % 2 == 0 else kinds[::-1]):
                env, got = envs[kind], []
                t0 = time.perf_counter()
                for a in actions:
                    got.append(env.step(a)[:3])
                seconds[kind].append(time.perf_counter() - t0)
                outs[kind] = got
            for (o1, r1, d1), (o2, r2, d2) in zip(outs["before"], outs["after"]):
                if not (np.array_equal(o1, o2) and np.array_equal(r1, r2) and np.array_equal(d1, d2)):
                    raise SystemExit("the numpy view's vector env stepped to another outcome than MiniGrid's")
            done = actions.size
            print(f"round {rnd}: " + ", ".join(f"{k} {done / seconds[k][-1]:,.0f} steps/s" for k in kinds)
                  + f"; after/before {seconds['before'][-1] / seconds['after'][-1]:.2f}x; {load()}")
        total = {k: sum(v) for k, v in seconds.items()}
        steps = args.reps * (args.steps // args.n_envs) * args.n_envs
        print(f"\nraw stepping through the wrapper, {steps} steps per kind ({load()}, {cpu_model()}):")
        print(f"  MiniGrid's gen_obs (before): {steps / total['before']:,.0f} steps/s")
        print(f"  numpy view (after, default): {steps / total['after']:,.0f} steps/s  "
              f"= {total['before'] / total['after']:.2f}x before (rounds: "
              + ", ".join(f"{b / a:.2f}" for b, a in zip(seconds["before"], seconds["after"])) + ")")
        print(f"  constant observation (floor): {steps / total['floor']:,.0f} steps/s "
              f"= {total['before'] / total['floor']:.2f}x before")
        mg, mine = builder_rates(args.env, 20000)
        print(f"observation builder alone, 20000 states: gen_obs {mg:,.0f} views/s, NumpyView {mine:,.0f} "
              f"views/s = {mine / mg:.1f}x ({load()})")
        for env in envs.values():
            env.close()


if __name__ == "__main__":
    main()
