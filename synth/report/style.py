"""One look for every figure and page of a report: unit colours, unit and regime names, font sizes.

A policy graph's units are ``s0 .. s{K-1}``; unit ``s<i>`` is the specialist distilled on the
frames of regime ``i + 1`` (regimes are numbered ``1..K`` as in the chapter's Table 5.3). Every
figure (call-trace strip, regime timelines, PCA) and the HTML episode viewer colour unit ``s<i>``
and regime ``i + 1`` with ``UNIT_COLOURS[i]``, so a colour means one unit everywhere.
"""

from __future__ import annotations

import re

#: matplotlib's ``tab10``, as hex: unit ``s<i>`` (and regime ``i + 1``) is ``UNIT_COLOURS[i % 10]``.
UNIT_COLOURS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd",
                "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf")
#: The router's colour where a figure or the viewer shows it beside its units (the call stack's depth 0).
ROUTER_COLOUR = "#b8b8b8"
#: Font size (points) of captions, titles, axis labels and legends in report figures: the page's body
#: text at the width a figure is shown (REPORT.html shows figures at most 1000 px wide).
BODY_PT = 10

_UNIT = re.compile(r"^s(\d+)$")


def unit_index(unit: str) -> int | None:
    """The index ``i`` of unit ``s<i>``; None for a unit with another name (a demo's scripted units).

    >>> unit_index("s3"), unit_index("router")
    (3, None)
    """
    match = _UNIT.match(str(unit))
    return int(match.group(1)) if match else None


def unit_colour(unit: str | int) -> str:
    """The colour of unit ``s<i>`` (or of index ``i``), the same in every figure and in the viewer.

    >>> unit_colour("s0"), unit_colour(11)
    ('#1f77b4', '#ff7f0e')
    """
    index = unit if isinstance(unit, int) else unit_index(unit)
    return UNIT_COLOURS[(index or 0) % len(UNIT_COLOURS)]


def regime_name(label: int) -> str:
    """How a report names regime label ``label`` (0-based, as ``labels.npz`` stores it): number and unit.

    >>> regime_name(0)
    'regime 1 (s0)'
    """
    return f"regime {label + 1} (s{label})"
