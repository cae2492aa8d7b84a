"""Routing on labelled BrowserEnv states, as pure functions (Section 5.7, "BrowserEnv Transfer Evaluation").

The chapter reads its specialists off labelled form states (a text field focused, the cursor over the
submit button, page 2 of a multi-page form: 62% / 71% / 58% activation of one specialist each) and
names one failure: a forced return interrupting a field -> submit sequence. Both are computed here
from per-step arrays: the acting unit of each state, the state's labels, the step's action name and
the calls' start steps.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def activation_shares(units: np.ndarray, mask: np.ndarray, k: int) -> np.ndarray:
    """Share of the states selected by ``mask`` on which each of the ``k`` units acted (zeros if none).

    >>> activation_shares(np.array([0, 1, 1, 2]), np.array([True, True, True, False]), 3).round(3).tolist()
    [0.333, 0.667, 0.0]
    """
    units, mask = np.asarray(units, np.int64), np.asarray(mask, bool)
    if not mask.any():
        return np.zeros(k)
    counts = np.bincount(units[mask], minlength=k)
    return counts / counts.sum()


def label_table(units: np.ndarray, labels: dict[str, np.ndarray], k: int) -> dict[str, dict]:
    """For each label: states, each unit's share, the top unit, its share and its share over all states
    (the top unit's base rate: a share is specialisation only where it exceeds this)."""
    overall = activation_shares(units, np.ones(len(units), bool), k)
    out = {}
    for name, mask in labels.items():
        shares = activation_shares(units, mask, k)
        top = int(shares.argmax())
        out[name] = {"states": int(np.asarray(mask, bool).sum()), "shares": shares.tolist(), "top_unit": top,
                     "top_share": float(shares[top]), "top_overall_share": float(overall[top])}
    return out


def field_submit_sequences(actions: Sequence[str], text_focus: Sequence[bool], terminated: bool) -> list[tuple[int, int]]:
    """The field -> submit sequence of an episode: ``(last step typing into a text field, submit step)``.

    Steps index actions. An episode holds a sequence when it ended with a submission (``terminated``:
    the form task ends an episode only on a submit) after some typing into a focused text field; its
    submit step is the last one. ``text_focus[t]`` labels the state the action of step ``t`` was taken in.

    >>> field_submit_sequences(["type:a", "move_down", "click"], [True, True, True], True)
    [(0, 2)]
    >>> field_submit_sequences(["type:a", "move_down"], [True, True], False)
    []
    """
    if not terminated or not actions:
        return []
    submit = len(actions) - 1
    typed = [t for t in range(submit) if actions[t].startswith("type:") and text_focus[t]]
    return [(typed[-1], submit)] if typed else []


def interrupted(sequence: tuple[int, int], call_starts: Sequence[int]) -> bool:
    """Whether a call boundary falls inside ``(field step, submit step]``: the unit that typed the value is
    not the one that submits, because a return (forced, under ``k_min = k_max``) came in between.

    >>> interrupted((3, 8), [0, 10]), interrupted((3, 8), [0, 5, 15]), interrupted((3, 8), [0, 8])
    (False, True, True)
    """
    start, end = sequence
    return any(start < s <= end for s in call_starts)
