"""Smoothing maths on hand-made label sequences, and its properties under hypothesis."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from synth.regimes.episodes import episode_lengths, episode_slices, episode_starts_from_lengths, segments
from synth.regimes.smoothing import majority_filter, merge_short_segments, smooth_labels


def starts(*lengths: int) -> np.ndarray:
    return episode_starts_from_lengths(lengths)


def arr(*values: int) -> np.ndarray:
    return np.array(values, dtype=np.int64)


# ---------------------------------------------------------------- episodes and segments


def test_episode_helpers_round_trip():
    s = starts(3, 1, 4)
    assert s.astype(int).tolist() == [1, 0, 0, 1, 1, 0, 0, 0]
    assert episode_lengths(s).tolist() == [3, 1, 4]
    assert episode_slices(s) == [slice(0, 3), slice(3, 4), slice(4, 8)]


def test_frame_zero_always_starts_an_episode():
    assert episode_lengths(np.array([0, 0, 1, 0])).tolist() == [2, 2]


def test_segments_split_at_episode_boundaries_even_without_label_change():
    seg_starts, seg_lengths, values = segments(arr(1, 1, 1, 1), starts(2, 2))
    assert seg_starts.tolist() == [0, 2]
    assert seg_lengths.tolist() == [2, 2]
    assert values.tolist() == [1, 1]


def test_bad_shapes_and_dtypes_raise():
    with pytest.raises(ValueError, match="episode_starts of the labels' shape"):
        majority_filter(arr(0, 1, 0), starts(2), 3)
    with pytest.raises(ValueError, match="integer labels"):
        majority_filter(np.array([0.0, 1.0]), starts(2), 3)
    with pytest.raises(ValueError, match="odd window"):
        majority_filter(arr(0, 1), starts(2), 4)
    with pytest.raises(ValueError, match="min_len >= 1"):
        merge_short_segments(arr(0, 1), starts(2), 0)
    with pytest.raises(ValueError, match="episode lengths >= 1"):
        episode_starts_from_lengths([3, 0])


# ---------------------------------------------------------------- majority filter


def test_majority_filter_removes_isolated_flicker():
    assert majority_filter(arr(0, 0, 1, 0, 0, 1, 1), starts(7), 3).tolist() == [0, 0, 0, 0, 0, 1, 1]


def test_majority_filter_window_is_truncated_at_episode_boundaries():
    # Crossing the boundary, frame 2's 5-window would be [0, 1, 0, 1, 1] -> 1.
    assert majority_filter(arr(0, 1, 0, 1, 1), starts(3, 2), 5).tolist() == [0, 0, 0, 1, 1]
    # The same labels as one episode do flip frame 2.
    assert majority_filter(arr(0, 1, 0, 1, 1), starts(5), 5).tolist()[2] == 1


def test_majority_filter_tie_keeps_own_label():
    # Edge windows [0, 1] and [1, 0] are ties: each frame keeps its own label.
    assert majority_filter(arr(0, 1, 1, 0), starts(4), 3).tolist() == [0, 1, 1, 0]


def test_majority_filter_tie_without_own_label_goes_to_smallest():
    # Frame 2 (label 2) sees {1: 2, 2: 1, 0: 2}: 0 and 1 tie, 2 is not among them -> 0.
    assert majority_filter(arr(1, 1, 2, 0, 0), starts(5), 5).tolist() == [1, 1, 0, 0, 0]


def test_majority_filter_window_one_and_arbitrary_label_values():
    labels = arr(7, 3, 7, 3)
    assert majority_filter(labels, starts(4), 1).tolist() == [7, 3, 7, 3]
    assert majority_filter(arr(7, 3, 7, 7), starts(4), 3).tolist() == [7, 7, 7, 7]


# ---------------------------------------------------------------- segment merge


def test_merge_short_segment_goes_to_longer_neighbour():
    assert merge_short_segments(arr(0, 0, 0, 2, 1, 1, 1, 1), starts(8), 3).tolist() == [0, 0, 0, 1, 1, 1, 1, 1]


def test_merge_tie_between_neighbours_goes_left():
    assert merge_short_segments(arr(0, 0, 0, 2, 1, 1, 1), starts(7), 3).tolist() == [0, 0, 0, 0, 1, 1, 1]


def test_merge_short_segment_at_episode_start_and_end():
    # Short segments at the start ([1]) and at the end ([2, 2]) have one neighbour each.
    labels = arr(1, 0, 0, 0, 0, 2, 2)
    assert merge_short_segments(labels, starts(7), 3).tolist() == [0] * 7


def test_merge_never_absorbs_across_episodes():
    # Episode 1 ends with a short [1]; episode 2 starts with 1s, but the merge stays inside.
    labels = arr(0, 0, 0, 1, 1, 1, 1)
    assert merge_short_segments(labels, starts(4, 3), 3).tolist() == [0, 0, 0, 0, 1, 1, 1]


def test_episode_shorter_than_min_len_becomes_its_majority_label():
    labels = arr(0, 0, 0, 2, 1, 2, 5, 3)
    # Episodes [0 0 0], [2 1] (tie -> smallest, 1), [2], [5 3] (tie -> 3): the short ones collapse.
    out = merge_short_segments(labels, starts(3, 2, 1, 2), 3)
    assert out.tolist() == [0, 0, 0, 1, 1, 2, 3, 3]


def test_merge_takes_the_shortest_segment_first_and_fuses_equal_neighbours():
    # Runs 3,1,2,3. The 1-run goes left (3 > 2); then [2, 2] sits between two 0-runs and all fuse.
    assert merge_short_segments(arr(0, 0, 0, 1, 2, 2, 0, 0, 0), starts(9), 3).tolist() == [0] * 9
    # Runs 3,2,1,3: the 1-run [2] joins the longer right run; then [1, 1] (2) joins the 4-run.
    labels = arr(0, 0, 0, 1, 1, 2, 3, 3, 3)
    assert merge_short_segments(labels, starts(9), 3).tolist() == [0, 0, 0, 3, 3, 3, 3, 3, 3]


def test_merge_min_len_one_is_identity():
    labels = arr(0, 1, 0, 2)
    assert merge_short_segments(labels, starts(4), 1).tolist() == labels.tolist()


# ---------------------------------------------------------------- composition


def test_smooth_labels_is_filter_then_merge():
    raw = arr(0, 1, 0, 0, 1, 0, 1, 1, 1, 1, 2, 2, 0, 2)
    s = starts(10, 4)
    expected = merge_short_segments(majority_filter(raw, s, 5), s, 3)
    assert smooth_labels(raw, s, 5, 3).tolist() == expected.tolist()
    assert smooth_labels(raw, s, 5, 3).tolist() == [0, 0, 0, 0, 0, 1, 1, 1, 1, 1, 2, 2, 2, 2]


# ---------------------------------------------------------------- references and properties


def reference_majority(labels: np.ndarray, s: np.ndarray, window: int) -> list[int]:
    out = []
    half = window // 2
    for sl in episode_slices(s):
        for t in range(sl.start, sl.stop):
            win = labels[max(sl.start, t - half) : min(sl.stop, t + half + 1)].tolist()
            best = max(win.count(v) for v in win)
            tied = sorted({v for v in win if win.count(v) == best})
            out.append(int(labels[t]) if labels[t] in tied else tied[0])
    return out


def reference_merge(labels: np.ndarray, s: np.ndarray, min_len: int) -> list[int]:
    """The documented rule, written the slow obvious way (runs recomputed after each merge)."""
    out: list[int] = []
    for sl in episode_slices(s):
        ep = labels[sl].tolist()
        if len(ep) < min_len:
            values, counts = np.unique(ep, return_counts=True)
            out += [int(values[np.argmax(counts)])] * len(ep)
            continue
        while True:
            runs = []  # [start, length, value]
            for t, v in enumerate(ep):
                if runs and runs[-1][2] == v:
                    runs[-1][1] += 1
                else:
                    runs.append([t, 1, v])
            short = [i for i, r in enumerate(runs) if r[1] < min_len]
            if not short or len(runs) == 1:
                break
            i = min(short, key=lambda j: (runs[j][1], runs[j][0]))
            left = runs[i - 1] if i > 0 else None
            right = runs[i + 1] if i + 1 < len(runs) else None
            target = left if right is None or (left is not None and left[1] >= right[1]) else right
            start, length, _ = runs[i]
            ep[start : start + length] = [target[2]] * length
        out += ep
    return out


episodes = st.lists(st.lists(st.integers(0, 3), min_size=1, max_size=25), min_size=1, max_size=6)


@settings(max_examples=300, deadline=None)
@given(episodes, st.sampled_from([1, 3, 5, 7]))
def test_majority_filter_matches_reference(eps, window):
    labels = np.array([v for ep in eps for v in ep], dtype=np.int64)
    s = starts(*[len(ep) for ep in eps])
    assert majority_filter(labels, s, window).tolist() == reference_majority(labels, s, window)


@settings(max_examples=300, deadline=None)
@given(episodes, st.integers(1, 6))
def test_merge_matches_reference(eps, min_len):
    labels = np.array([v for ep in eps for v in ep], dtype=np.int64)
    s = starts(*[len(ep) for ep in eps])
    assert merge_short_segments(labels, s, min_len).tolist() == reference_merge(labels, s, min_len)


@settings(max_examples=300, deadline=None)
@given(episodes, st.sampled_from([1, 3, 5, 7]), st.integers(1, 6))
def test_after_smoothing_every_segment_is_at_least_min_len(eps, window, min_len):
    labels = np.array([v for ep in eps for v in ep], dtype=np.int64)
    s = starts(*[len(ep) for ep in eps])
    smoothed = smooth_labels(labels, s, window, min_len)
    seg_starts, seg_lengths, _ = segments(smoothed, s)
    episode_of_segment = (np.cumsum(s) - 1)[seg_starts]
    for e, ep in enumerate(eps):
        in_episode = seg_lengths[episode_of_segment == e]
        if len(ep) >= min_len:
            assert in_episode.min() >= min_len
        else:
            assert len(in_episode) == 1
    # Labels only ever come from the episode's own raw labels.
    for sl, ep in zip(episode_slices(s), eps):
        assert set(smoothed[sl].tolist()) <= set(ep)


@settings(max_examples=200, deadline=None)
@given(episodes, st.sampled_from([1, 3, 5]), st.integers(1, 5))
def test_smoothing_never_crosses_episode_boundaries(eps, window, min_len):
    labels = np.array([v for ep in eps for v in ep], dtype=np.int64)
    s = starts(*[len(ep) for ep in eps])
    together = smooth_labels(labels, s, window, min_len).tolist()
    apart = [
        v for ep in eps for v in smooth_labels(np.array(ep), starts(len(ep)), window, min_len).tolist()
    ]
    assert together == apart


def test_smoothing_scales_to_flickering_long_episodes():
    rng = np.random.default_rng(0)
    labels = rng.integers(0, 6, size=20_000)
    s = starts(5_000, 5_000, 10_000)
    smoothed = smooth_labels(labels, s, 5, 3)
    _, seg_lengths, _ = segments(smoothed, s)
    assert seg_lengths.min() >= 3
