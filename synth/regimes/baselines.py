"""The baselines regimes are compared with: a Gaussian HMM segmentation (DDO-style) and random labels.

Both return labels in the clusterings' format (int64 in ``0..K-1``, the conventions of
:mod:`synth.regimes.episodes`), so every later stage takes any of them. hmmlearn is imported when
first needed.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Literal

import numpy as np

from synth.regimes.episodes import _check_labels, episode_lengths, episode_slices

if TYPE_CHECKING:  # the heavy import is deferred to the function that needs it
    from hmmlearn.hmm import GaussianHMM


def hmm_segment(
    embedding: np.ndarray,
    episode_starts: np.ndarray,
    k: int,
    *,
    seed: int = 0,
    n_iter: int = 50,
) -> tuple[np.ndarray, GaussianHMM]:
    """DDO-style latent-variable segmentation: a K-state Gaussian HMM, decoded with Viterbi.

    hmmlearn ``GaussianHMM`` with diagonal covariances, fitted by Baum-Welch (at most
    ``n_iter`` EM iterations, hmmlearn's default tolerance) on the PCA-embedded frames, one
    observation sequence per episode (``lengths``), so no transition is learned or decoded
    across an episode boundary. Initial means come from hmmlearn's seeded K-means.

    Returns:
        ``(labels, model)``: ``(N,)`` int64 Viterbi states in ``0..k-1`` (the clusterings'
        label format) and the fitted model.
    """
    from hmmlearn.hmm import GaussianHMM

    embedding = np.asarray(embedding, dtype=np.float64)
    _, starts_mask = _check_labels(np.zeros(len(episode_starts), dtype=np.int64), episode_starts)
    if embedding.ndim != 2 or embedding.shape[0] != len(starts_mask):
        raise ValueError(
            f"expected embedding (N, C) with N={len(starts_mask)} frames, got shape {embedding.shape}"
        )
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or not 2 <= k <= embedding.shape[0]:
        raise ValueError(f"expected k in 2..N={embedding.shape[0]}, got {k!r}")
    lengths = episode_lengths(starts_mask)
    model = GaussianHMM(n_components=int(k), covariance_type="diag", n_iter=n_iter, random_state=seed)
    model.fit(embedding, lengths)
    _, states = model.decode(embedding, lengths, algorithm="viterbi")
    return states.astype(np.int64), model


def random_labels(
    episode_starts: np.ndarray,
    k: int,
    *,
    seed: int = 0,
    mode: Literal["segment", "frame"] = "segment",
    segment_mean: float = 20.0,
    segment_min: int = 3,
) -> np.ndarray:
    """Random regime assignment with K regimes: the "any segmentation" baseline.

    - ``mode="frame"``: every frame's label is uniform on ``0..k-1``, independently.
    - ``mode="segment"``: each episode is cut into consecutive segments whose lengths are
      ``segment_min - 1 + G`` with ``G ~ Geometric(p)`` on {1, 2, ...},
      ``p = 1 / (segment_mean - segment_min + 1)``, so the mean length is ``segment_mean``
      and none is shorter than ``segment_min`` (the last one is cut at the episode's end, so it
      may be). The first segment's label is uniform on ``0..k-1``; each next one is uniform on
      the other ``k-1`` labels, so segment boundaries are real switches.

    Episodes are drawn in order from one ``numpy.random.default_rng(seed)``.

    >>> random_labels(np.eye(1, 8, 0, dtype=bool)[0], 2, seed=0, segment_mean=4, segment_min=4).tolist()
    [0, 0, 0, 0, 1, 1, 1, 1]
    """
    _, starts_mask = _check_labels(np.zeros(len(episode_starts), dtype=np.int64), episode_starts)
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 2:
        raise ValueError(f"expected k >= 2, got {k!r}")
    rng = np.random.default_rng(seed)
    n = len(starts_mask)
    if mode == "frame":
        return rng.integers(0, k, size=n).astype(np.int64)
    if mode != "segment":
        raise ValueError(f"expected mode 'segment' or 'frame', got {mode!r}")
    if segment_min < 1 or segment_mean < segment_min:
        raise ValueError(f"expected 1 <= segment_min <= segment_mean, got {segment_min!r} and {segment_mean!r}")
    p = 1.0 / (segment_mean - segment_min + 1.0)
    out = np.empty(n, dtype=np.int64)
    for episode in episode_slices(starts_mask):
        length = episode.stop - episode.start
        n_segments = -(-length // segment_min)  # enough: every segment is >= segment_min
        seg_lengths = segment_min - 1 + rng.geometric(p, size=n_segments)
        offsets = rng.integers(1, k, size=n_segments)
        offsets[0] = rng.integers(0, k)
        seg_labels = np.cumsum(offsets) % k
        out[episode] = np.repeat(seg_labels, seg_lengths)[:length]
    return out
