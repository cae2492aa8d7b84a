"""The content-addressed artifact store.

Each finished stage run lives in ``<root>/<stage>/<key16>/`` beside a ``manifest.json``
that records the stage, its config, its inputs' keys, package and system versions, timings,
metrics and every file with its size and sha256. A run is written into
``<root>/<stage>/.work-<key16>/`` and renamed into place only once its manifest is written,
so a run killed halfway never looks finished. A lock file held with ``flock`` for the whole
run stops two processes from writing the same key and tells ``status`` a run is in progress.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import json
import os
import platform
import shutil
import sys
import time
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import Any

from synth.artifacts import load_json, save_json, sha256_file
from synth.errors import ArtifactError

MANIFEST = "manifest.json"
#: Beside the manifest of a run exported as a receipt: which of its files the receipt holds (``synth.pipeline.receipts``).
RECEIPT = "receipt.json"
#: In a resumable run's checkpoint folder: the seconds its earlier, interrupted sessions spent.
ELAPSED = "elapsed.json"
KEY_DIR_LEN = 16
WORK_PREFIX, LOCK_PREFIX = ".work-", ".lock-"
#: A run's TensorBoard folder: kept with the run, left out of its file table (event files hold
#: wall-clock times, so hashing them would make two identical runs differ).
TENSORBOARD_DIR = "tb"
DEFAULT_ROOT = "runs"


def runs_root(cli_root: str | os.PathLike | None = None,
              pipeline_root: str | os.PathLike | None = None) -> Path:
    """The runs root, first of: ``--root``, ``$SYNTH_RUNS``, the pipeline file's ``root``, ``./runs``.

    >>> str(runs_root("elsewhere", "ignored"))
    'elsewhere'
    """
    return Path(cli_root or os.environ.get("SYNTH_RUNS") or pipeline_root or DEFAULT_ROOT)

#: Distributions whose versions every manifest records.
TRACKED_PACKAGES = (
    "synth", "torch", "numpy", "gymnasium", "minigrid", "stable-baselines3", "captum",
    "scikit-learn", "hmmlearn", "pandas", "playwright", "vizdoom",
)


def compute_key(stage: str, version: str, config: dict[str, Any], inputs: dict[str, str],
                files: dict[str, str] | None = None, code: str | None = None,
                numerics: dict[str, Any] | None = None) -> str:
    """sha256 of the canonical JSON of everything that determines a run's outputs.

    ``files`` maps config fields naming external files (e.g. ``teacher.load``) to the sha256 of
    their content, so a file replaced under the same path gives a new key; left out when empty,
    so stages without such fields keep their keys. ``code`` is the combined hash of the
    normalised source the run depends on (:func:`synth.pipeline.code.combined_hash`). ``numerics``
    is the numerics profile the run computes under (:meth:`synth.numerics.NumericsProfile.key_payload`):
    the same run under another profile is another result.

    >>> compute_key("demo", "1", {"k": 1}, {}) == compute_key("demo", "1", {"k": 1}, {})
    True
    """
    payload = {"stage": stage, "version": version, "config": config, "inputs": inputs}
    if files:
        payload["files"] = files
    if code:
        payload["code"] = code
    if numerics:
        payload["numerics"] = numerics
    blob = json.dumps(payload, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(blob.encode()).hexdigest()


def package_versions() -> dict[str, str]:
    """Installed versions of the tracked packages (absent ones are left out)."""
    found = {}
    for name in TRACKED_PACKAGES:
        try:
            found[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            continue
    return found


def system_info() -> dict[str, Any]:
    """Python, OS and CPU facts recorded in each manifest."""
    return {
        "python": sys.version.split()[0],
        "platform": platform.platform(),
        "machine": platform.machine(),
        "cpu_count": os.cpu_count(),
    }


#: Suffix of the provenance record written beside a benchmark's output (``speed.csv.provenance.json``).
PROVENANCE_SUFFIX = ".provenance.json"


def source_commit(folder: str | os.PathLike | None = None) -> dict[str, Any]:
    """The git commit of the synth checkout (``commit``) and whether its tracked files but ``reports/`` differ (``dirty``).

    Both are None when the package does not sit in a git checkout (an installed wheel).
    """
    import subprocess

    folder = Path(folder) if folder else Path(__file__).resolve().parents[2]
    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=folder, capture_output=True, text=True,
                                timeout=10, check=True).stdout.strip()
        # outputs under reports/ are what a benchmark writes, not the code that made them
        status = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no", "--", ".", ":!reports"], cwd=folder,
                                capture_output=True, text=True, timeout=10, check=True).stdout
    except (OSError, subprocess.SubprocessError):
        return {"commit": None, "dirty": None}
    return {"commit": commit, "dirty": bool(status.strip())}


def provenance(command: list[str] | None = None) -> dict[str, Any]:
    """What a run manifest records about where a result came from, for outputs made outside the store.

    Args:
        command: The command line that made the output (default: this process's ``sys.argv``).

    Returns:
        ``command`` (run in ``cwd``), ``commit``, ``dirty``, ``date``, ``packages`` and ``system`` (machine, CPUs,
        load average when the output was written).
    """
    import shlex

    argv = list(sys.argv if command is None else command)
    system = system_info()
    if hasattr(os, "getloadavg"):
        system["load_average_1min"] = round(os.getloadavg()[0], 2)
    return {"command": " ".join(shlex.quote(a) for a in ["python", *argv]), "cwd": os.getcwd(), **source_commit(),
            "date": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "packages": package_versions(), "system": system}


#: The manifest fields its ``seal`` covers: what says which run a folder holds, and what it holds.
SEALED = ("stage", "node", "pipeline", "key", "config", "inputs", "files")


def manifest_seal(manifest: dict[str, Any]) -> str:
    """sha256 of the canonical JSON of a manifest's :data:`SEALED` fields: the manifest vouches for itself
    with it, so an edited file table, key or node is caught on every read, not trusted."""
    payload = {k: manifest.get(k) for k in SEALED}
    return hashlib.sha256(json.dumps(payload, sort_keys=True, separators=(",", ":")).encode()).hexdigest()


def file_table(folder: Path) -> list[dict[str, Any]]:
    """Every file under ``folder`` (but the manifest) with size and sha256, sorted by path."""
    rows = []
    for path in sorted(p for p in folder.rglob("*") if p.is_file()):
        rel = path.relative_to(folder).as_posix()
        if rel == MANIFEST or rel.startswith((".ckpt/", f"{TENSORBOARD_DIR}/")):
            continue
        rows.append({"path": rel, "size": path.stat().st_size, "sha256": sha256_file(path)})
    return rows


def run_seconds(manifest: dict[str, Any]) -> float:
    """A finished run's wall clock from its manifest: every session of a resumed run (``duration_total_s``),
    else its one (``duration_s``); 0 when the manifest gives neither."""
    return float(manifest.get("duration_total_s") or manifest.get("duration_s") or 0)


def check_against_receipt(receipt: Run, files: list[dict[str, Any]]) -> dict[str, Any]:
    """Compare a recomputed run's file table with its receipt's manifest (same key).

    Returns:
        ``{"receipt": key, "equal": bool, "checked": n, "differing": [path, ...]}``: every file of the
        receipt's manifest (weights included: the manifest lists their sha256s) against the new run's.
    """
    theirs = {f["path"]: f["sha256"] for f in receipt.manifest.get("files", [])}
    mine = {f["path"]: f["sha256"] for f in files}
    differing = sorted(p for p in set(theirs) | set(mine) if theirs.get(p) != mine.get(p))
    return {"receipt": receipt.key, "equal": not differing, "checked": len(theirs), "differing": differing}


@dataclass(frozen=True)
class Partial:
    """The work folder of a run that has not finished: in progress (locked) or interrupted."""

    stage: str
    key_prefix: str
    path: Path
    running: bool

    def checkpoint(self, name: str) -> Path:
        """Path of a file in the partial run's checkpoint folder (it may not exist)."""
        return self.path / ".ckpt" / name


@dataclass(frozen=True)
class Run:
    """A finished run in the store, or its receipt (``receipt``: the manifest and small outputs only)."""

    stage: str
    key: str
    path: Path
    manifest: dict[str, Any]
    receipt: dict[str, Any] | None = None

    @property
    def omitted(self) -> list[str]:
        """Files of the manifest a receipt-only run does not hold (weights, big arrays); [] for a whole run."""
        if self.receipt is None:
            return []
        held = set(self.receipt.get("included", []))
        return [f["path"] for f in self.manifest.get("files", []) if f["path"] not in held]

    @property
    def held(self) -> set[str]:
        """Paths of the manifest's files this folder holds: all of them, or what a receipt exported."""
        return {f["path"] for f in self.manifest.get("files", [])} - set(self.omitted)

    def file(self, name: str) -> Path:
        """Path of one of the run's files, with a clear error if the manifest lacks it."""
        listed = {f["path"] for f in self.manifest.get("files", [])}
        if name not in listed:
            raise ArtifactError(
                f"{self.stage} run {self.key[:12]} has no file {name!r} (it has: "
                f"{', '.join(sorted(listed)) or 'none'})"
            )
        if name in self.omitted:
            raise ArtifactError(
                f"{self.stage} run {self.key[:12]} ({self.manifest.get('node')}) is a receipt: {name!r} was not exported "
                f"with it ({self.receipt.get('omitted', {}).get(name, 'not a small output')}); `synth run "
                f"{self.manifest.get('node')} --force` recomputes the run"
            )
        return self.path / name

    @property
    def metrics(self) -> dict[str, Any]:
        """The metrics the stage returned."""
        return self.manifest.get("metrics", {})

    def verify(self) -> list[str]:
        """Problems found checking the manifest's seal, the folder it sits in and every listed file's
        size and sha256 (empty when intact)."""
        problems = []
        seal = self.manifest.get("seal")
        if seal is None:
            problems.append("the manifest has no seal (written before manifests vouched for themselves)")
        elif seal != manifest_seal(self.manifest):
            problems.append("the manifest's seal does not match its key, node, config, inputs or file table "
                            "(the manifest was edited)")
        if self.path.name != self.key[:KEY_DIR_LEN] or self.path.parent.name != self.stage:
            problems.append(f"the folder {self.path.parent.name}/{self.path.name} holds the manifest of "
                            f"{self.stage} run {self.key[:12]} ({self.manifest.get('node')})")
        omitted = set(self.omitted)
        for entry in self.manifest.get("files", []):
            if entry["path"] in omitted:  # a receipt vouches for the files it holds
                continue
            path = self.path / entry["path"]
            if not path.is_file():
                problems.append(f"{entry['path']} is missing")
            elif path.stat().st_size != entry["size"]:
                problems.append(f"{entry['path']} has size {path.stat().st_size}, manifest says {entry['size']}")
            elif sha256_file(path) != entry["sha256"]:
                problems.append(f"{entry['path']} sha256 mismatch")
        return problems


class Store:
    """Runs under one root folder, by stage and key; with ``receipts``, a folder of exported receipts
    (laid out as a runs root) that serves the runs the root lacks, as receipt-only runs."""

    def __init__(self, root: str | os.PathLike, receipts: str | os.PathLike | None = None):
        self.root = Path(root)
        if self.root.exists() and not self.root.is_dir():
            raise ArtifactError(f"the runs root {self.root} is a file, not a folder; name a folder with --root "
                                "or $SYNTH_RUNS")
        self.receipts = Path(receipts) if receipts else None
        if self.receipts is not None and not self.receipts.is_dir():
            raise ArtifactError(f"the receipts folder {self.receipts} does not exist; export receipts with "
                                "`synth receipts export -p PIPELINE`, or leave --receipts out")

    def run_dir(self, stage: str, key: str) -> Path:
        return self.root / stage / key[:KEY_DIR_LEN]

    def work_dir(self, stage: str, key: str) -> Path:
        return self.root / stage / f"{WORK_PREFIX}{key[:KEY_DIR_LEN]}"

    def lock_path(self, stage: str, key: str) -> Path:
        return self.root / stage / f"{LOCK_PREFIX}{key[:KEY_DIR_LEN]}"

    def stages(self) -> list[str]:
        """Names of the stage folders under the root."""
        return sorted(p.name for p in self.root.glob("*") if p.is_dir()) if self.root.is_dir() else []

    def get(self, stage: str, key: str) -> Run | None:
        """The finished run for ``(stage, key)``, else its receipt, or None."""
        path = self.run_dir(stage, key)
        if (path / MANIFEST).is_file():
            return self._read(path)
        return self.receipt_of(stage, key)

    def receipt_of(self, stage: str, key: str) -> Run | None:
        """The receipt of ``(stage, key)`` in the receipts folder, or None (no folder, no receipt)."""
        if self.receipts is None:
            return None
        path = self.receipts / stage / key[:KEY_DIR_LEN]
        return self._read(path) if (path / MANIFEST).is_file() else None

    def _read(self, path: Path) -> Run:
        manifest = load_json(path / MANIFEST)
        if not isinstance(manifest, dict) or "key" not in manifest or "stage" not in manifest:
            raise ArtifactError(f"cannot read {path / MANIFEST}: not a synth manifest")
        receipt = load_json(path / RECEIPT) if (path / RECEIPT).is_file() else None
        return Run(stage=manifest["stage"], key=manifest["key"], path=path, manifest=manifest, receipt=receipt)

    def runs(self, stage: str | None = None, receipts: bool = False) -> list[Run]:
        """All finished runs (of one stage, or all), oldest first; unreadable manifests are passed over.
        With ``receipts``, also the receipts of runs the root does not hold."""
        found = []
        roots = [self.root, *([self.receipts] if receipts and self.receipts is not None else [])]
        seen: set[tuple[str, str]] = set()
        for root in roots:
            names = [stage] if stage else sorted(p.name for p in root.glob("*") if p.is_dir()) if root.is_dir() else []
            for name in names:
                for path in sorted((root / name).glob("*")):
                    if path.name.startswith(".") or not (path / MANIFEST).is_file() or (name, path.name) in seen:
                        continue
                    try:
                        found.append(self._read(path))
                    except ArtifactError:
                        continue
                    seen.add((name, path.name))
        # "finished" has whole seconds: runs finished within one second keep their order by the
        # manifest's modification time (written once, when the run is renamed into place)
        return sorted(found, key=lambda r: (r.manifest.get("finished", ""), (r.path / MANIFEST).stat().st_mtime_ns))

    def node_runs(self, stage: str, pipeline: str, node: str, receipts: bool = False) -> list[Run]:
        """Finished runs of one pipeline node (any config), oldest first (with ``receipts``, their receipts too)."""
        return [r for r in self.runs(stage, receipts=receipts)
                if r.manifest.get("pipeline") == pipeline and r.manifest.get("node") == node]

    def spent_seconds(self, stage: str, key: str) -> float:
        """Seconds the interrupted sessions of an unfinished resumable run have spent (0 when none)."""
        path = self.work_dir(stage, key) / ".ckpt" / ELAPSED
        try:
            return float(load_json(path)["seconds"]) if path.is_file() else 0.0
        except (ArtifactError, KeyError, TypeError, ValueError):
            return 0.0

    def partials(self, stage: str | None = None) -> list[Partial]:
        """Work folders of runs not finished (of one stage, or all), each marked running or not."""
        found = []
        for name in [stage] if stage else self.stages():
            for path in sorted((self.root / name).glob(f"{WORK_PREFIX}*")):
                prefix = path.name.removeprefix(WORK_PREFIX)
                found.append(Partial(name, prefix, path, self.is_running(name, prefix)))
        return found

    def strays(self, stage: str) -> list[Path]:
        """Folders under a stage that are neither a run (no manifest) nor a run's work folder: what a
        hand-deleted manifest or a copy leaves; never reused, removed by ``synth clean``."""
        folder = self.root / stage
        if not folder.is_dir():
            return []
        return sorted(p for p in folder.iterdir() if p.is_dir() and not p.name.startswith((WORK_PREFIX, LOCK_PREFIX))
                      and not (p / MANIFEST).is_file())

    def find(self, key_prefix: str) -> list[Run]:
        """Finished runs (and receipts) whose key starts with ``key_prefix``."""
        return [r for r in self.runs(receipts=True) if r.key.startswith(key_prefix)]

    def is_running(self, stage: str, key: str) -> bool:
        """True while another process holds the run's lock."""
        path = self.lock_path(stage, key)
        if not path.exists():
            return False
        with open(path, "a") as handle:
            try:
                fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                return True
            fcntl.flock(handle, fcntl.LOCK_UN)
        return False

    def has_partial(self, stage: str, key: str) -> bool:
        """True when an interrupted (or running) run left its work folder."""
        return self.work_dir(stage, key).is_dir()


class RunWriter:
    """Context manager that owns a run's lock and work folder until it is committed.

    >>> # with RunWriter(store, "demo", key, resumable=False) as work: ...; work.commit(manifest)
    """

    def __init__(self, store: Store, stage: str, key: str, resumable: bool):
        self.store, self.stage, self.key, self.resumable = store, stage, key, resumable
        self.work = store.work_dir(stage, key)
        self.resumed = False
        self._lock = None
        self._started = 0.0

    def __enter__(self) -> RunWriter:
        try:
            return self._enter()
        except OSError as exc:  # an unwritable stage folder, a full disk: one line, not a traceback
            self.__exit__(None, None, None)
            raise ArtifactError(f"cannot write {self.stage} run {self.key[:12]} under {self.store.root / self.stage}: "
                                f"{exc.strerror or exc} ({exc.filename or self.work})") from None

    def _enter(self) -> RunWriter:
        lock_path = self.store.lock_path(self.stage, self.key)
        lock_path.parent.mkdir(parents=True, exist_ok=True)
        while True:
            self._lock = open(lock_path, "a")
            try:
                fcntl.flock(self._lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                self._lock.close()
                self._lock = None
                raise ArtifactError(
                    f"another process is already running {self.stage} {self.key[:12]}; wait for it "
                    "or stop it"
                ) from None
            # the lock file is removed when a run ends: holding a lock on a file no longer at the path
            # (removed between our open and our flock) holds nothing, so take the new one
            if lock_path.exists() and os.stat(lock_path).st_ino == os.fstat(self._lock.fileno()).st_ino:
                break
            self._lock.close()
        if self.work.exists() and not self.resumable:
            shutil.rmtree(self.work)
        self.resumed = self.work.exists()
        self.work.mkdir(parents=True, exist_ok=True)
        self._started = time.time()
        if self.resumed:  # counted in the checkpoint folder, so every resume of the run is in its manifest
            save_json(self._resumes_path, {"resumes": self.resume_count() + 1})
        return self

    @property
    def _resumes_path(self) -> Path:
        return self.work / ".ckpt" / "resumes.json"

    def resume_count(self) -> int:
        """How many times this run was resumed from an interrupted run's work folder so far."""
        return int(load_json(self._resumes_path)["resumes"]) if self._resumes_path.is_file() else 0

    def commit(self, manifest: dict[str, Any], exact_resume: bool = True) -> Run:
        """Write the manifest (with the file table) and rename the work folder into place.

        A resumed run records ``resumed`` (how many times); one whose resumes could not be exact
        (``exact_resume=False``) records them as ``resumes`` too, which the report marks.
        """
        finished = time.time()
        resumed = self.resume_count()
        spent = self.store.spent_seconds(self.stage, self.key)
        ckpt = self.work / ".ckpt"
        if ckpt.exists():
            shutil.rmtree(ckpt)
        manifest = {
            **manifest,
            **({"resumed": resumed} if resumed else {}),
            **({"resumes": resumed} if resumed and not exact_resume else {}),
            "started": time.strftime("%Y-%m-%dT%H:%M:%S%z", time.localtime(self._started)),
            "finished": time.strftime("%Y-%m-%dT%H:%M:%S%z", time.localtime(finished)),
            "duration_s": round(finished - self._started, 3),
            **({"duration_total_s": round(spent + finished - self._started, 3)} if spent else {}),
            "files": file_table(self.work),
            "packages": package_versions(),
            "system": system_info(),
        }
        manifest["seal"] = manifest_seal(manifest)
        save_json(self.work / MANIFEST, manifest)
        final = self.store.run_dir(self.stage, self.key)
        old = final.with_name(f"{WORK_PREFIX}old-{final.name}")
        try:
            if final.exists():  # a corrupted (or --force'd) run being replaced: moved aside whole first
                os.replace(final, old)
            os.replace(self.work, final)
        except OSError as exc:
            raise ArtifactError(f"cannot replace {final}: {exc.strerror or exc}; the run there is left as it was"
                                ) from None
        shutil.rmtree(old, ignore_errors=True)  # what cannot be removed is left for `synth clean`
        return Run(stage=self.stage, key=self.key, path=final, manifest=load_json(final / MANIFEST))

    def __exit__(self, *exc) -> None:
        # a failed run leaves its checkpoint (resumable stages) and nothing else: no empty work folder
        # (a config the stage rejected before writing anything), no lock file
        if exc[0] is not None and self.work.exists() and (
                not self.resumable or not any(p.is_file() for p in self.work.rglob("*"))):
            shutil.rmtree(self.work, ignore_errors=True)
        elif exc[0] is not None and self.work.exists() and self._started:
            # a checkpoint kept: count this session's time, so the run's total (and a time box's
            # estimate of what is left) includes it
            with contextlib.suppress(OSError, ArtifactError):
                spent = self.store.spent_seconds(self.stage, self.key) + time.time() - self._started
                save_json(self.work / ".ckpt" / ELAPSED, {"seconds": round(spent, 3)})
        if self._lock is not None:
            with contextlib.suppress(OSError):
                os.unlink(self.store.lock_path(self.stage, self.key))  # while still held: see _enter
            fcntl.flock(self._lock, fcntl.LOCK_UN)
            self._lock.close()
            self._lock = None
