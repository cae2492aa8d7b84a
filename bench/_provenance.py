"""Provenance for bench/ outputs: the command, commit, package versions, machine and date.

A run in the store carries its manifest; a benchmark's output carries the same facts in a
``<output>.provenance.json`` beside it (``synth.pipeline.store.provenance``), so a number
quoted from ``reports/`` says what made it. Outputs committed before this existed have none.
"""

from __future__ import annotations

import contextlib
import sys
import time
from pathlib import Path

from synth.artifacts import save_json
from synth.pipeline.store import PROVENANCE_SUFFIX, provenance


def write_beside(path: str | Path, record: dict | None = None) -> Path:
    """Write ``<path>.provenance.json`` for the output ``path`` (``record``: default, taken now); return its path."""
    path = Path(path)
    target = path.with_name(path.name + PROVENANCE_SUFFIX)
    save_json(target, record or provenance())
    return target


class _Tee:
    """stdout that also goes to a file."""

    def __init__(self, stream, handle):
        self.stream, self.handle = stream, handle

    def write(self, text: str) -> int:
        self.handle.write(text)
        return self.stream.write(text)

    def flush(self) -> None:
        self.handle.flush()
        self.stream.flush()


@contextlib.contextmanager
def tee_output(path: str | Path | None):
    """Print as usual and, when ``path`` is given, also write what is printed to it, with provenance beside.

    >>> # with tee_output(args.out): main_body()   # python bench/bench_x.py --out reports/x/bench_x.txt
    """
    if path is None:
        yield
        return
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    record = provenance()  # taken before the run: the machine's load when it started
    with open(path, "w") as handle:
        stdout, sys.stdout = sys.stdout, _Tee(sys.stdout, handle)
        try:
            yield
        finally:
            sys.stdout = stdout
    record["finished"] = time.strftime("%Y-%m-%dT%H:%M:%S%z")
    print(f"wrote {path} and {write_beside(path, record).name}")
