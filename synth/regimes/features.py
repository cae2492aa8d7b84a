"""Per-frame features and their PCA embedding (Section 5.6): what every clustering and the HMM run on.

:func:`flatten_features` turns ``(N, ...)`` features (saliency maps, raw observations, hidden
states) into ``(N, D)`` float64 and rejects non-finite values; :func:`fit_pca` keeps the fewest
components reaching a fraction of the variance. scikit-learn is imported when first needed.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # the heavy import is deferred to the function that needs it
    from sklearn.decomposition import PCA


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
