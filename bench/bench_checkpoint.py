"""What a route-2 checkpoint costs: its size and the seconds to write it, beside an update's seconds.

Two pools of K units and a router, each with its Adam state after one step (what dominates a
checkpoint: parameters and two moments each):

* BrowserEnv's: the chapter's pixel CNN on 3 x 96 x 96 frames (about 95 MB with Adam);
* MiniGrid's: the MiniGrid CNN, through a real `route` trainer (``_agent``) on KeyCorridorS3R3, its whole
  training state (nets, optimisers, RNGs, the envs in flight) as ``ResumeCallback`` writes it.

Each is written ``--repeats`` times with :func:`synth.artifacts.save_state_dict` (atomic: a temporary
file, fsync, rename), the median printed. An update's wall time on BrowserEnv is not measured here (it
needs Chromium stepping at ~15 steps/s on this machine: reports/hardrouting-browser's "train steps/s");
the printed share is the write time over ``checkpoint_every`` updates of ``--steps-per-update`` steps at
``--env-rate`` steps/s.

    python bench/bench_checkpoint.py [--repeats 5] [--env-rate 15] [--steps-per-update 2048] [--out FILE]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from synth.artifacts import save_state_dict
from synth.nets.policy import PolicyNet, RouterNet
from synth.ppo.pools import RoutedPolicy
from synth.routing.config import RouteConfig
from synth.routing.stage import _agent

from _load import machine  # bench/_load.py, beside this script
from _provenance import tee_output


def pixel_state(k: int) -> dict:
    """Nets and Adam states (after one step) of K pixel-CNN units and a router on BrowserEnv's frames."""
    torch.manual_seed(0)
    shape = (3, 96, 96)
    nets = [PolicyNet("nature", shape, 8) for _ in range(k)] + [RouterNet("nature", shape, k)]
    opts = [torch.optim.Adam(net.parameters(), lr=3e-4, eps=1e-5) for net in nets]
    obs = torch.rand(2, *shape)
    for net, opt in zip(nets, opts):
        net(obs).sum().backward()
        opt.step()
    return {"nets": [net.state_dict() for net in nets], "optimizers": [opt.state_dict() for opt in opts]}


def minigrid_state(k: int) -> tuple[dict, float]:
    """A real MiniGrid `route` trainer's training state after one update, as its checkpoint holds it, and
    that update's seconds."""
    cfg = RouteConfig(method="hard", env_id="MiniGrid-KeyCorridorS3R3-v0", k=k, t_max=200, eval_episodes=0)
    torch.manual_seed(0)
    router, units = RouterNet("cnn", (7, 7, 3), k), [PolicyNet("cnn", (7, 7, 3), 7) for _ in range(k)]
    meta = {"env_id": cfg.env_id, "t_max": cfg.t_max}
    agent = _agent(cfg, RoutedPolicy(router, units, "hard", cfg.horizon, None, meta), meta)
    agent.learn(cfg.n_envs * cfg.n_steps)  # the first update: set-up
    t0 = time.perf_counter()
    agent.learn(cfg.n_envs * cfg.n_steps)
    update_s = time.perf_counter() - t0
    state = {"trainer": agent.training_state(), "extra": {"last": {}, "wall_s": 0.0}}
    agent.close()
    return state, update_s


def write_time(state: dict, repeats: int) -> tuple[float, int]:
    """Median seconds of an atomic write of ``state``, and the file's bytes."""
    times = []
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "state.pt"
        for _ in range(repeats):
            t0 = time.perf_counter()
            save_state_dict(path, state)
            times.append(time.perf_counter() - t0)
        return float(np.median(times)), path.stat().st_size


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--k", type=int, default=6)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--env-rate", type=float, default=15.0, help="BrowserEnv training steps/s")
    parser.add_argument("--steps-per-update", type=int, default=2048, help="the chapter's 8 x 256")
    parser.add_argument("--out", help="also write the output to this file, with its provenance beside it")
    args = parser.parse_args()
    with tee_output(args.out):
        torch.set_num_threads(1)
        print(machine(0))
        browser_update = args.steps_per_update / args.env_rate
        minigrid, minigrid_update = minigrid_state(args.k)
        for name, state, update_s, how in (
                ("BrowserEnv pool (pixel CNN, 3x96x96)", pixel_state(args.k), browser_update,
                 f"{args.steps_per_update} steps per update at {args.env_rate:g} steps/s"),
                ("MiniGrid route trainer (KeyCorridorS3R3)", minigrid, minigrid_update, "one update measured")):
            seconds, size = write_time(state, args.repeats)
            print(f"{name:<42} K={args.k}: {size / 1e6:7.1f} MB, written in {seconds:.3f} s (median of {args.repeats})")
            for every in (1, 2, 5):
                print(f"  checkpoint_every={every}: {100 * seconds / (every * update_s):.2f}% of training time "
                      f"(an update {update_s:.1f} s: {how})")


if __name__ == "__main__":
    main()
