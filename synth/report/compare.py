"""A report's numbers, machine-readable (``numbers.json``), and the comparison of two reports' numbers.

``numbers.json`` beside REPORT.md holds every number cell of every table of the report, keyed
``"<section> | <row> | <column>"`` (the section is the nearest heading above the table, the row
its first cell), as the report prints it, and the key of every run the report read. Cells that
differ between two runs of the same key by nature are left out: run keys (compared on their own),
finish times, durations, step rates, wall-clock minutes; so is the Provenance table.

``synth report -p quick --compare reports/quick`` compares the report it just wrote with the
committed one and prints one line, "reproduced: all N numbers equal ..." or "differs: M of N
numbers ...", with the first differences and whether the run keys are equal.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

from synth.artifacts import load_json
from synth.errors import ConfigError

NUMBERS_FILE = "numbers.json"
#: Column headers whose cells are not results: they differ between two runs of one key.
VOLATILE_COLUMN = re.compile(r"^keys?$|finished|started|duration|steps/s|\bfps\b|seconds|wall|minutes|\(s\)$", re.I)
#: Sections left out whole (timings and keys only).
VOLATILE_SECTIONS = ("Provenance",)
#: Wall-clock parts of a cell ("40,960 / 3.1 min" keeps "40,960").
WALL_CLOCK = re.compile(r"\s*/\s*[\d.]+\s*min\b")
#: Differences listed in the comparison line.
SHOWN = 3


def _cells(line: str) -> list[str]:
    return [c.strip() for c in line.strip().strip("|").split("|")]


def table_numbers(md_lines: list[str]) -> dict[str, str]:
    """Every number cell of the Markdown tables in ``md_lines``, keyed ``section | row | column``.

    >>> table_numbers(["## Eval", "", "| row | SR | key | train steps/s |", "|---|---|---|---|",
    ...                "| a | 3.0 | `k1` | 812 |", "| b | - | `k2` | 790 |"])
    {'Eval | a | SR': '3.0'}
    """
    out: dict[str, str] = {}
    section, header, seen_sections = "", None, {}
    seen_rows: dict[str, int] = {}
    for i, line in enumerate(md_lines):
        if line.startswith("#"):
            title = line.lstrip("#").strip()
            seen_sections[title] = seen_sections.get(title, 0) + 1
            section = title if seen_sections[title] == 1 else f"{title} #{seen_sections[title]}"
            header = None
            continue
        if not line.startswith("|"):
            header = None
            continue
        if header is None:
            if i + 1 < len(md_lines) and md_lines[i + 1].startswith("|-"):
                header, seen_rows = _cells(line), {}
            continue
        if line.startswith("|-") or any(section.startswith(s) for s in VOLATILE_SECTIONS):
            continue
        cells = _cells(line)
        row = cells[0]
        seen_rows[row] = seen_rows.get(row, 0) + 1
        if seen_rows[row] > 1:
            row = f"{row} #{seen_rows[row]}"
        for column, cell in zip(header[1:], cells[1:]):
            cell = WALL_CLOCK.sub("", cell)
            if VOLATILE_COLUMN.search(column) or not re.search(r"\d", cell):
                continue
            out[f"{section} | {row} | {column}"] = cell
    return out


@dataclass(frozen=True)
class Comparison:
    """The numbers of a report against a reference's."""

    total: int
    differing: list[tuple[str, str | None, str | None]]
    keys_total: int
    keys_differing: int
    reference: str
    machines: tuple[list[str], list[str]] = ([], [])
    """The CPUs (``vendor: model``) the runs of this report and of the reference were made on."""

    @property
    def reproduced(self) -> bool:
        return not self.differing

    def line(self) -> str:
        """The one line ``synth report --compare`` prints."""
        keys = (f"run keys: all {self.keys_total} equal the reference's" if not self.keys_differing
                else f"run keys: {self.keys_differing} of {self.keys_total} differ from the reference's "
                     "(another config, code or numerics profile)")
        if self.reproduced:
            return f"reproduced: all {self.total} numbers equal the committed reference ({self.reference}); {keys}"
        shown = "; ".join(f"{key}: {'missing' if mine is None else mine} here, "
                          f"{'missing' if theirs is None else theirs} in the reference"
                          for key, mine, theirs in self.differing[:SHOWN])
        more = f"; and {len(self.differing) - SHOWN} more" if len(self.differing) > SHOWN else ""
        return (f"differs: {len(self.differing)} of {self.total} numbers differ from the committed reference "
                f"({self.reference}): {shown}{more}; {keys}{self._vendors()}")

    def _vendors(self) -> str:
        """Where the two reports' runs were made on CPUs of other vendors: named, with what it means."""
        mine, theirs = ({m.split(":", 1)[0] for m in side} for side in self.machines)
        if not mine or not theirs or mine == theirs:
            return ""
        return (f"; the reference ran on {', '.join(self.machines[1])} and this report on {', '.join(self.machines[0])}: "
                "under the same keys the numerics profile should give the same bytes on both vendors' CPUs, so a "
                "difference there is a numerics bug (README, Numerics; `synth inspect KEY` names what each run ran)")


def read_numbers(folder: str | Path) -> dict:
    """A report folder's ``numbers.json``.

    Raises:
        ConfigError: The folder has none (not a report, or one written before reports carried their numbers).
    """
    path = Path(folder) / NUMBERS_FILE
    if not path.is_file():
        hint = (" (a report written before reports carried their numbers: rebuild it with `synth report --out`)"
                if (Path(folder) / "REPORT.md").is_file() else "")
        raise ConfigError(f"no reference to compare with: {path} does not exist{hint}")
    return load_json(path)


def compare(mine: dict, theirs: dict, reference: str) -> Comparison:
    """Compare two ``numbers.json`` contents cell by cell (and their run keys node by node).

    >>> a = {"numbers": {"t | a | SR": "3.0", "t | b | SR": "4.0"}, "keys": {"x": "k"}}
    >>> compare(a, a, "ref").line()
    "reproduced: all 2 numbers equal the committed reference (ref); run keys: all 1 equal the reference's"
    >>> b = {"numbers": {"t | a | SR": "3.5"}, "keys": {"x": "k2"}}
    >>> compare(a, b, "ref").line()[:95]
    'differs: 2 of 2 numbers differ from the committed reference (ref): t | a | SR: 3.0 here, 3.5 in'
    """
    ours, ref = mine.get("numbers", {}), theirs.get("numbers", {})
    names = list(dict.fromkeys([*ref, *ours]))
    differing = [(n, ours.get(n), ref.get(n)) for n in names if ours.get(n) != ref.get(n)]
    my_keys, ref_keys = mine.get("keys", {}), theirs.get("keys", {})
    nodes = set(my_keys) | set(ref_keys)
    return Comparison(total=len(names), differing=differing, keys_total=len(nodes),
                      keys_differing=sum(my_keys.get(n) != ref_keys.get(n) for n in nodes), reference=reference,
                      machines=(mine.get("machines", []), theirs.get("machines", [])))


def machines(runs) -> list[str]:
    """The CPUs the runs were made on, ``vendor: model``, from their manifests' numerics records."""
    found = set()
    for run in runs:
        record = run.manifest.get("numerics") or {}
        if record.get("cpu_vendor") or record.get("cpu_model"):
            found.add(f"{record.get('cpu_vendor', '?')}: {record.get('cpu_model', '?')}")
    return sorted(found)
