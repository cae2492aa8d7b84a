"""What a labelling shows: segment statistics (Fig. 5.11's numbers) and the per-regime table (Table 5.3).

Both take any labelling (raw or smoothed, clustering or baseline) in the conventions of
:mod:`synth.regimes.episodes`. The measured per-regime descriptors of the rollouts (actions, key
and door visibility) are not here: MiniGrid's are :func:`synth.envs.minigrid.regime_descriptors`,
BrowserEnv's :mod:`synth.regimes.browser`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from synth.regimes.episodes import _check_labels, _episode_start_indices, segments


@dataclass(frozen=True)
class SegmentStats:
    """Temporal coherence of a labelling (Fig. 5.11's numbers)."""

    n_frames: int
    """Frames N."""
    n_episodes: int
    """Episodes."""
    n_segments: int
    """Segments (maximal equal-label runs inside an episode)."""
    mean_segment_length: float
    """Mean segment length in frames: ``n_frames / n_segments``."""
    switches_per_100_steps: float
    """Label changes inside episodes per 100 frames: ``100 * (n_segments - n_episodes) / n_frames``
    (an episode boundary is not a switch)."""


def segment_stats(labels: np.ndarray, episode_starts: np.ndarray) -> SegmentStats:
    """Mean segment length and switches per 100 steps, segments never crossing episodes.

    >>> stats = segment_stats(np.array([0, 0, 1, 1, 0, 0, 0, 0]), np.array([1, 0, 0, 0, 1, 0, 0, 0]))
    >>> stats.n_segments, stats.mean_segment_length, stats.switches_per_100_steps
    (3, 2.6666666666666665, 12.5)
    """
    _, starts_mask = _check_labels(labels, episode_starts)
    n = len(starts_mask)
    if n == 0:
        raise ValueError("expected at least one frame, got an empty labelling")
    n_segments = len(segments(labels, starts_mask)[0])
    n_episodes = len(_episode_start_indices(starts_mask))
    return SegmentStats(
        n_frames=n,
        n_episodes=n_episodes,
        n_segments=n_segments,
        mean_segment_length=n / n_segments,
        switches_per_100_steps=100.0 * (n_segments - n_episodes) / n,
    )


def regime_table(
    labels: np.ndarray,
    k: int,
    silhouette_per_regime: np.ndarray | None = None,
) -> list[dict[str, float | int]]:
    """Rows of a Table 5.3 analogue: per regime, its frames and share of all frames.

    Args:
        labels: ``(N,)`` labels in ``0..k-1`` (usually the smoothed ones, which define the
            specialists' datasets D_k and the router's targets).
        k: Number of regimes; a regime with no frame still gets a row.
        silhouette_per_regime: Optional ``(k,)`` per-regime silhouette to add as a column.

    Returns:
        One dict per regime, ``regime`` 0-based: ``{"regime", "frames", "share_pct"[, "silhouette"]}``.

    >>> regime_table(np.array([0, 0, 0, 1]), 2)
    [{'regime': 0, 'frames': 3, 'share_pct': 75.0}, {'regime': 1, 'frames': 1, 'share_pct': 25.0}]
    """
    labels = np.asarray(labels)
    if labels.ndim != 1 or len(labels) == 0 or not np.issubdtype(labels.dtype, np.integer):
        raise ValueError(f"expected non-empty 1-D integer labels, got {labels.dtype} array of shape {labels.shape}")
    if labels.min() < 0 or labels.max() >= k:
        raise ValueError(f"expected labels in 0..{k - 1}, got range {labels.min()}..{labels.max()}")
    counts = np.bincount(labels, minlength=k)
    rows: list[dict[str, float | int]] = []
    for regime in range(k):
        row: dict[str, float | int] = {
            "regime": regime,
            "frames": int(counts[regime]),
            "share_pct": float(100.0 * counts[regime] / len(labels)),
        }
        if silhouette_per_regime is not None:
            row["silhouette"] = float(silhouette_per_regime[regime])
        rows.append(row)
    return rows
