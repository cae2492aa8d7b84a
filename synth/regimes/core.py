"""The whole regime-discovery path of Section 5.6, as the stage calls it: :func:`discover_regimes`.

Embed the features (:mod:`synth.regimes.features`), cluster over K (:mod:`synth.regimes.clustering`)
or run a baseline (:mod:`synth.regimes.baselines`), then smooth per episode
(:mod:`synth.regimes.smoothing`); arrays follow the conventions of :mod:`synth.regimes.episodes`.
Like those modules, nothing here reads files, prints or keeps global state.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from synth.regimes.baselines import hmm_segment, random_labels
from synth.regimes.clustering import KMeansSweep, kmeans_sweep, select_k, silhouette
from synth.regimes.features import fit_pca
from synth.regimes.smoothing import smooth_labels

if TYPE_CHECKING:
    from synth.regimes.config import RegimesConfig


@dataclass(frozen=True)
class Regimes:
    """Everything the ``regimes`` stage stores, computed from features and episode structure."""

    k: int
    """K of the labels (forced ``k``, else the silhouette-selected K)."""
    selected_k: int | None
    """Silhouette-selected K of the K-means sweep (None for the HMM and random baselines)."""
    raw_labels: np.ndarray
    """``(N,)`` int64 labels before smoothing (z_t)."""
    labels: np.ndarray
    """``(N,)`` int64 labels after smoothing (z-bar_t); equal to ``raw_labels`` with smoothing off."""
    silhouette: float
    """Silhouette of ``raw_labels`` in the embedding (NaN for the random baseline)."""
    silhouette_per_regime: np.ndarray
    """``(k,)`` per-regime silhouette of ``raw_labels`` (NaN for the random baseline)."""
    embedding: np.ndarray | None
    """``(N, C)`` PCA embedding (None for the random baseline)."""
    explained_variance_ratio: np.ndarray | None
    """``(C,)`` variance fraction of each kept component (None for the random baseline)."""
    sweep: KMeansSweep | None
    """The K-means sweep (None for the HMM and random baselines)."""


def discover_regimes(
    features: np.ndarray | None,
    episode_starts: np.ndarray,
    config: RegimesConfig,
    *,
    threads: int | None = None,
) -> Regimes:
    """Run the regime-discovery maths for one config: embed, cluster (or HMM, or random), smooth.

    - ``feature='random'``: :func:`random_labels` with ``config.k``; ``features`` is ignored.
    - ``method='kmeans'``: :func:`fit_pca`, :func:`kmeans_sweep` over ``config.ks_to_fit``,
      K = ``config.k`` if forced else :func:`select_k`.
    - ``method='hmm'``: :func:`fit_pca`, :func:`hmm_segment` with ``config.k`` states.

    Then, if ``config.smoothing``, :func:`smooth_labels` with ``config.window`` and
    ``config.min_len``.

    Args:
        features: ``(N, ...)`` per-frame features (None for the random baseline).
        episode_starts: ``(N,)``, true at the first frame of each episode.
        config: The stage config.
        threads: Cap on BLAS/OpenMP threads while computing (``threadpoolctl``); None keeps
            the libraries' defaults. A runtime setting, not part of the config: labels do not
            depend on it (inertia can differ in its last digits). On cores shared with other
            jobs, 1 is several times faster than oversubscribed OpenMP (see docs/REGIMES.md).
    """
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=threads):
        return _discover_regimes(features, episode_starts, config)


def _discover_regimes(features: np.ndarray | None, episode_starts: np.ndarray, config: RegimesConfig) -> Regimes:
    starts_mask = np.asarray(episode_starts)
    if config.feature == "random":
        k = int(config.k)  # the config guarantees k is set for the random baseline
        raw = random_labels(
            starts_mask,
            k,
            seed=config.seed,
            mode=config.random_mode,
            segment_mean=config.random_segment_mean,
            segment_min=config.random_segment_min,
        )
        embedding = explained = sweep = None
        selected_k = None
        score, per_regime = float("nan"), np.full(k, np.nan)
    else:
        if features is None or len(features) != len(starts_mask):
            got = "None" if features is None else f"{len(features)} frames"
            raise ValueError(f"expected features for the {len(starts_mask)} frames of episode_starts, got {got}")
        embedding, pca = fit_pca(features, config.pca_variance, config.seed)
        explained = pca.explained_variance_ratio_
        if config.method == "hmm":
            k = int(config.k)
            raw, _ = hmm_segment(embedding, starts_mask, k, seed=config.seed, n_iter=config.hmm_iter)
            sweep, selected_k = None, None
            score, per_regime = silhouette(
                embedding, raw, sample_size=config.silhouette_sample, seed=config.seed, k=k
            )
        else:
            sweep = kmeans_sweep(
                embedding,
                config.ks_to_fit,
                seed=config.seed,
                n_init=config.n_init,
                silhouette_sample=config.silhouette_sample,
            )
            scored = [sweep.index(k) for k in config.ks]
            selected_k = select_k(config.ks, sweep.silhouette[scored])
            k = config.k if config.k is not None else selected_k
            raw = sweep.labels_for(k)
            score = float(sweep.silhouette[sweep.index(k)])
            per_regime = sweep.silhouette_per_regime[sweep.index(k)]
    labels = smooth_labels(raw, starts_mask, config.window, config.min_len) if config.smoothing else raw.copy()
    return Regimes(
        k=k,
        selected_k=selected_k,
        raw_labels=raw,
        labels=labels,
        silhouette=score,
        silhouette_per_regime=per_regime,
        embedding=embedding,
        explained_variance_ratio=explained,
        sweep=sweep,
    )
