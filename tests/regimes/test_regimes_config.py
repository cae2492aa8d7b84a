"""RegimesConfig validation and the whole core path (discover_regimes)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from synth.regimes import RegimesConfig, discover_regimes
from synth.regimes.episodes import episode_starts_from_lengths, segments
from synth.regimes.smoothing import smooth_labels
from synth.errors import ConfigError


def test_defaults_follow_the_paper():
    config = RegimesConfig()
    assert (config.feature, config.method, config.ks) == ("saliency", "kmeans", (2, 3, 4, 5, 6))
    assert (config.pca_variance, config.window, config.min_len, config.smoothing) == (0.95, 5, 3, True)
    assert config.k is None and not config.fixed_k
    assert config.ks_to_fit == (2, 3, 4, 5, 6)


def test_every_field_has_a_docstring():
    import ast
    import inspect

    import synth.regimes.config as module

    tree = ast.parse(inspect.getsource(module))
    body = next(n for n in tree.body if isinstance(n, ast.ClassDef) and n.name == "RegimesConfig").body
    documented = {
        a.target.id
        for a, b in zip(body, body[1:])
        if isinstance(a, ast.AnnAssign) and isinstance(b, ast.Expr) and isinstance(b.value, ast.Constant)
    }
    assert documented == {f.name for f in dataclasses.fields(RegimesConfig)}


def test_derived_values_are_properties():
    config = RegimesConfig(ks=[2, 4], k=3)
    assert config.ks == (2, 4)  # lists are coerced to tuples: the config stays hashable
    assert config.fixed_k and config.ks_to_fit == (2, 3, 4)
    assert not RegimesConfig(feature="random", k=2).needs_features
    hash(config)
    with pytest.raises(dataclasses.FrozenInstanceError):
        config.k = 4  # type: ignore[misc]


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"feature": "saliencey"}, r"regimes.feature: expected one of .*got 'saliencey'.*Did you mean: `saliency`"),
        ({"method": "gmm"}, r"regimes.method: expected one of 'kmeans', 'hmm', got 'gmm'"),
        ({"random_mode": "episode"}, r"regimes.random_mode: expected one of 'segment', 'frame'"),
        ({"ks": ()}, r"regimes.ks: expected a non-empty list of integers >= 2, got \(\)"),
        ({"ks": (1, 2)}, r"regimes.ks: expected an integer >= 2, got 1"),
        ({"ks": (2, 2)}, r"regimes.ks: expected distinct K values, got \[2, 2\]"),
        ({"k": 1}, r"regimes.k: expected an integer >= 2, got 1"),
        ({"k": True}, r"regimes.k: expected an integer >= 2, got True"),
        ({"pca_variance": 0.0}, r"regimes.pca_variance: expected a fraction in \(0, 1\], got 0.0"),
        ({"pca_variance": 95}, r"regimes.pca_variance: expected a fraction in \(0, 1\], got 95"),
        ({"smoothing": "yes"}, r"regimes.smoothing: expected true or false, got 'yes'"),
        ({"window": 4}, r"regimes.window: expected an odd window \(centred on the frame\), got 4"),
        ({"window": 0}, r"regimes.window: expected an integer >= 1, got 0"),
        ({"min_len": 0}, r"regimes.min_len: expected an integer >= 1, got 0"),
        ({"silhouette_sample": 10}, r"regimes.silhouette_sample: expected an integer >= 100, got 10"),
        ({"random_segment_mean": 2.0}, r"regimes.random_segment_mean: expected a number >= random_segment_min \(3\)"),
        ({"n_init": 0}, r"regimes.n_init: expected an integer >= 1, got 0"),
        ({"hmm_iter": 0}, r"regimes.hmm_iter: expected an integer >= 1, got 0"),
        ({"seed": -1}, r"regimes.seed: expected an integer >= 0, got -1"),
        ({"method": "hmm"}, r"regimes.k: method='hmm' needs a fixed number of states, got k=None"),
        ({"feature": "random"}, r"regimes.k: feature='random' needs the K"),
        ({"feature": "random", "k": 2, "method": "hmm"}, r"regimes.method: feature='random' draws labels"),
    ],
)
def test_invalid_values_raise_config_error(overrides, message):
    with pytest.raises(ConfigError, match=message):
        RegimesConfig(**overrides)


# ---------------------------------------------------------------- discover_regimes


def planted_regimes(seed: int = 0):
    """Episodes walking through 3 well-separated 'saliency' regimes, with 5% flicker."""
    rng = np.random.default_rng(seed)
    centres = rng.normal(0.0, 2.0, size=(3, 147))
    lengths = [60] * 12
    truth = np.concatenate([np.repeat([0, 1, 2], 20) for _ in lengths])
    flicker = rng.random(len(truth)) < 0.05
    shown = np.where(flicker, rng.integers(0, 3, len(truth)), truth)
    maps = centres[shown] + rng.normal(0.0, 0.5, size=(len(truth), 147))
    return maps.reshape(-1, 7, 7, 3), episode_starts_from_lengths(lengths), truth


def test_discover_regimes_kmeans_selects_k_and_smooths():
    maps, s, truth = planted_regimes()
    result = discover_regimes(maps, s, RegimesConfig(n_init=1))
    assert result.selected_k == 3 and result.k == 3
    assert result.explained_variance_ratio.sum() >= 0.95
    assert result.embedding.shape[0] == len(truth)
    np.testing.assert_array_equal(result.labels, smooth_labels(result.raw_labels, s, 5, 3))
    assert segments(result.labels, s)[1].min() >= 3
    assert len(segments(result.labels, s)[0]) < len(segments(result.raw_labels, s)[0])
    again = discover_regimes(maps, s, RegimesConfig(n_init=1), threads=1)  # threads never change labels
    np.testing.assert_array_equal(result.raw_labels, again.raw_labels)
    np.testing.assert_array_equal(result.labels, again.labels)


def test_discover_regimes_forced_k_no_smoothing_hmm_and_random():
    maps, s, _ = planted_regimes(seed=1)
    forced = discover_regimes(maps, s, RegimesConfig(k=4, ks=(2, 3), smoothing=False, n_init=1))
    assert forced.k == 4 and forced.selected_k == 3 and forced.sweep.ks == (2, 3, 4)
    np.testing.assert_array_equal(forced.labels, forced.raw_labels)
    hmm = discover_regimes(maps, s, RegimesConfig(method="hmm", k=3, hmm_iter=10))
    assert hmm.k == 3 and hmm.sweep is None and hmm.selected_k is None
    assert hmm.raw_labels.max() <= 2 and np.isfinite(hmm.silhouette)
    rand = discover_regimes(None, s, RegimesConfig(feature="random", k=3))
    assert rand.embedding is None and np.isnan(rand.silhouette) and rand.raw_labels.max() <= 2
    with pytest.raises(ValueError, match="expected features for the 720 frames"):
        discover_regimes(maps[:-1], s, RegimesConfig())
