"""Rows and tables of a report: evaluate nodes grouped by seed into rows, and the pipeline's ``report.tables``.

Nodes whose names differ only by a ``_s<seed>`` suffix (a ``matrix`` over ``seed`` names them
so) are the seeds of one row. The pipeline's ``report.tables`` groups rows into tables; a table
may name its reference teacher (a row on top) and the chapter's table that stands beside it.
The summary orders its headline by these tables and each stage's section renders them, so they
live here, below both.
"""

from __future__ import annotations

import re
from collections import defaultdict
from dataclasses import dataclass

from synth.report.context import ReportContext

SEED_SUFFIX = re.compile(r"^(?P<row>.+)_s(?P<seed>\d+)$")
#: a node name with or without its seed suffix: ``row`` is the name without it
SEEDED = re.compile(r"^(?P<row>.+?)(_s(?P<seed>\d+))?$")


@dataclass(frozen=True)
class TableSpec:
    """One table of the report: its rows (evaluate nodes without seed suffix), teacher and paper table."""

    title: str
    rows: list[str]
    teacher: str | None
    paper: str | None


def seed_groups(nodes: list[str]) -> dict[str, list[str]]:
    """Evaluate nodes by row: ``x``, ``x_s1``, ``x_s2`` are seeds of row ``x``.

    >>> seed_groups(["a", "a_s1", "b_s2"])
    {'a': ['a', 'a_s1'], 'b': ['b_s2']}
    """
    groups: dict[str, list[str]] = defaultdict(list)
    for name in nodes:
        match = SEED_SUFFIX.match(name)
        groups[match["row"] if match else name].append(name)
    return dict(groups)


def table_specs(ctx: ReportContext, groups: dict[str, list[str]]) -> list[TableSpec]:
    """The pipeline's ``report.tables``; by default one table of every row under the first teacher."""
    teachers = ctx.nodes("teacher")
    tables = ctx.pipe.report.get("tables") or {"Evaluation (Table 5.4 analogue)": list(groups)}
    specs = []
    for index, (title, spec) in enumerate(tables.items()):
        if isinstance(spec, dict):  # {rows: [...], teacher: NODE, paper: TABLE}
            specs.append(TableSpec(title, list(spec.get("rows", [])), spec.get("teacher"),
                                   str(spec["paper"]) if spec.get("paper") is not None else None))
        else:  # a list of rows: the first table carries the (first) teacher's reference row
            specs.append(TableSpec(title, list(spec), teachers[0] if teachers and index == 0 else None, None))
    return specs
