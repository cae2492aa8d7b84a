"""Regime discovery (Section 5.6): features -> PCA -> K-means over K (or HMM, or random) ->
per-episode smoothing. The maths lives in :mod:`synth.regimes.core`, the config in
:mod:`synth.regimes.config`.
"""

from synth.regimes.config import RegimesConfig
from synth.regimes.core import (
    KMeansSweep,
    Regimes,
    SegmentStats,
    discover_regimes,
    episode_lengths,
    episode_slices,
    episode_starts_from_lengths,
    fit_pca,
    flatten_features,
    hmm_segment,
    kmeans_sweep,
    majority_filter,
    merge_short_segments,
    random_labels,
    regime_table,
    segment_stats,
    segments,
    select_k,
    silhouette,
    silhouette_sample_indices,
    silhouettes,
    smooth_labels,
)

__all__ = [
    "KMeansSweep",
    "Regimes",
    "RegimesConfig",
    "SegmentStats",
    "discover_regimes",
    "episode_lengths",
    "episode_slices",
    "episode_starts_from_lengths",
    "fit_pca",
    "flatten_features",
    "hmm_segment",
    "kmeans_sweep",
    "majority_filter",
    "merge_short_segments",
    "random_labels",
    "regime_table",
    "segment_stats",
    "segments",
    "select_k",
    "silhouette",
    "silhouette_sample_indices",
    "silhouettes",
    "smooth_labels",
]
