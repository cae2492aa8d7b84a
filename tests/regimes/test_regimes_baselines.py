"""HMM and random baselines, segment statistics and the regime table."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from synth.regimes.baselines import hmm_segment, random_labels
from synth.regimes.episodes import episode_slices, episode_starts_from_lengths, segments
from synth.regimes.stats import regime_table, segment_stats


def permutation_accuracy(pred: np.ndarray, truth: np.ndarray, k: int) -> float:
    return max(np.mean(np.array(perm)[pred] == truth) for perm in itertools.permutations(range(k)))


def planted_hmm(seed: int, n_episodes: int = 20, length: int = 100, stay: float = 0.95):
    """Two sticky states with overlapping Gaussian emissions (per-frame clustering ~90%)."""
    rng = np.random.default_rng(seed)
    means = np.array([[1.2, 1.2, 0.0], [-1.2, -1.2, 0.0]])
    states, frames = [], []
    for _ in range(n_episodes):
        z = [rng.integers(2)]
        for _ in range(length - 1):
            z.append(z[-1] if rng.random() < stay else 1 - z[-1])
        z = np.array(z)
        states.append(z)
        frames.append(means[z] + rng.normal(size=(length, 3)))
    return np.concatenate(frames), np.concatenate(states), episode_starts_from_lengths([length] * n_episodes)


def test_hmm_recovers_two_planted_states():
    x, truth, s = planted_hmm(seed=0)
    labels, model = hmm_segment(x, s, 2, seed=0, n_iter=30)
    assert labels.dtype == np.int64 and labels.shape == truth.shape
    assert set(labels.tolist()) == {0, 1}
    assert permutation_accuracy(labels, truth, 2) > 0.9
    assert model.n_components == 2 and model.covariance_type == "diag"


def test_hmm_is_deterministic_and_checks_inputs():
    x, _, s = planted_hmm(seed=1, n_episodes=8)
    a, _ = hmm_segment(x, s, 2, seed=4, n_iter=10)
    b, _ = hmm_segment(x, s, 2, seed=4, n_iter=10)
    np.testing.assert_array_equal(a, b)
    with pytest.raises(ValueError, match="expected embedding"):
        hmm_segment(x[:-1], s, 2)
    with pytest.raises(ValueError, match="expected k in 2"):
        hmm_segment(x, s, 1)


def test_random_frame_mode_is_uniform_and_seeded():
    s = episode_starts_from_lengths([500] * 20)
    labels = random_labels(s, 4, seed=0, mode="frame")
    assert labels.dtype == np.int64
    shares = np.bincount(labels, minlength=4) / len(labels)
    assert np.all(np.abs(shares - 0.25) < 0.02)
    np.testing.assert_array_equal(labels, random_labels(s, 4, seed=0, mode="frame"))
    assert not np.array_equal(labels, random_labels(s, 4, seed=1, mode="frame"))


def test_random_segment_mode_has_the_documented_segment_lengths():
    lengths = [2000] * 10
    s = episode_starts_from_lengths(lengths)
    labels = random_labels(s, 3, seed=0, mode="segment", segment_mean=20.0, segment_min=3)
    seg_starts, seg_lengths, values = segments(labels, s)
    ends = seg_starts + seg_lengths
    episode_ends = np.cumsum(lengths)
    inner = ~np.isin(ends, episode_ends)  # segments not cut by their episode's end
    assert seg_lengths[inner].min() >= 3
    assert abs(seg_lengths[inner].mean() - 20.0) < 1.5
    assert set(labels.tolist()) == {0, 1, 2}
    # Adjacent segments inside an episode always differ (each boundary is a real switch).
    for sl in episode_slices(s):
        ep = labels[sl]
        assert segment_stats(ep, episode_starts_from_lengths([len(ep)])).n_segments == (
            np.count_nonzero(np.diff(ep)) + 1
        )
    np.testing.assert_array_equal(labels, random_labels(s, 3, seed=0))


def test_random_labels_checks_inputs():
    s = episode_starts_from_lengths([5])
    with pytest.raises(ValueError, match="expected k >= 2"):
        random_labels(s, 1)
    with pytest.raises(ValueError, match="mode 'segment' or 'frame'"):
        random_labels(s, 2, mode="episode")
    with pytest.raises(ValueError, match="segment_min <= segment_mean"):
        random_labels(s, 2, segment_mean=2.0, segment_min=3)


def test_segment_stats_by_hand():
    # Episodes [0 0 1 1 1] and [1 0 0]: segments 2+3 and 1+2 -> 4 segments, 2 switches.
    labels = np.array([0, 0, 1, 1, 1, 1, 0, 0])
    stats = segment_stats(labels, episode_starts_from_lengths([5, 3]))
    assert (stats.n_frames, stats.n_episodes, stats.n_segments) == (8, 2, 4)
    assert stats.mean_segment_length == 2.0
    assert stats.switches_per_100_steps == 25.0


def test_regime_table_by_hand():
    rows = regime_table(np.array([0, 0, 0, 2]), 3, silhouette_per_regime=np.array([0.5, np.nan, 0.1]))
    assert [r["frames"] for r in rows] == [3, 0, 1]
    assert [r["share_pct"] for r in rows] == [75.0, 0.0, 25.0]
    assert rows[0]["silhouette"] == 0.5 and np.isnan(rows[1]["silhouette"])
    with pytest.raises(ValueError, match=r"labels in 0..1"):
        regime_table(np.array([0, 2]), 2)
