"""Action-conditioned saliency S_t = Norm(|d pi_T(a_t | o_t) / d o_t|) and the masking check.

Pure functions on arrays and modules: no paths, no prints.

Saliency is captum's :class:`~captum.attr.Saliency` on the teacher's softmax probability of
the chosen action (``target = a_t``), absolute gradient, so a map has the observation's
shape (7x7x3 for MiniGrid: object, colour and state channel of every cell).

Normalisation (``Norm``) is per frame. The default, ``"max"``, divides each frame's map by
its largest component, so every map lies in [0, 1] with its most salient component at 1
(a frame whose gradient is zero everywhere stays all zeros). ``"sum"`` divides by the
frame's total instead (maps sum to 1); ``"none"`` keeps the raw absolute gradients.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Literal

import numpy as np
import torch

Norm = Literal["max", "sum", "none"]


def normalise(maps: np.ndarray, norm: Norm = "max") -> np.ndarray:
    """Per-frame normalisation of saliency maps ``(N, ...)``.

    >>> normalise(np.array([[1.0, 3.0], [0.0, 0.0]]), "max").tolist()
    [[0.3333333333333333, 1.0], [0.0, 0.0]]
    """
    if norm == "none":
        return maps
    flat = maps.reshape(len(maps), -1)
    scale = flat.max(axis=1) if norm == "max" else flat.sum(axis=1)
    if norm not in ("max", "sum"):
        raise ValueError(f"norm: expected 'max', 'sum' or 'none', got {norm!r}")
    scale = np.where(scale > 0, scale, 1.0)
    return (flat / scale[:, None]).reshape(maps.shape).astype(maps.dtype)


def saliency_maps(forward_func: Callable[[torch.Tensor], torch.Tensor], obs: np.ndarray,
                  targets: np.ndarray, *, norm: Norm = "max", batch_size: int = 4096,
                  progress: Callable[[int], None] | None = None) -> np.ndarray:
    """Saliency of ``forward_func(obs)[i, targets[i]]`` for every frame, batched.

    Args:
        forward_func: Maps a float batch of observations to action probabilities ``(N, A)``.
        obs: Observations ``(N, ...)`` (any numeric dtype; used as float32).
        targets: The action whose probability is attributed, one per frame.
        norm: Per-frame normalisation (see the module docstring).
        batch_size: Frames per captum call.
        progress: Called with the number of frames of each finished batch.

    Returns:
        float32 maps of ``obs``'s shape.

    >>> w = torch.tensor([[1.0, -2.0], [0.5, 0.0]])
    >>> f = lambda x: x @ w  # a linear "policy": d f[:, 1] / d x = w[:, 1]
    >>> saliency_maps(f, np.ones((1, 2)), np.array([1]), norm="none").tolist()
    [[2.0, 0.0]]
    """
    from captum.attr import Saliency

    explainer = Saliency(forward_func)
    out = np.empty(obs.shape, dtype=np.float32)
    for start in range(0, len(obs), batch_size):
        stop = min(start + batch_size, len(obs))
        x = torch.as_tensor(obs[start:stop], dtype=torch.float32).requires_grad_()
        t = torch.as_tensor(targets[start:stop], dtype=torch.long)
        grads = explainer.attribute(x, target=t, abs=True)
        out[start:stop] = grads.detach().numpy()
        if progress is not None:
            progress(stop - start)
    return normalise(out, norm)


def masked_count(frame_shape: tuple[int, ...], fraction: float) -> int:
    """How many of a frame's components a ``fraction`` mask covers: round(fraction * size).

    >>> masked_count((7, 7, 3), 0.2)
    29
    """
    return int(round(fraction * int(np.prod(frame_shape))))


def top_fraction_mask(saliency: np.ndarray, fraction: float) -> np.ndarray:
    """Boolean mask of the ``fraction`` most salient components of each frame.

    Exactly :func:`masked_count` components per frame are True; ties are broken towards
    the lower flat index, so the mask is deterministic.

    >>> top_fraction_mask(np.array([[0.1, 0.9, 0.5, 0.0]]), 0.5).tolist()
    [[False, True, True, False]]
    """
    n = len(saliency)
    flat = saliency.reshape(n, -1)
    k = masked_count(saliency.shape[1:], fraction)
    order = np.argsort(-flat, axis=1, kind="stable")[:, :k]
    mask = np.zeros(flat.shape, dtype=bool)
    np.put_along_axis(mask, order, True, axis=1)
    return mask.reshape(saliency.shape)


def random_fraction_mask(shape: tuple[int, ...], fraction: float, rng: np.random.Generator) -> np.ndarray:
    """Boolean mask of ``fraction`` components per frame chosen uniformly at random.

    Same count per frame as :func:`top_fraction_mask`, for the random-masking control.
    """
    n, size = shape[0], int(np.prod(shape[1:]))
    k = masked_count(shape[1:], fraction)
    order = np.argsort(rng.random((n, size)), axis=1)[:, :k]
    mask = np.zeros((n, size), dtype=bool)
    np.put_along_axis(mask, order, True, axis=1)
    return mask.reshape(shape)


def unseen_codes(channels: int = 3) -> np.ndarray:
    """Per-channel codes that mean "nothing seen here" in MiniGrid's ``(object, colour, state)`` encoding.

    Object: ``OBJECT_TO_IDX["unseen"]`` (0, MiniGrid's own code for a cell outside the view).
    Colour and state have no "unseen" code, and 0 is a real one in both (red; an open door), so
    they get the first out-of-vocabulary code: ``len(COLOR_TO_IDX)`` (6) and ``len(STATE_TO_IDX)`` (3).

    >>> unseen_codes().tolist()
    [0, 6, 3]
    """
    from minigrid.core.constants import COLOR_TO_IDX, OBJECT_TO_IDX, STATE_TO_IDX

    if channels != 3:
        raise ValueError(f"unseen codes: expected MiniGrid's 3 channels (object, colour, state), got {channels}")
    return np.array([OBJECT_TO_IDX["unseen"], len(COLOR_TO_IDX), len(STATE_TO_IDX)], dtype=np.int64)


def mask_fill(value: int | str, frame_shape: tuple[int, ...]) -> np.ndarray | int:
    """What masked components receive: a constant, or ``"unseen"``'s per-channel codes (last axis)."""
    if value == "unseen":
        return unseen_codes(frame_shape[-1])
    if isinstance(value, str):
        raise ValueError(f"mask_value: expected an integer or 'unseen', got {value!r}")
    return value


def apply_mask(obs: np.ndarray, mask: np.ndarray, value) -> np.ndarray:
    """``obs`` with the masked components replaced by ``value`` (a copy, same dtype).

    ``value`` is a number, or an array broadcast against ``obs`` (per-channel codes on the last axis).

    >>> apply_mask(np.zeros((1, 2, 3), int), np.array([[[1, 1, 1], [0, 0, 0]]], bool), np.array([0, 6, 3])).tolist()
    [[[0, 6, 3], [0, 0, 0]]]
    """
    out = obs.copy()
    out[mask] = np.broadcast_to(np.asarray(value, dtype=obs.dtype), obs.shape)[mask]
    return out
