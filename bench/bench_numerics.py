"""Which numeric knobs change the bytes, and what the numerics profile costs, side by side in one run.

Each variant runs in a fresh process whose environment selects the libraries' code paths before
numpy and torch load, and computes two things whose bytes it hashes:

* **train**: SB3 PPO (bit-identical to the teacher's own PPO) with the paper's CNN on
  KeyCorridorS3R1, the quick teacher's settings (8 envs x 512 steps, 4 epochs, batch 256,
  ent 0.01), one torch thread, ``--steps`` env steps from seed 0; the hash is over the final
  parameters. Its wall time is the profile's cost.
* **cluster**: the regimes stage's maths on fixed data (PCA to 95% variance, K-means K=4 with
  10 restarts on 4,000 x 96 float32 rows): the hash is over the PCA components and the labels.

Variants: ``native`` (nothing set: each library's own choice on this CPU), each knob alone
(ATen's dispatch, oneDNN's ISA, MKL's CNR branch, OpenBLAS's core type, numpy's own SIMD dispatch,
two threads), and the
``avx2`` and ``baseline`` profiles of :mod:`synth.numerics`. A variant whose hash differs from
``native``'s changes the numbers on this machine; rounds are interleaved so that load drifts hit
every variant alike. Usage::

    python bench/bench_numerics.py [--steps 16384] [--reps 2] [--out reports/numerics/bench_numerics.txt]
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
import sys
import time

KNOBS = ("ATEN_CPU_CAPABILITY", "ONEDNN_MAX_CPU_ISA", "MKL_CBWR", "OPENBLAS_CORETYPE", "OMP_NUM_THREADS",
         "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS", "SYNTH_NUMERICS", "NPY_DISABLE_CPU_FEATURES")
#: numpy's own SIMD dispatch above AVX2 (numpy 2.4's groups), which no profile variable selects
NPY_AVX512 = {"NPY_DISABLE_CPU_FEATURES": "X86_V4 AVX512_ICL AVX512_SPR"}
ONE_THREAD = {"OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}
#: label -> (environment of the worker, torch threads, profile to apply in the worker or None)
VARIANTS = {
    "native (nothing set)": ({**ONE_THREAD}, 1, None),
    "ATEN_CPU_CAPABILITY=default": ({**ONE_THREAD, "ATEN_CPU_CAPABILITY": "default"}, 1, None),
    "ATEN_CPU_CAPABILITY=avx2": ({**ONE_THREAD, "ATEN_CPU_CAPABILITY": "avx2"}, 1, None),
    "ONEDNN_MAX_CPU_ISA=SSE41": ({**ONE_THREAD, "ONEDNN_MAX_CPU_ISA": "SSE41"}, 1, None),
    "ONEDNN_MAX_CPU_ISA=AVX2": ({**ONE_THREAD, "ONEDNN_MAX_CPU_ISA": "AVX2"}, 1, None),
    "MKL_CBWR=COMPATIBLE": ({**ONE_THREAD, "MKL_CBWR": "COMPATIBLE"}, 1, None),
    "MKL_CBWR=AVX2,STRICT": ({**ONE_THREAD, "MKL_CBWR": "AVX2,STRICT"}, 1, None),
    "OPENBLAS_CORETYPE=Nehalem": ({**ONE_THREAD, "OPENBLAS_CORETYPE": "Nehalem"}, 1, None),
    "numpy without AVX-512 (NPY_DISABLE_CPU_FEATURES)": ({**ONE_THREAD, **NPY_AVX512}, 1, None),
    "two threads (OMP/MKL/OpenBLAS, torch)": ({"OMP_NUM_THREADS": "2", "MKL_NUM_THREADS": "2",
                                              "OPENBLAS_NUM_THREADS": "2"}, 2, None),
    "profile avx2": ({}, 1, "avx2"),
    "profile avx2, numpy without AVX-512": ({**NPY_AVX512}, 1, "avx2"),
    "profile baseline": ({}, 1, "baseline"),
}


def _digest(*arrays) -> str:
    h = hashlib.sha256()
    for a in arrays:
        h.update(a.tobytes())
    return h.hexdigest()[:12]


def worker(steps: int, threads: int, profile: str | None) -> dict:
    """One variant, in this (fresh) process: train and cluster, return hashes and wall times."""
    if profile:
        from synth import numerics

        numerics.apply(profile)
    import numpy as np
    import torch
    from sklearn.cluster import KMeans
    from sklearn.decomposition import PCA
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env

    from synth.envs.minigrid import make_teacher_env
    from synth.teacher.core import policy_kwargs

    torch.set_num_threads(threads)
    env = make_vec_env(make_teacher_env, n_envs=8, seed=0,
                       env_kwargs={"env_id": "MiniGrid-KeyCorridorS3R1-v0", "t_max": 200})
    model = PPO("MlpPolicy", env, n_steps=512, batch_size=256, n_epochs=4, ent_coef=0.01,
                policy_kwargs=policy_kwargs("cnn"), seed=0, device="cpu", verbose=0)
    t0 = time.perf_counter()
    model.learn(steps)
    train_s = time.perf_counter() - t0
    params = [p.detach().numpy() for p in model.policy.parameters()]
    rng = np.random.default_rng(0)
    data = (rng.standard_normal((4000, 96)) @ rng.standard_normal((96, 96))).astype(np.float32)
    t0 = time.perf_counter()
    pca = PCA(n_components=0.95, svd_solver="full").fit(data)
    labels = KMeans(4, n_init=10, random_state=0).fit_predict(pca.transform(data))
    cluster_s = time.perf_counter() - t0
    return {"train": _digest(*params), "cluster": _digest(pca.components_, labels.astype(np.int64)),
            "train_s": train_s, "cluster_s": cluster_s,
            "aten": torch.backends.cpu.get_cpu_capability()}


def _run_variant(label: str, steps: int) -> dict:
    env_vars, threads, profile = VARIANTS[label]
    env = {k: v for k, v in os.environ.items() if k not in KNOBS}
    env.update(env_vars)
    cmd = [sys.executable, __file__, "--worker", label, "--steps", str(steps)]
    out = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True, timeout=1800)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--steps", type=int, default=16384)
    parser.add_argument("--reps", type=int, default=2)
    parser.add_argument("--only", nargs="*", help="variant labels to run (default: all)")
    parser.add_argument("--out", help="also write the table to this file (with its provenance beside it)")
    parser.add_argument("--worker", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        _, threads, profile = VARIANTS[args.worker]
        print(json.dumps(worker(args.steps, threads, profile)))
        return
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    from _provenance import tee_output

    labels = args.only or list(VARIANTS)
    with tee_output(args.out):
        results: dict[str, list[dict]] = {label: [] for label in labels}
        for _ in range(args.reps):  # interleaved: every variant once per round
            for label in labels:
                results[label].append(_run_variant(label, args.steps))
        base = results[labels[0]][0]
        base_s = sorted(r["train_s"] for r in results[labels[0]])[len(results[labels[0]]) // 2]
        print(f"PPO {args.steps} steps (KeyCorridorS3R1, quick teacher settings) and PCA + K-means, {args.reps} "
              f"interleaved rounds, medians; hashes compared with `{labels[0]}`; load {os.getloadavg()[0]:.2f}\n")
        print(f"| variant | torch kernels | train hash | same bytes | cluster hash | same bytes | train (s) | "
              f"of {labels[0].split(' ')[0]} | cluster (s) |")
        print("|---|---|---|---|---|---|---|---|---|")
        for label in labels:
            rows = results[label]
            train_s = sorted(r["train_s"] for r in rows)[len(rows) // 2]
            cluster_s = sorted(r["cluster_s"] for r in rows)[len(rows) // 2]
            stable = len({r["train"] for r in rows}) == 1 and len({r["cluster"] for r in rows}) == 1
            first = rows[0]
            print(f"| {label} | {first['aten']} | {first['train']}{'' if stable else ' (varies!)'} | "
                  f"{'yes' if first['train'] == base['train'] else 'no'} | {first['cluster']} | "
                  f"{'yes' if first['cluster'] == base['cluster'] else 'no'} | {train_s:.1f} | "
                  f"{train_s / base_s:.2f}x | {cluster_s:.2f} |")


if __name__ == "__main__":
    main()
