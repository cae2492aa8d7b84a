"""PCA, the K-means sweep, silhouette and K selection."""

from __future__ import annotations

import numpy as np
import pytest

from synth.regimes.clustering import kmeans_sweep, select_k, silhouette, silhouette_sample_indices, silhouettes
from synth.regimes.features import fit_pca, flatten_features


def blobs(k: int, n_per: int, dim: int, seed: int, spread: float = 0.3) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    centres = rng.normal(0.0, 3.0, size=(k, dim))
    truth = np.repeat(np.arange(k), n_per)
    return centres[truth] + rng.normal(0.0, spread, size=(k * n_per, dim)), truth


def test_flatten_keeps_frames_and_flattens_maps():
    maps = np.zeros((4, 7, 7, 3), dtype=np.float32)
    flat = flatten_features(maps)
    assert flat.shape == (4, 147) and flat.dtype == np.float64
    with pytest.raises(ValueError, match="NaN or infinite"):
        flatten_features(np.array([[0.0, np.nan]]))


def test_pca_keeps_at_least_95_percent_of_variance_with_fewest_components():
    rng = np.random.default_rng(0)
    latent = rng.normal(size=(600, 6)) * np.array([5, 4, 3, 2, 1, 0.5])
    x = latent @ rng.normal(size=(6, 147)) + 0.05 * rng.normal(size=(600, 147))
    embedding, pca = fit_pca(x.reshape(600, 7, 7, 3), 0.95, seed=0)
    ratio = pca.explained_variance_ratio_
    assert ratio.sum() >= 0.95
    assert ratio[:-1].sum() < 0.95  # one component fewer would not reach it
    assert embedding.shape == (600, len(ratio))


def test_pca_variance_one_keeps_every_component_and_bad_inputs_raise():
    x = np.random.default_rng(1).normal(size=(50, 5))
    embedding, _ = fit_pca(x, 1.0)
    assert embedding.shape == (50, 5)
    with pytest.raises(ValueError, match="zero variance"):
        fit_pca(np.ones((10, 4)), 0.95)
    with pytest.raises(ValueError, match=r"variance in \(0, 1\]"):
        fit_pca(x, 1.5)


@pytest.mark.parametrize("planted", [3, 4])
def test_silhouette_selects_the_planted_k_on_separated_blobs(planted):
    x, _ = blobs(planted, 150, 8, seed=planted)
    sweep = kmeans_sweep(x, (2, 3, 4, 5, 6), seed=0, n_init=2)
    assert select_k(sweep.ks, sweep.silhouette) == planted
    assert sweep.labels.shape == (5, len(x)) and sweep.labels.dtype == np.int64
    assert np.all(np.diff(sweep.inertia) < 0)  # more clusters, lower inertia
    row = sweep.labels_for(planted)
    assert set(row.tolist()) == set(range(planted))
    assert sweep.silhouette_per_regime[sweep.index(planted)].shape == (planted,)


def test_sweep_is_deterministic_under_seed():
    x, _ = blobs(3, 100, 5, seed=7, spread=1.5)
    a = kmeans_sweep(x, (2, 3, 4), seed=3, n_init=2, silhouette_sample=200)
    b = kmeans_sweep(x, (2, 3, 4), seed=3, n_init=2, silhouette_sample=200)
    np.testing.assert_array_equal(a.labels, b.labels)
    np.testing.assert_array_equal(a.silhouette, b.silhouette)
    np.testing.assert_array_equal(a.inertia, b.inertia)
    with pytest.raises(ValueError, match="K=5 was not fitted"):
        a.labels_for(5)


def test_silhouette_sample_is_seeded_shared_and_close_to_full():
    x, truth = blobs(4, 500, 6, seed=2, spread=2.0)
    idx = silhouette_sample_indices(len(x), 500, seed=0)
    assert len(idx) == 500 and len(np.unique(idx)) == 500 and np.all(np.diff(idx) > 0)
    np.testing.assert_array_equal(idx, silhouette_sample_indices(len(x), 500, seed=0))
    assert silhouette_sample_indices(100, 500, seed=0).tolist() == list(range(100))
    full, _ = silhouette(x, truth, sample_size=len(x))
    sampled, per_regime = silhouette(x, truth, sample_size=500, seed=0)
    assert abs(full - sampled) < 0.03
    assert per_regime.shape == (4,) and np.all(np.isfinite(per_regime))
    sweep = kmeans_sweep(x, (2, 3), seed=0, n_init=1, silhouette_sample=500)
    assert sweep.n_scored == 500


def test_silhouette_undefined_for_one_label_and_per_regime_nan_for_empty():
    x = np.random.default_rng(0).normal(size=(20, 2))
    score, per_regime = silhouette(x, np.zeros(20, dtype=np.int64), k=3)
    assert np.isnan(score) and np.all(np.isnan(per_regime))
    labels = np.repeat([0, 2], 10)
    score, per_regime = silhouette(x, labels, k=3)
    assert np.isfinite(score) and np.isnan(per_regime[1]) and np.isfinite(per_regime[[0, 2]]).all()


def test_select_k_ties_to_smaller_k_and_skips_nan():
    assert select_k([2, 3, 4], [0.2, 0.4, 0.4]) == 3
    assert select_k([5, 2], [0.3, 0.3]) == 2
    assert select_k([2, 3], [float("nan"), 0.1]) == 3
    with pytest.raises(ValueError, match="no K in"):
        select_k([2, 3], [float("nan"), float("nan")])
    with pytest.raises(ValueError, match="one silhouette per K"):
        select_k([2, 3], [0.1])


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_silhouettes_match_scikit_learn(seed):
    from sklearn.metrics import silhouette_samples

    rng = np.random.default_rng(seed)
    x = rng.normal(size=(700, 4))
    x[1] = x[0]  # duplicate points: zero distances
    labelings = [rng.integers(0, k, size=700) for k in (2, 3, 6)]
    labelings[2][5] = 6  # a singleton cluster (silhouette 0 by definition)
    results = silhouettes(x, labelings, sample_size=700, ks=[2, 3, 7])
    for labels, (score, per_regime) in zip(labelings, results):
        expected = silhouette_samples(x, labels)
        assert score == pytest.approx(expected.mean(), abs=1e-10)
        for regime in range(per_regime.shape[0]):
            assert per_regime[regime] == pytest.approx(expected[labels == regime].mean(), abs=1e-10)
