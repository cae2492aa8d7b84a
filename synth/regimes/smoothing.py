"""Per-episode smoothing of regime labels (Section 5.6): a majority filter, then short-segment merging.

Pure functions on ``(labels, episode_starts)`` in the conventions of :mod:`synth.regimes.episodes`:
no window and no merge ever reaches across an episode boundary. :func:`smooth_labels` is the
paper's smoothing (W=5, L_min=3), the two steps in order.
"""

from __future__ import annotations

import heapq

import numpy as np

from synth.regimes.episodes import _check_labels, _episode_start_indices, segments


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
