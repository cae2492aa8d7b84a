"""K-means over a sweep of K, scored by silhouette, and the choice of K (Section 5.6).

:func:`kmeans_sweep` fits K-means for every K and scores each; :func:`silhouettes` scores several
labellings of one embedding on the same seeded sample in one distance pass (:func:`silhouette`
for one); :func:`select_k` picks the K with the highest silhouette. Labels follow the conventions
of :mod:`synth.regimes.episodes`. scikit-learn is imported when first needed.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np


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
