"""Regime discovery (Section 5.6): features -> PCA -> K-means over K (or HMM, or random) ->
per-episode smoothing. One module per step: :mod:`synth.regimes.features` (flattening, PCA),
:mod:`synth.regimes.clustering` (K-means sweep, silhouettes, choice of K),
:mod:`synth.regimes.baselines` (HMM, random labels), :mod:`synth.regimes.smoothing` (majority
filter, short-segment merging), :mod:`synth.regimes.stats` (segment statistics, the regime table),
on the episode layout of :mod:`synth.regimes.episodes`; :mod:`synth.regimes.core` runs the whole
path (:func:`discover_regimes`), :mod:`synth.regimes.config` holds its config.
"""

from synth.regimes.baselines import hmm_segment, random_labels
from synth.regimes.clustering import (
    KMeansSweep,
    kmeans_sweep,
    select_k,
    silhouette,
    silhouette_sample_indices,
    silhouettes,
)
from synth.regimes.config import RegimesConfig
from synth.regimes.core import Regimes, discover_regimes
from synth.regimes.episodes import episode_lengths, episode_slices, episode_starts_from_lengths, segments
from synth.regimes.features import fit_pca, flatten_features
from synth.regimes.smoothing import majority_filter, merge_short_segments, smooth_labels
from synth.regimes.stats import SegmentStats, regime_table, segment_stats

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
