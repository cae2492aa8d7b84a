"""Episodes and segments of a labelled rollout dataset (Section 5.6): the layout every regimes module shares.

Conventions shared by every function of :mod:`synth.regimes`:

- ``labels`` is a 1-D integer array of length N, one regime label per frame of the rollout
  dataset D, frames of all episodes concatenated in time order. Clusterings, the HMM and the
  random baseline all return labels in ``0..K-1`` (dtype int64), so every later stage takes
  any of them.
- ``episode_starts`` is a 1-D array of length N, true (non-zero) at the first frame of every
  episode (the SB3 rollout convention). Frame 0 always starts an episode, whatever its value.
- A *segment* is a maximal run of equal labels inside one episode; an episode boundary always
  ends a segment, even when the label does not change across it.

Nothing in the room's maths (this module, :mod:`~synth.regimes.features`,
:mod:`~synth.regimes.clustering`, :mod:`~synth.regimes.baselines`, :mod:`~synth.regimes.smoothing`,
:mod:`~synth.regimes.stats` and :mod:`~synth.regimes.core`) reads files, prints or keeps global
state; everything random takes a seed, and the same inputs with the same seed give identical outputs.
The two private helpers at the end validate these conventions for the room's other modules.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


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
