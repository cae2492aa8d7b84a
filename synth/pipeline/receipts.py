"""Receipts: a finished run's manifest and small outputs, exported into a folder meant to be committed.

The runs root does not survive a change of machine; the repository does. ``synth receipts export
-p P --out receipts/P`` copies, for each node of pipeline P with a finished run of its current
key, the run's ``manifest.json`` (verbatim: it still vouches for itself with its seal) and its
small outputs: files whose suffix is in :data:`SMALL_SUFFIXES` and whose size is at most the cap
(:data:`DEFAULT_MAX_FILE_BYTES`, ``--max-file-kib``). Weights and arrays (``.zip``, ``.pt``,
``.npz``, ...) go in only for the stages named ``whole`` (``--whole teacher``: every file of their runs,
weights too, each at most :data:`WHOLE_MAX_FILE_BYTES`), whose runs a fresh machine then reads instead of
recomputing them. Beside them ``receipt.json`` lists the files held and why each other
one was left out. The folder is laid out as a runs root (``<stage>/<key16>/``), so a store reads
it as is (:class:`synth.pipeline.store.Store` ``receipts=``): ``synth report``, ``status``,
``inspect`` and ``run`` take ``--receipts receipts/P`` (or the pipeline's ``receipts:`` key).

A receipt stands for its run wherever only its manifest and small outputs are read: a report, an
upstream whose metrics a node reads, a cached node. A node that has to run and whose input is a
receipt missing files gets that input recomputed first into the runs root (same key: the same
config, inputs, code and numerics profile), and the recomputed files are checked against the
receipt's sha256s (:func:`synth.pipeline.store.check_against_receipt`).
"""

from __future__ import annotations

import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from synth.artifacts import load_json, save_json, sha256_file
from synth.errors import ArtifactError
from synth.pipeline.store import KEY_DIR_LEN, MANIFEST, RECEIPT, Run, source_commit

if TYPE_CHECKING:
    from synth.pipeline.runner import Pipeline

#: Suffixes of the files a receipt may hold: metrics, curves, tables, figures, text.
SMALL_SUFFIXES = (".json", ".csv", ".tsv", ".md", ".txt", ".png", ".svg", ".yaml")
#: Largest file a receipt holds by default (bytes): 1 MiB.
DEFAULT_MAX_FILE_BYTES = 1 << 20
#: Largest file of a ``whole`` stage's run a receipt holds (bytes): 8 MiB.
WHOLE_MAX_FILE_BYTES = 8 << 20
#: The receipts folder's index: pipeline, export time, commit, and each node's key and files.
INDEX = "index.json"
#: Version of the receipt layout (``receipt.json``'s ``format``).
FORMAT = 1


def why_left_out(path: str, size: int, max_bytes: int, whole: bool = False) -> str | None:
    """Why a run's file is not a small output (None when it goes into the receipt); ``whole``: any file
    up to :data:`WHOLE_MAX_FILE_BYTES` goes in.

    >>> why_left_out("metrics.json", 10, 1024), why_left_out("teacher.zip", 10, 1024)
    (None, 'not a small output (.zip: weights or arrays)')
    >>> why_left_out("curve.csv", 4096, 1024)
    'over the cap (4096 B > 1024 B)'
    """
    suffix = Path(path).suffix.lower()
    if whole:
        return None if size <= WHOLE_MAX_FILE_BYTES else f"over the cap ({size} B > {WHOLE_MAX_FILE_BYTES} B)"
    if suffix not in SMALL_SUFFIXES:
        return f"not a small output ({suffix or 'no suffix'}: weights or arrays)"
    if size > max_bytes:
        return f"over the cap ({size} B > {max_bytes} B)"
    return None


@dataclass
class Export:
    """What :func:`export_receipts` wrote."""

    out: Path
    written: dict[str, str] = field(default_factory=dict)
    """Node -> key of each receipt written (or rewritten)."""
    unchanged: dict[str, str] = field(default_factory=dict)
    """Node -> key of each receipt already there, the same."""
    missing: list[str] = field(default_factory=list)
    """Nodes with no finished run of their current key (nothing to export)."""
    pruned: list[Path] = field(default_factory=list)
    """Receipts removed by ``prune``: of keys no node of the pipeline has now."""
    stale: list[Path] = field(default_factory=list)
    """Receipts of keys no node has now, left in place (``prune`` removes them)."""
    bytes: int = 0
    """Size of the files of every current receipt."""
    left_out: int = 0
    """Files of current runs left out (weights, arrays, files over the cap)."""


def export_run(run: Run, dest: Path, max_bytes: int = DEFAULT_MAX_FILE_BYTES,
               whole: bool = False) -> tuple[bool, int, int]:
    """Write ``run``'s receipt into ``dest`` (its ``<stage>/<key16>`` folder); return (changed, bytes, left out).
    ``whole``: every file, weights too (:func:`why_left_out`).

    A receipt already there with the same manifest and files is left as is (an export is incremental);
    one that differs is replaced whole. A run that recomputed the receipt's run and found every file
    equal (``receipt_check``) keeps the receipt's manifest, the first run's (its machine, its time), and is
    listed in ``receipt.json``'s ``recomputed``; files it adds (``whole``) are the same bytes. A run that is
    itself a receipt is copied with what it holds.
    """
    problems = run.verify()
    if problems:
        raise ArtifactError(f"{run.manifest.get('node')} run {run.key[:12]} at {run.path} is corrupted "
                            f"({'; '.join(problems)}); no receipt is exported from it")
    held = set(run.receipt.get("included", [])) if run.receipt is not None else None
    included, omitted, size = [], {}, 0
    for entry in run.manifest.get("files", []):
        why = why_left_out(entry["path"], entry["size"], max_bytes, whole)
        if why is None and held is not None and entry["path"] not in held:
            why = (run.receipt or {}).get("omitted", {}).get(entry["path"], "not in the receipt it came from")
        if why is None:
            included.append(entry["path"])
            size += entry["size"]
        else:
            omitted[entry["path"]] = why
    receipt = {"format": FORMAT, "stage": run.stage, "node": run.manifest.get("node"), "key": run.key,
               "max_file_bytes": max_bytes, "included": included, "omitted": omitted}
    manifest = run.path / MANIFEST
    first = _first_run(dest, run)
    if first is not None:  # an equal recomputation of this receipt's run: the receipt keeps the first run's
        manifest = dest / MANIFEST  # manifest (where and when its numbers were made) and notes this one
        receipt["recomputed"] = _recomputations(first, run)
    if _same(dest, run, receipt, manifest):
        return False, size, len(omitted)
    tmp = dest.with_name(f".tmp-{dest.name}")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    shutil.copyfile(manifest, tmp / MANIFEST)
    for rel in included:
        (tmp / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(run.path / rel, tmp / rel)
    save_json(tmp / RECEIPT, receipt)
    if dest.exists():
        shutil.rmtree(dest)
    tmp.rename(dest)
    return True, size, len(omitted)


def _first_run(dest: Path, run: Run) -> dict[str, Any] | None:
    """The receipt.json of the receipt in ``dest`` when ``run`` recomputed that receipt's run and found
    every file equal (its manifest's ``receipt_check``), else None: ``run`` replaces the receipt."""
    check = run.manifest.get("receipt_check") or {}
    if not check.get("equal") or check.get("receipt") != run.key or run.path.resolve() == dest.resolve():
        return None
    try:
        theirs, receipt = load_json(dest / MANIFEST), load_json(dest / RECEIPT)
    except (ArtifactError, OSError):
        return None
    mine = {f["path"]: f["sha256"] for f in run.manifest.get("files", [])}
    if theirs.get("key") != run.key or {f["path"]: f["sha256"] for f in theirs.get("files", [])} != mine:
        return None
    return receipt


def _recomputations(receipt: dict[str, Any], run: Run) -> list[dict[str, Any]]:
    """The receipt's list of equal recomputations of its run, with ``run`` (once)."""
    numerics = run.manifest.get("numerics") or {}
    entry = {"finished": run.manifest.get("finished"), "cpu_model": numerics.get("cpu_model"),
             "cpu_vendor": numerics.get("cpu_vendor"), "checked": run.manifest["receipt_check"].get("checked"),
             "equal": True}
    done = list(receipt.get("recomputed", []))
    return done if entry in done else [*done, entry]


def _same(dest: Path, run: Run, receipt: dict[str, Any], manifest: Path) -> bool:
    """True when ``dest`` already holds this receipt: the manifest bytes of ``manifest``, the same file
    list and files."""
    if not (dest / MANIFEST).is_file() or not (dest / RECEIPT).is_file():
        return False
    if sha256_file(dest / MANIFEST) != sha256_file(manifest):
        return False
    try:
        if load_json(dest / RECEIPT) != receipt:
            return False
    except ArtifactError:
        return False
    hashes = {f["path"]: f["sha256"] for f in run.manifest.get("files", [])}
    return all((dest / rel).is_file() and sha256_file(dest / rel) == hashes[rel] for rel in receipt["included"])


def export_receipts(pipe: Pipeline, out: str | Path, max_bytes: int = DEFAULT_MAX_FILE_BYTES,
                    prune: bool = False, whole: tuple[str, ...] = ()) -> Export:
    """Export the receipt of every node of ``pipe`` with a finished run of its current key into ``out``.

    Args:
        pipe: A loaded pipeline (its runs root, and receipts folder if any, are read).
        out: The receipts folder (``receipts/<pipeline>`` by convention; committed).
        max_bytes: Largest file a receipt holds.
        prune: Remove the receipts in ``out`` of keys no node of the pipeline has now (superseded runs).
        whole: Stages whose runs are exported with every file, weights too (expensive to recompute).

    Returns:
        What was written, found unchanged, missing, pruned or left stale; ``out/index.json`` lists each node's key.
    """
    from synth.pipeline.runner import cached_run

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    result = Export(out=out)
    index: dict[str, Any] = {}
    current: set[tuple[str, str]] = set()
    for name, n in pipe.nodes.items():
        run = cached_run(pipe, name)
        if run is None:
            result.missing.append(name)
            continue
        dest = out / n.spec.name / run.key[:KEY_DIR_LEN]
        if run.path.resolve() == dest.resolve():  # exporting into the receipts folder it is read from
            changed, size, left = False, sum(f["size"] for f in run.manifest["files"] if f["path"] not in run.omitted), \
                len(run.omitted)
        else:
            changed, size, left = export_run(run, dest, max_bytes, whole=n.spec.name in whole)
        (result.written if changed else result.unchanged)[name] = run.key
        result.bytes += size
        result.left_out += left
        current.add((n.spec.name, run.key[:KEY_DIR_LEN]))
        kept = load_json(dest / MANIFEST) if (dest / MANIFEST).is_file() else run.manifest  # the receipt's run
        index[name] = {"stage": n.spec.name, "key": run.key, "finished": kept.get("finished"),
                       "duration_s": kept.get("duration_total_s", kept.get("duration_s")),
                       "metrics": {k: v for k, v in run.metrics.items() if isinstance(v, (int, float, str, bool))}}
    stages = {n.spec.name for n in pipe.nodes.values()}
    for stage in sorted(stages):
        for path in sorted((out / stage).glob("*")) if (out / stage).is_dir() else []:
            if not path.is_dir() or (stage, path.name) in current:
                continue
            if path.name.startswith(".tmp-") or prune:
                shutil.rmtree(path)
                result.pruned.append(path)
            else:
                result.stale.append(path)
    commit = source_commit()
    save_json(out / INDEX, {"format": FORMAT, "pipeline": pipe.name, "exported": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
                            "commit": commit["commit"], "dirty": commit["dirty"], "max_file_bytes": max_bytes,
                            "numerics": pipe.numerics.name,
                            "overrides": list(pipe.overrides), "missing": result.missing, "nodes": index})
    return result
