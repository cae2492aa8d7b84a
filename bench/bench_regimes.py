"""Benchmark of the regimes core path on KeyCorridor-shaped synthetic saliency.

Measures, in one run on this machine:

1. the whole core path (PCA keeping 95% + K-means for K in 2..6 + silhouette on the documented
   sample + K selection + per-episode smoothing) on ~80k frames of 7x7x3 saliency maps;
2. KMeans (Lloyd) against MiniBatchKMeans for the same sweep: time, inertia, label agreement;
3. the silhouette on a seeded sample against the full computation on a smaller N, for
   several sample sizes and seeds (absolute error);
4. for reference, the HMM (K=2) and random baselines on the same frames.

Run: ``python bench/bench_regimes.py`` (about a minute on 2 cores); ``--quick`` for a smoke run;
``--out FILE`` also writes the output to FILE with its provenance beside it.
The data are synthetic: 5 regimes with Table 5.3's uneven shares, laid out as multi-step
segments inside episodes of up to 200 steps, each regime a spatial attention pattern on the
7x7 grid (per-frame normalised, non-negative), with frame-level noise and 5% flicker.
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np
from sklearn.cluster import KMeans, MiniBatchKMeans
from sklearn.metrics import adjusted_rand_score
from threadpoolctl import threadpool_limits

from synth.regimes import RegimesConfig, discover_regimes
from synth.regimes.baselines import hmm_segment, random_labels
from synth.regimes.clustering import select_k, silhouettes
from synth.regimes.episodes import episode_starts_from_lengths
from synth.regimes.features import fit_pca
from synth.regimes.smoothing import smooth_labels
from synth.regimes.stats import segment_stats

from _provenance import tee_output  # bench/_provenance.py, beside this script

SHARES = np.array([10.4, 50.8, 11.0, 24.7, 3.0])
SHARES = SHARES / SHARES.sum()  # Table 5.3 (its shares sum to 99.9%)


def keycorridor_like(n_frames: int, seed: int = 0, noise: float = 0.035) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Synthetic (N, 7, 7, 3) saliency maps, episode starts and the planted regime of each frame."""
    rng = np.random.default_rng(seed)
    ends = np.cumsum(rng.integers(40, 201, size=n_frames // 40 + 1))
    ends = np.append(ends[ends < n_frames], n_frames)
    lengths = np.diff(np.concatenate([[0], ends]))
    # Regime sequence: segments of geometric length (mean 25), regimes drawn with Table 5.3's shares.
    truth = np.empty(n_frames, dtype=np.int64)
    t = 0
    for length in lengths:
        end = t + length
        while t < end:
            seg = min(end - t, 3 + int(rng.geometric(1 / 23)))
            truth[t : t + seg] = rng.choice(5, p=SHARES)
            t += seg
    # Each regime attends to a blob on the grid with its own width and channel mix; per frame the
    # blob moves (+-0.6 cells) and scales, and gradient noise sits on every input component.
    yy, xx = np.mgrid[0:7, 0:7]
    centres = rng.uniform(0, 6, size=(5, 2))
    widths = rng.uniform(0.8, 2.0, size=5)
    mixes = rng.dirichlet(np.ones(3), size=5)
    shown = np.where(rng.random(n_frames) < 0.05, rng.integers(0, 5, n_frames), truth)
    c = centres[shown] + rng.normal(0.0, 0.6, size=(n_frames, 2))
    w = widths[shown][:, None, None]
    blob = np.exp(-((yy[None] - c[:, 0, None, None]) ** 2 + (xx[None] - c[:, 1, None, None]) ** 2) / (2 * w**2))
    maps = blob[..., None] * mixes[shown][:, None, None, :] * rng.uniform(0.6, 1.4, size=(n_frames, 1, 1, 1))
    maps = np.abs(maps + rng.normal(0.0, noise, size=maps.shape))
    maps /= maps.reshape(n_frames, -1).max(axis=1)[:, None, None, None]  # per-frame Norm
    return maps.astype(np.float32), episode_starts_from_lengths(lengths), truth


def timed(fn, *args, **kwargs):
    start = time.perf_counter()
    out = fn(*args, **kwargs)
    return out, time.perf_counter() - start


def kmeans_fits(embedding: np.ndarray, ks, seed: int, n_init: int) -> list[KMeans]:
    """The K-means part of ``kmeans_sweep``, alone, to time it apart from the silhouettes."""
    return [KMeans(n_clusters=k, n_init=n_init, random_state=seed).fit(embedding) for k in ks]


def minibatch_sweep(embedding: np.ndarray, ks, seed: int, n_init: int) -> tuple[list[np.ndarray], list[float]]:
    labels, inertia = [], []
    for k in ks:
        model = MiniBatchKMeans(n_clusters=k, n_init=n_init, random_state=seed, batch_size=4096).fit(embedding)
        labels.append(model.labels_)
        # Inertia of the final centres on all frames, comparable with KMeans.inertia_.
        inertia.append(float(-model.score(embedding)))
    return labels, inertia


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=80_000)
    parser.add_argument("--full-n", type=int, default=10_000, help="N of the full-silhouette comparison")
    parser.add_argument("--quick", action="store_true", help="small sizes, for a smoke run")
    parser.add_argument("--out", help="also write the output to this file, with its provenance "
                        "(command, commit, packages, machine, date) in OUT.provenance.json beside it")
    args = parser.parse_args()
    with tee_output(args.out):
        if args.quick:
            args.frames, args.full_n = 8_000, 2_000

        config = RegimesConfig()
        print(f"machine: {platform.machine()}, {os.cpu_count()} CPUs visible, load average {os.getloadavg()[0]:.2f} "
              "(other jobs share these cores)")
        print(f"config: ks={config.ks} n_init={config.n_init} silhouette_sample={config.silhouette_sample} "
              f"W={config.window} L_min={config.min_len} pca_variance={config.pca_variance}")

        (maps, starts, truth), t_data = timed(keycorridor_like, args.frames, 0)
        print(f"data: {maps.shape} float32, {int(starts.sum())} episodes, generated in {t_data:.1f} s")

        # 1. The whole core path, piece by piece, then end to end through discover_regimes; with the
        # libraries' default threads (2 here) and with one thread (oversubscribed cores make OpenMP
        # spin, so one thread can be the faster on a busy machine).
        print(f"\n[1] core path on N={len(maps)} (D=147), seconds")
        print("  threads   PCA   KMeans K=2..6  silhouettes  smoothing   total (discover_regimes)")
        for threads in (None, 1):
            with threadpool_limits(limits=threads):
                (embedding, pca), t_pca = timed(fit_pca, maps, config.pca_variance, config.seed)
                fits, t_km = timed(kmeans_fits, embedding, config.ks, config.seed, config.n_init)
                scored, t_sil = timed(
                    silhouettes, embedding, [f.labels_ for f in fits], sample_size=config.silhouette_sample,
                    seed=config.seed, ks=config.ks,
                )
                k = select_k(config.ks, [score for score, _ in scored])
                _, t_smooth = timed(smooth_labels, fits[config.ks.index(k)].labels_, starts, config.window, config.min_len)
                result, t_total = timed(discover_regimes, maps, starts, config, threads=threads)
            name = "default" if threads is None else str(threads)
            print(f"  {name:8s} {t_pca:5.2f}   {t_km:8.2f}       {t_sil:8.2f}    {t_smooth:8.3f}   {t_total:8.2f}")
        sweep = result.sweep
        print(f"  PCA kept {embedding.shape[1]} components ({pca.explained_variance_ratio_.sum():.3f} of variance)")
        print("  K   silhouette  inertia")
        for i, kk in enumerate(sweep.ks):
            print(f"  {kk}   {sweep.silhouette[i]:.3f}       {sweep.inertia[i]:.4g}")
        print(f"  selected K = {result.selected_k} (planted 5); ARI vs planted: raw "
              f"{adjusted_rand_score(truth, result.raw_labels):.3f}, smoothed {adjusted_rand_score(truth, result.labels):.3f}")
        raw_stats, smooth_stats = segment_stats(result.raw_labels, starts), segment_stats(result.labels, starts)
        print(f"  mean segment length raw {raw_stats.mean_segment_length:.1f} -> smoothed "
              f"{smooth_stats.mean_segment_length:.1f}; switches/100 steps raw {raw_stats.switches_per_100_steps:.1f} "
              f"-> smoothed {smooth_stats.switches_per_100_steps:.1f}")

        # Sections 2-4 run on one thread: on these shared cores it is the faster and the steadier.
        limit = threadpool_limits(limits=1)

        # 2. KMeans against MiniBatchKMeans, and KMeans restarts, on the same embedding.
        print(f"\n[2] KMeans (Lloyd) vs MiniBatchKMeans (batch 4096), K=2..6, n_init={config.n_init}")
        mb, t_mb = timed(minibatch_sweep, embedding, config.ks, config.seed, config.n_init)
        _, t_km = timed(kmeans_fits, embedding, config.ks, config.seed, config.n_init)
        print(f"  time: KMeans {t_km:.2f} s, MiniBatchKMeans {t_mb:.2f} s (KMeans/MiniBatch {t_km / t_mb:.2f}x)")
        for i, kk in enumerate(config.ks):
            print(f"  K={kk}: inertia MiniBatch/KMeans {mb[1][i] / sweep.inertia[i]:.4f}, "
                  f"ARI(KMeans, MiniBatch) {adjusted_rand_score(sweep.labels[i], mb[0][i]):.3f}")
        one, t_one = timed(kmeans_fits, embedding, config.ks, config.seed, 1)
        spread = []
        for kk in config.ks:
            inertias = [kmeans_fits(embedding, (kk,), seed, 1)[0].inertia_ for seed in range(4)]
            spread.append(max(inertias) / min(inertias))
        print(f"  n_init=1: {t_one:.2f} s; worst/best inertia over 4 seeds per K: "
              + ", ".join(f"K={kk} {r:.3f}" for kk, r in zip(config.ks, spread)))

        # 3. Silhouette on a sample against the full computation on a smaller N.
        rng = np.random.default_rng(1)
        labelings = list(sweep.labels)
        for full_n, sizes in ((args.full_n, (1_000, 2_000, 5_000)), (2 * config.silhouette_sample, (config.silhouette_sample,))):
            full_n = min(full_n, len(maps))
            sizes = [s for s in sizes if s < full_n]
            if not sizes:
                continue
            subset = np.sort(rng.choice(len(maps), size=full_n, replace=False))
            sub_emb, sub_labels = embedding[subset], [labels[subset] for labels in labelings]
            full, t_full = timed(silhouettes, sub_emb, sub_labels, sample_size=full_n, ks=config.ks)
            print(f"\n[3] silhouette on a sample vs full on N={full_n} (5 K in one pass: full {t_full:.2f} s)")
            print("  full per K: " + ", ".join(f"K={kk} {f[0]:.4f}" for kk, f in zip(config.ks, full)))
            for size in sizes:
                errors, t_sample = [], 0.0
                for seed in range(3):
                    approx, dt = timed(silhouettes, sub_emb, sub_labels, sample_size=size, seed=seed, ks=config.ks)
                    errors += [abs(a[0] - f[0]) for a, f in zip(approx, full)]
                    t_sample += dt / 3
                print(f"  sample {size:6d}: {t_sample:.2f} s for 5 K, |error| mean {np.mean(errors):.4f}, "
                      f"max {np.max(errors):.4f} (5 K x 3 seeds)")

        # 4. The baselines on the same frames.
        (_, _), t_hmm = timed(hmm_segment, embedding, starts, 2, seed=0, n_iter=config.hmm_iter)
        _, t_rand = timed(random_labels, starts, 5, seed=0)
        print(f"\n[4] baselines: HMM K=2 ({config.hmm_iter} EM iterations max) {t_hmm:.2f} s; random K=5 {t_rand:.3f} s")
        limit.restore_original_limits()
        print(f"load average at the end {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
