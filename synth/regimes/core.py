"""The maths of regime discovery (Section 5.6): pure functions on numpy arrays.

Conventions shared by every function here:

- ``labels`` is a 1-D integer array of length N, one regime label per frame of the rollout
  dataset D, frames of all episodes concatenated in time order. Clusterings, the HMM and the
  random baseline all return labels in ``0..K-1`` (dtype int64), so every later stage takes
  any of them.
- ``episode_starts`` is a 1-D array of length N, true (non-zero) at the first frame of every
  episode (the SB3 rollout convention). Frame 0 always starts an episode, whatever its value.
- A *segment* is a maximal run of equal labels inside one episode; an episode boundary always
  ends a segment, even when the label does not change across it.

Nothing here reads files, prints or keeps global state; everything random takes a seed, and the
same inputs with the same seed give identical outputs.
"""

from __future__ import annotations

import heapq
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

import numpy as np

if TYPE_CHECKING:  # the heavy imports are deferred to the functions that need them
    from hmmlearn.hmm import GaussianHMM
    from sklearn.decomposition import PCA

    from synth.regimes.config import RegimesConfig


# --------------------------------------------------------------------------------------------
# Episodes and segments
# --------------------------------------------------------------------------------------------


def episode_slices(episode_starts: np.ndarray) -> list[slice]:
    """Return one ``slice`` per episode, in order, covering ``0..N`` without gaps.

    Args:
        episode_starts: ``(N,)`` array, true at the first frame of each episode.

    >>> episode_slices(np.array([1, 0, 0, 1, 0]))
    [slice(0, 3, None), slice(3, 5, None)]
    """
    starts = _episode_start_indices(episode_starts)
    ends = np.append(starts[1:], len(episode_starts))
    return [slice(int(s), int(e)) for s, e in zip(starts, ends)]


def episode_lengths(episode_starts: np.ndarray) -> np.ndarray:
    """Return the length of every episode (int64), in order.

    >>> episode_lengths(np.array([1, 0, 0, 1, 0])).tolist()
    [3, 2]
    """
    starts = _episode_start_indices(episode_starts)
    return np.diff(np.append(starts, len(episode_starts))).astype(np.int64)


def episode_starts_from_lengths(lengths: Sequence[int] | np.ndarray) -> np.ndarray:
    """Inverse of :func:`episode_lengths`: a boolean ``episode_starts`` array.

    >>> episode_starts_from_lengths([3, 2]).astype(int).tolist()
    [1, 0, 0, 1, 0]
    """
    lengths = np.asarray(lengths, dtype=np.int64)
    if lengths.ndim != 1 or np.any(lengths < 1):
        raise ValueError(f"expected a 1-D array of episode lengths >= 1, got {lengths!r}")
    starts = np.zeros(int(lengths.sum()), dtype=bool)
    starts[np.concatenate([[0], np.cumsum(lengths)[:-1]])] = True
    return starts


def segments(labels: np.ndarray, episode_starts: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Split labels into segments (maximal equal-label runs that never cross an episode boundary).

    Returns:
        ``(starts, lengths, values)``: first frame, length and label of every segment, in order.

    >>> s, n, v = segments(np.array([0, 0, 1, 1, 1]), np.array([1, 0, 0, 1, 0]))
    >>> s.tolist(), n.tolist(), v.tolist()
    ([0, 2, 3], [2, 1, 2], [0, 1, 1])
    """
    labels, starts_mask = _check_labels(labels, episode_starts)
    boundary = starts_mask.copy()
    boundary[1:] |= labels[1:] != labels[:-1]
    seg_starts = np.flatnonzero(boundary)
    seg_lengths = np.diff(np.append(seg_starts, len(labels)))
    return seg_starts, seg_lengths.astype(np.int64), labels[seg_starts]


# --------------------------------------------------------------------------------------------
# Smoothing
# --------------------------------------------------------------------------------------------


def majority_filter(labels: np.ndarray, episode_starts: np.ndarray, window: int) -> np.ndarray:
    """Centred majority filter of odd width ``window``, applied per episode.

    Rule, for frame t of an episode spanning frames ``[s, e)``, with ``h = window // 2``:

    - the window is the *raw* labels of frames ``max(s, t-h) .. min(e-1, t+h)``: it is truncated
      at the episode's edges (never padded, never reaching into the neighbouring episode), so it
      holds fewer than ``window`` frames near an edge;
    - the output is the most frequent label in the window;
    - ties: if frame t's own label is among the most frequent, it is kept; otherwise the
      smallest of the tied labels wins.

    One pass, every output computed from the raw input (not from already filtered frames).
    ``window=1`` returns the labels unchanged.

    Args:
        labels: ``(N,)`` integer labels.
        episode_starts: ``(N,)``, true at the first frame of each episode.
        window: Odd window width W >= 1 (the paper uses W=5).

    Returns:
        ``(N,)`` int64 filtered labels.

    >>> majority_filter(np.array([0, 0, 1, 0, 0, 1, 1]), np.array([1, 0, 0, 0, 0, 0, 0]), 3).tolist()
    [0, 0, 0, 0, 0, 1, 1]
    >>> # frame 2 would flip to 1 if the window crossed into the second episode; it does not
    >>> majority_filter(np.array([0, 1, 0, 1, 1]), np.array([1, 0, 0, 1, 0]), 5).tolist()
    [0, 0, 0, 1, 1]
    """
    labels, starts_mask = _check_labels(labels, episode_starts)
    if isinstance(window, bool) or not isinstance(window, (int, np.integer)) or window < 1 or window % 2 == 0:
        raise ValueError(f"expected an odd window >= 1, got {window!r}")
    n = len(labels)
    if window == 1 or n == 0:
        return labels.copy()
    values, codes = np.unique(labels, return_inverse=True)
    half = window // 2
    # First frame of each frame's episode, and one past its last frame.
    start_idx = _episode_start_indices(starts_mask)
    episode_of = np.cumsum(starts_mask) - 1
    ep_start = start_idx[episode_of]
    ep_end = np.append(start_idx[1:], n)[episode_of]
    t = np.arange(n)
    lo = np.maximum(ep_start, t - half)
    hi = np.minimum(ep_end, t + half + 1)
    # Window counts of every label from a prefix sum of one-hot codes: O(N K).
    prefix = np.zeros((n + 1, len(values)), dtype=np.int32)
    np.cumsum(np.eye(len(values), dtype=np.int32)[codes], axis=0, out=prefix[1:])
    counts = prefix[hi] - prefix[lo]
    # Doubling the counts and adding 1 for the frame's own label makes "own label if tied"
    # a strict maximum; argmax then breaks the remaining ties towards the smallest label.
    score = 2 * counts
    score[t, codes] += 1
    return values[np.argmax(score, axis=1)].astype(np.int64)


def merge_short_segments(labels: np.ndarray, episode_starts: np.ndarray, min_len: int) -> np.ndarray:
    """Merge segments shorter than ``min_len`` into a neighbour, per episode.

    Rule, applied to each episode independently:

    - An episode shorter than ``min_len`` becomes one segment carrying its most frequent label
      (ties: the smallest label).
    - Otherwise, while the episode has a segment shorter than ``min_len``: take the shortest
      such segment (ties: the earliest in time) and relabel it with the label of its longer
      neighbour (ties: the previous, i.e. left, neighbour). A segment at the episode's start or
      end has one neighbour, which absorbs it. Lengths are the current ones, after earlier
      merges. If the two neighbours carry the same label, all three become one segment.

    Each merge removes at least one segment, so the loop ends; when it does, every segment of an
    episode of length >= ``min_len`` is at least ``min_len`` long (an episode with a single
    segment is its own length). Segments never cross episode boundaries. ``min_len=1`` returns
    the labels unchanged.

    Args:
        labels: ``(N,)`` integer labels.
        episode_starts: ``(N,)``, true at the first frame of each episode.
        min_len: Minimum segment length L_min >= 1 (the paper uses L_min=3).

    Returns:
        ``(N,)`` int64 merged labels.

    >>> one_episode = np.array([1, 0, 0, 0, 0, 0, 0, 0])
    >>> # the 1-frame segment [2] has neighbours of length 3 (left) and 4 (right): right wins
    >>> merge_short_segments(np.array([0, 0, 0, 2, 1, 1, 1, 1]), one_episode, 3).tolist()
    [0, 0, 0, 1, 1, 1, 1, 1]
    >>> # equal neighbours (3 and 3): the left one wins
    >>> merge_short_segments(np.array([0, 0, 0, 2, 1, 1, 1]), one_episode[:7], 3).tolist()
    [0, 0, 0, 0, 1, 1, 1]
    """
    labels, starts_mask = _check_labels(labels, episode_starts)
    if isinstance(min_len, bool) or not isinstance(min_len, (int, np.integer)) or min_len < 1:
        raise ValueError(f"expected min_len >= 1, got {min_len!r}")
    out = labels.copy()
    if min_len == 1 or len(labels) == 0:
        return out
    seg_starts, seg_lengths, seg_values = segments(labels, starts_mask)
    ep_of_seg = (np.cumsum(starts_mask) - 1)[seg_starts]
    # Only episodes holding a short segment need the (Python-level) merge loop.
    short_episodes = np.unique(ep_of_seg[seg_lengths < min_len])
    first_seg = np.searchsorted(ep_of_seg, short_episodes, side="left")
    last_seg = np.searchsorted(ep_of_seg, short_episodes, side="right")
    for a, b in zip(first_seg, last_seg):
        lengths = seg_lengths[a:b].tolist()
        values = seg_values[a:b].tolist()
        begin = int(seg_starts[a])
        if sum(lengths) < min_len:
            out[begin : begin + sum(lengths)] = _majority_label(labels[begin : begin + sum(lengths)])
            continue
        for length, value in zip(*_merge_runs(lengths, values, min_len)):
            out[begin : begin + length] = value
            begin += length
    return out


def smooth_labels(labels: np.ndarray, episode_starts: np.ndarray, window: int, min_len: int) -> np.ndarray:
    """Per-episode smoothing of Section 5.6: :func:`majority_filter` then :func:`merge_short_segments`.

    >>> raw = np.array([0, 1, 0, 0, 1, 0, 1, 1, 1, 1])
    >>> smooth_labels(raw, np.eye(1, 10, 0, dtype=bool)[0], window=5, min_len=3).tolist()
    [0, 0, 0, 0, 0, 1, 1, 1, 1, 1]
    """
    return merge_short_segments(majority_filter(labels, episode_starts, window), episode_starts, min_len)


# --------------------------------------------------------------------------------------------
# Embedding and clustering
# --------------------------------------------------------------------------------------------


def flatten_features(features: np.ndarray) -> np.ndarray:
    """Flatten ``(N, ...)`` per-frame features (e.g. 7x7x3 saliency maps) to ``(N, D)`` float64."""
    features = np.asarray(features)
    if features.ndim < 1 or features.shape[0] == 0:
        raise ValueError(f"expected features of shape (N, ...) with N >= 1, got shape {features.shape}")
    if not np.issubdtype(features.dtype, np.number) or np.issubdtype(features.dtype, np.complexfloating):
        raise ValueError(f"expected real numeric features, got dtype {features.dtype}")
    flat = features.reshape(features.shape[0], -1).astype(np.float64, copy=False)
    if not np.all(np.isfinite(flat)):
        raise ValueError("features contain NaN or infinite values")
    return flat


def fit_pca(features: np.ndarray, variance: float = 0.95, seed: int = 0) -> tuple[np.ndarray, PCA]:
    """Project flattened features with PCA, keeping the fewest components reaching ``variance``.

    Uses scikit-learn's ``PCA(n_components=variance)`` (centred, not whitened); with
    ``variance=1.0`` every component is kept. Component signs are fixed by scikit-learn's
    ``svd_flip``, so the embedding is deterministic. The first two columns are the 2-D
    projection of Fig. 5.10.

    Args:
        features: ``(N, ...)`` per-frame features; flattened to ``(N, D)``.
        variance: Fraction of total variance to keep, in (0, 1].
        seed: ``random_state`` of the PCA (only used by randomised solvers).

    Returns:
        ``(embedding, pca)``: ``(N, C)`` float64 embedding and the fitted PCA, with
        ``pca.explained_variance_ratio_.sum() >= variance``.

    Raises:
        ValueError: ``variance`` outside (0, 1], fewer than 2 frames, or features with zero variance.
    """
    from sklearn.decomposition import PCA

    if not 0.0 < variance <= 1.0:
        raise ValueError(f"expected variance in (0, 1], got {variance!r}")
    flat = flatten_features(features)
    if flat.shape[0] < 2:
        raise ValueError(f"PCA needs at least 2 frames, got {flat.shape[0]}")
    if not np.any(flat.var(axis=0) > 0):
        raise ValueError("features have zero variance: every frame is identical, nothing to cluster")
    n_components = None if variance >= 1.0 else float(variance)
    pca = PCA(n_components=n_components, random_state=seed)
    embedding = pca.fit_transform(flat)
    return embedding, pca


def silhouette_sample_indices(n: int, sample_size: int, seed: int) -> np.ndarray:
    """Frames on which silhouette is computed: all ``n`` if ``n <= sample_size``, else a seeded
    uniform sample without replacement of ``sample_size`` frames (sorted).

    The sample depends only on ``(n, sample_size, seed)``, so every K of a sweep is scored on the
    same frames.
    """
    if sample_size < 2:
        raise ValueError(f"expected sample_size >= 2, got {sample_size!r}")
    if n <= sample_size:
        return np.arange(n)
    return np.sort(np.random.default_rng(seed).choice(n, size=sample_size, replace=False))


def silhouette(
    embedding: np.ndarray,
    labels: np.ndarray,
    *,
    sample_size: int = 10_000,
    seed: int = 0,
    k: int | None = None,
) -> tuple[float, np.ndarray]:
    """Mean silhouette (Euclidean) overall and per regime, on a seeded sample when N is large.

    Silhouette is O(n^2) in the frames scored, so with more than ``sample_size`` frames it is
    computed on :func:`silhouette_sample_indices` (distances among the sampled frames only).
    The values are scikit-learn's ``silhouette_samples`` on those frames (same definition:
    ``(b - a) / max(a, b)``, 0 for a frame alone in its cluster).

    Args:
        embedding: ``(N, C)`` points.
        labels: ``(N,)`` labels in ``0..k-1``.
        sample_size: Frames scored at most.
        seed: Seed of the sample.
        k: Number of regimes (length of the per-regime array); default ``labels.max() + 1``.

    Returns:
        ``(score, per_regime)``: the mean silhouette over the scored frames, and the mean over
        the scored frames of each regime (NaN for a regime with no scored frame). Both NaN when
        the scored frames hold fewer than 2 distinct labels (silhouette is undefined).
    """
    return silhouettes(embedding, [labels], sample_size=sample_size, seed=seed, ks=None if k is None else [k])[0]


def silhouettes(
    embedding: np.ndarray,
    labelings: Sequence[np.ndarray],
    *,
    sample_size: int = 10_000,
    seed: int = 0,
    ks: Sequence[int] | None = None,
) -> list[tuple[float, np.ndarray]]:
    """:func:`silhouette` of several labellings of the same points, sharing one distance pass.

    Every labelling is scored on the same seeded sample; the pairwise distances of the sample
    are computed once, in row blocks, and reused for every labelling, which makes a K sweep
    cost about one silhouette instead of ``len(ks)``.

    Args:
        embedding: ``(N, C)`` points.
        labelings: Each a ``(N,)`` labelling in ``0..k-1``.
        sample_size: Frames scored at most.
        seed: Seed of the sample.
        ks: Number of regimes of each labelling; default ``labels.max() + 1`` for each.

    Returns:
        One ``(score, per_regime)`` per labelling, as :func:`silhouette` returns.
    """
    embedding = np.asarray(embedding, dtype=np.float64)
    if embedding.ndim != 2:
        raise ValueError(f"expected a 2-D embedding (N, C), got shape {embedding.shape}")
    n = embedding.shape[0]
    labelings = [np.asarray(labels) for labels in labelings]
    for labels in labelings:
        if labels.shape != (n,) or not np.issubdtype(labels.dtype, np.integer) or (n and labels.min() < 0):
            raise ValueError(
                f"expected labels of shape ({n},) with integers >= 0, got {labels.dtype} of shape {labels.shape}"
            )
    ks = [int(labels.max()) + 1 for labels in labelings] if ks is None else [int(k) for k in ks]
    if len(ks) != len(labelings) or any(int(l.max()) >= k for l, k in zip(labelings, ks)):
        raise ValueError(f"expected one K per labelling, each above its largest label; got ks={ks}")
    idx = silhouette_sample_indices(n, sample_size, seed)
    x = embedding[idx]
    sampled = [labels[idx].astype(np.int64) for labels in labelings]
    defined = [2 <= len(np.unique(c)) <= len(idx) - 1 for c in sampled]
    results: list[tuple[float, np.ndarray]] = [(float("nan"), np.full(k, np.nan)) for k in ks]
    todo = [j for j in range(len(ks)) if defined[j]]
    if not todo:
        return results
    values = _silhouette_values(x, [sampled[j] for j in todo], [ks[j] for j in todo])
    for j, v in zip(todo, values):
        k, codes = ks[j], sampled[j]
        counts = np.bincount(codes, minlength=k)
        per_regime = np.full(k, np.nan)
        np.divide(np.bincount(codes, weights=v, minlength=k), counts, out=per_regime, where=counts > 0)
        results[j] = (float(v.mean()), per_regime)
    return results


@dataclass(frozen=True)
class KMeansSweep:
    """K-means fitted for every K of a sweep, with the silhouette of each."""

    ks: tuple[int, ...]
    """The K values, in the order fitted."""
    labels: np.ndarray
    """``(len(ks), N)`` int64 raw labels, row i for ``ks[i]``."""
    silhouette: np.ndarray
    """``(len(ks),)`` mean silhouette per K (NaN where undefined)."""
    silhouette_per_regime: tuple[np.ndarray, ...]
    """Per K, the ``(K,)`` mean silhouette of each regime."""
    inertia: np.ndarray
    """``(len(ks),)`` K-means inertia (sum of squared distances to the closest centre) per K."""
    centers: tuple[np.ndarray, ...]
    """Per K, the ``(K, C)`` cluster centres in the embedding."""
    n_scored: int
    """Frames the silhouette was computed on (``min(N, silhouette_sample)``)."""

    def index(self, k: int) -> int:
        """Row of K in the sweep's arrays."""
        if k not in self.ks:
            raise ValueError(f"K={k} was not fitted; the sweep has K in {list(self.ks)}")
        return self.ks.index(k)

    def labels_for(self, k: int) -> np.ndarray:
        """Raw labels of the fit with K clusters."""
        return self.labels[self.index(k)]


def kmeans_sweep(
    embedding: np.ndarray,
    ks: Sequence[int],
    *,
    seed: int = 0,
    n_init: int = 4,
    silhouette_sample: int = 10_000,
) -> KMeansSweep:
    """Fit K-means for every K in ``ks`` and score each with :func:`silhouette`.

    scikit-learn ``KMeans`` (Lloyd, k-means++ seeding, ``n_init`` restarts keeping the lowest
    inertia, ``random_state=seed``). Every K is scored by :func:`silhouettes` on the same
    seeded sample of frames, in one distance pass.

    >>> rng = np.random.default_rng(0)
    >>> x = np.concatenate([rng.normal(0, 0.1, (50, 2)), rng.normal(5, 0.1, (50, 2))])
    >>> sweep = kmeans_sweep(x, [2, 3], seed=0)
    >>> select_k(sweep.ks, sweep.silhouette)
    2
    """
    from sklearn.cluster import KMeans

    embedding = np.asarray(embedding, dtype=np.float64)
    ks = tuple(int(k) for k in ks)
    if embedding.ndim != 2:
        raise ValueError(f"expected a 2-D embedding (N, C), got shape {embedding.shape}")
    if not ks or min(ks) < 2 or max(ks) > embedding.shape[0]:
        raise ValueError(f"expected K values in 2..N={embedding.shape[0]}, got {list(ks)}")
    labels, inertia, centers = [], [], []
    for k in ks:
        model = KMeans(n_clusters=k, n_init=n_init, random_state=seed).fit(embedding)
        labels.append(model.labels_.astype(np.int64))
        inertia.append(float(model.inertia_))
        centers.append(model.cluster_centers_)
    scored = silhouettes(embedding, labels, sample_size=silhouette_sample, seed=seed, ks=ks)
    return KMeansSweep(
        ks=ks,
        labels=np.stack(labels),
        silhouette=np.asarray([score for score, _ in scored]),
        silhouette_per_regime=tuple(per_regime for _, per_regime in scored),
        inertia=np.asarray(inertia),
        centers=tuple(centers),
        n_scored=min(embedding.shape[0], silhouette_sample),
    )


def select_k(ks: Sequence[int], silhouettes: Sequence[float] | np.ndarray) -> int:
    """The K with the highest silhouette (ties: the smaller K; NaN scores are skipped).

    >>> select_k([2, 3, 4], [0.21, 0.30, 0.30])
    3

    Raises:
        ValueError: lengths differ, or no K has a defined silhouette.
    """
    scores = np.asarray(silhouettes, dtype=np.float64)
    ks = [int(k) for k in ks]
    if len(ks) != len(scores) or not ks:
        raise ValueError(f"expected one silhouette per K, got {len(ks)} K values and {len(scores)} scores")
    valid = [i for i in range(len(ks)) if np.isfinite(scores[i])]
    if not valid:
        raise ValueError(f"no K in {ks} has a defined silhouette (every clustering is degenerate)")
    return ks[min(valid, key=lambda i: (-scores[i], ks[i]))]


# --------------------------------------------------------------------------------------------
# Baselines
# --------------------------------------------------------------------------------------------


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


# --------------------------------------------------------------------------------------------
# What the regimes show
# --------------------------------------------------------------------------------------------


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


# --------------------------------------------------------------------------------------------
# The whole core path, as the stage calls it
# --------------------------------------------------------------------------------------------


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


# --------------------------------------------------------------------------------------------
# Private helpers
# --------------------------------------------------------------------------------------------


def _check_labels(labels: np.ndarray, episode_starts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Validate and normalise ``(labels, episode_starts)``: int64 labels, boolean starts with
    frame 0 marked."""
    labels = np.asarray(labels)
    starts = np.asarray(episode_starts)
    if labels.ndim != 1 or (len(labels) and not np.issubdtype(labels.dtype, np.integer)):
        raise ValueError(f"expected 1-D integer labels, got {labels.dtype} array of shape {labels.shape}")
    if starts.shape != labels.shape:
        raise ValueError(
            f"expected episode_starts of the labels' shape {labels.shape}, got shape {starts.shape}"
        )
    starts = starts.astype(bool)
    if len(starts):
        starts[0] = True
    return labels.astype(np.int64, copy=False), starts


def _episode_start_indices(episode_starts: np.ndarray) -> np.ndarray:
    starts = np.asarray(episode_starts)
    if starts.ndim != 1:
        raise ValueError(f"expected 1-D episode_starts, got shape {starts.shape}")
    idx = np.flatnonzero(starts)
    if len(starts) and (len(idx) == 0 or idx[0] != 0):
        idx = np.concatenate([[0], idx])
    return idx


def _majority_label(labels: np.ndarray) -> int:
    """Most frequent label, ties to the smallest."""
    values, counts = np.unique(labels, return_counts=True)
    return int(values[np.argmax(counts)])


def _merge_runs(lengths: list[int], values: list[int], min_len: int) -> tuple[list[int], list[int]]:
    """The merge loop of :func:`merge_short_segments` on one episode's runs (total >= min_len).

    A doubly linked list of runs plus a heap keyed on ``(length, start)`` with lazy deletion:
    O(R log R) for R runs.
    """
    n = len(lengths)
    length = list(lengths)
    value = list(values)
    start = [0] * n
    for i in range(1, n):
        start[i] = start[i - 1] + length[i - 1]
    prev = [i - 1 for i in range(n)]
    nxt = [i + 1 if i + 1 < n else -1 for i in range(n)]
    alive = [True] * n
    heap = [(length[i], start[i], i) for i in range(n) if length[i] < min_len]
    heapq.heapify(heap)

    def absorb(keep: int, gone: int) -> None:
        # ``gone`` is adjacent to ``keep``; fold it in, keeping the list linked.
        alive[gone] = False
        length[keep] += length[gone]
        start[keep] = min(start[keep], start[gone])
        if prev[keep] == gone:
            prev[keep] = prev[gone]
            if prev[gone] != -1:
                nxt[prev[gone]] = keep
        else:
            nxt[keep] = nxt[gone]
            if nxt[gone] != -1:
                prev[nxt[gone]] = keep

    while heap:
        run_length, run_start, i = heapq.heappop(heap)
        if not alive[i] or run_length != length[i] or run_start != start[i]:
            continue  # stale entry: the run grew or moved since it was pushed
        left, right = prev[i], nxt[i]
        if left == -1 and right == -1:
            continue  # the whole episode is one run
        if right == -1 or (left != -1 and length[left] >= length[right]):
            target, other = left, right
        else:
            target, other = right, left
        absorb(target, i)
        if other != -1 and value[other] == value[target]:
            absorb(target, other)  # both neighbours had the same label: all three fuse
        if length[target] < min_len:
            heapq.heappush(heap, (length[target], start[target], target))
    order = []
    i = next(j for j in range(n) if alive[j] and prev[j] == -1)
    while i != -1:
        order.append(i)
        i = nxt[i]
    return [length[i] for i in order], [value[i] for i in order]


def _silhouette_values(
    x: np.ndarray, labelings: list[np.ndarray], ks: list[int], block: int = 512
) -> list[np.ndarray]:
    """Per-point silhouette of each labelling of ``x`` (scikit-learn's definition), one pass
    over blocks of the pairwise Euclidean distance matrix."""
    n = x.shape[0]
    offsets = np.cumsum([0] + ks)
    onehot = np.zeros((n, offsets[-1]))
    for codes, offset in zip(labelings, offsets[:-1]):
        onehot[np.arange(n), offset + codes] = 1.0
    counts = onehot.sum(axis=0)
    squared = np.einsum("ij,ij->i", x, x)
    values = [np.empty(n) for _ in labelings]
    for lo in range(0, n, block):
        rows = np.arange(lo, min(n, lo + block))
        dist = squared[rows, None] + squared[None, :] - 2.0 * (x[rows] @ x.T)
        np.maximum(dist, 0.0, out=dist)
        np.sqrt(dist, out=dist)
        dist[np.arange(len(rows)), rows] = 0.0
        sums = dist @ onehot  # (rows, sum of K): distance from each row to every cluster
        for j, (codes, offset, k) in enumerate(zip(labelings, offsets[:-1], ks)):
            own = codes[rows]
            cluster_sums = sums[:, offset : offset + k]
            cluster_counts = counts[offset : offset + k]
            own_counts = cluster_counts[own]
            a = cluster_sums[np.arange(len(rows)), own] / np.maximum(own_counts - 1, 1)
            with np.errstate(divide="ignore", invalid="ignore"):
                means = np.where(cluster_counts > 0, cluster_sums / cluster_counts, np.inf)
            means[np.arange(len(rows)), own] = np.inf
            b = means.min(axis=1)
            with np.errstate(divide="ignore", invalid="ignore"):
                s = np.nan_to_num((b - a) / np.maximum(a, b))
            s[own_counts == 1] = 0.0
            values[j][rows] = s
    return values
