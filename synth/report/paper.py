"""The chapter's numbers, read from ``paper.yaml`` beside this module.

A report prints a table's numbers only where the env of its runs is the env the chapter
measured them on: :func:`paper_entry` returns None for any other env, so a report on
KeyCorridorS3R1 shows no KeyCorridorS3R3 column and no FourRooms prose.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from synth.errors import ConfigError, did_you_mean

PAPER_FILE = Path(__file__).with_name("paper.yaml")


@dataclass(frozen=True)
class PaperEntry:
    """One table of the chapter on one env.

    Attributes:
        table: The table's id in ``paper.yaml`` (``"5.4"``, ``"masking"``, ...).
        env_id: The env the chapter measured it on.
        source: Where in the chapter the numbers are.
        columns: Row fields in print order.
        rows: Row label -> field -> the chapter's text for it.
        note: The chapter's prose for this table and env ("" if none).
    """

    table: str
    env_id: str
    source: str
    columns: tuple[str, ...]
    rows: dict[str, dict[str, str]] = field(default_factory=dict)
    note: str = ""

    def cell(self, row: str, sep: str = " / ") -> str:
        """The row's fields joined in column order, ``—`` where the chapter has no such row.

        >>> PaperEntry("t", "E", "s", ("a", "b"), {"x": {"a": "1", "b": "2"}}).cell("x")
        '1 / 2'
        """
        values = self.rows.get(row)
        if values is None:
            return "—"
        return sep.join(str(values.get(c, "—")) for c in self.columns)

    @property
    def short_env(self) -> str:
        """``MiniGrid-KeyCorridorS3R3-v0`` -> ``KeyCorridorS3R3``."""
        return self.env_id.removeprefix("MiniGrid-").removesuffix("-v0")


@functools.lru_cache(maxsize=None)
def _tables(path: Path = PAPER_FILE) -> dict:
    return yaml.safe_load(path.read_text()) or {}


def paper_tables() -> list[str]:
    """Ids of the chapter's tables in ``paper.yaml``."""
    return list(_tables())


def paper_envs(table: str) -> list[str]:
    """The envs ``table`` gives numbers for, in the chapter's order (``any``, its summary row, left out)."""
    return [env for env in (_tables().get(str(table), {}).get("envs") or {}) if env != "any"]


def paper_entry(table: str, env_id: str | None) -> PaperEntry | None:
    """The chapter's numbers of ``table`` on ``env_id``; None where the chapter has none for that env.

    Raises:
        ConfigError: ``table`` is not in ``paper.yaml`` (a misspelt ``paper:`` in a pipeline).
    """
    tables = _tables()
    if str(table) not in tables:
        raise ConfigError(f"no paper table `{table}` in {PAPER_FILE.name}.{did_you_mean(str(table), tables)} "
                          f"Tables: {', '.join(tables)}")
    spec = tables[str(table)]
    entry = (spec.get("envs") or {}).get(env_id or "")
    if entry is None:
        return None
    rows = {str(k): {c: str(v) for c, v in r.items()} for k, r in (entry.get("rows") or {}).items()}
    return PaperEntry(str(table), str(env_id), spec.get("source", ""), tuple(spec.get("columns", ())), rows,
                      str(entry.get("note", "")))
