"""What the numerics profile costs kernel by kernel: the graph trainers' float32 kernels timed natively and
under a profile, in fresh processes, rounds interleaved, the ratios taken per round.

Each worker process is started with the profile applied before torch loads (as a stage is) or with nothing
set (``native``: each library's own choice on this CPU), one torch thread, and times forward + backward of:

* ``linear``: a unit's fully connected layer on a fine-tuning minibatch (170 x 800 -> 64; MKL's GEMM);
* ``bmm``: that layer for 7 blocks of 32 rows as one batched matmul (hard routing's stacked update);
* ``conv``: a unit's two 2x2 convolutions on 224 rows of MiniGrid's 7x7x3 view (oneDNN);
* ``grouped conv``: the same for 7 blocks of 32 rows as grouped convolutions (the stacked update).

    python bench/bench_profile_kernels.py [--profile avx2] [--reps 3] [--out FILE]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys

from synth import numerics  # loads neither numpy nor torch: the worker applies its profile first

from _load import machine  # bench/_load.py, beside this script
from _provenance import tee_output

KERNELS = ("linear", "bmm", "conv", "grouped conv")


def worker(profile: str, iters: int) -> None:
    """Print one JSON line: each kernel's microseconds per forward + backward."""
    if profile != "native":
        numerics.apply(profile)
    import time

    import torch
    import torch.nn.functional as F

    torch.set_num_threads(1)
    torch.manual_seed(0)
    k, rows = 7, 32
    a = torch.randn(170, 800)
    wl = torch.randn(64, 800, requires_grad=True)
    h = torch.randn(k, rows, 800)
    wb = torch.randn(k, 800, 64, requires_grad=True)
    x = torch.randint(0, 10, (k * rows, 3, 7, 7)).float()
    w1, w2 = torch.randn(16, 3, 2, 2, requires_grad=True), torch.randn(32, 16, 2, 2, requires_grad=True)
    xg = torch.randint(0, 10, (rows, k * 3, 7, 7)).float()
    g1, g2 = torch.randn(k * 16, 3, 2, 2, requires_grad=True), torch.randn(k * 32, 16, 2, 2, requires_grad=True)
    bodies = {"linear": lambda: F.linear(a, wl), "bmm": lambda: torch.bmm(h, wb),
              "conv": lambda: F.conv2d(F.relu(F.conv2d(x, w1)), w2),
              "grouped conv": lambda: F.conv2d(F.relu(F.conv2d(xg, g1, groups=k)), g2, groups=k)}
    out = {}
    for name, body in bodies.items():
        for _ in range(20):
            body().sum().backward()
        t0 = time.perf_counter()
        for _ in range(iters):
            body().sum().backward()
        out[name] = (time.perf_counter() - t0) / iters * 1e6
    print(json.dumps(out))


def measure(profile: str, iters: int, against: str) -> dict[str, float]:
    """One worker's timings, in a process whose environment holds none of the profiles' variables (the worker
    applies ``profile`` itself, or nothing for ``native``: one torch thread either way)."""
    env = {var: value for var, value in os.environ.items()
           if var != numerics.PROFILE_VAR and var not in numerics.get_profile(against).environment()}
    done = subprocess.run([sys.executable, __file__, "--worker", profile, "--iters", str(iters)], env=env,
                          capture_output=True, text=True, check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--profile", default="avx2", help="the profile against native")
    parser.add_argument("--reps", type=int, default=3, help="interleaved rounds")
    parser.add_argument("--iters", type=int, default=400, help="forward + backward calls per kernel and round")
    parser.add_argument("--worker", help=argparse.SUPPRESS)
    parser.add_argument("--out", help="also write the output to this file, with its provenance beside it")
    args = parser.parse_args()
    if args.worker:
        worker(args.worker, args.iters)
        return
    import numpy as np

    with tee_output(args.out):
        print(machine(0))
        rounds = [{name: measure(name, args.iters, args.profile) for name in ("native", args.profile)}
                  for _ in range(args.reps)]
        print(f"forward + backward, one torch thread, {args.iters} calls per kernel, median of {args.reps} "
              f"interleaved rounds (fresh processes); load average (1 min) {os.getloadavg()[0]:.2f} at the end")
        for kernel in KERNELS:
            native = np.median([r["native"][kernel] for r in rounds])
            profiled = np.median([r[args.profile][kernel] for r in rounds])
            ratio = np.median([r[args.profile][kernel] / r["native"][kernel] for r in rounds])
            print(f"{kernel:<14} native {native:7.0f} us   {args.profile} {profiled:7.0f} us   {ratio:4.2f}x native")


if __name__ == "__main__":
    main()
