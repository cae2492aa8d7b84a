"""The one small artifact API: save and load open, safe formats with errors that carry context.

Every stage reads and writes its files through these functions, so a missing or unreadable
file always surfaces as :class:`~synth.errors.ArtifactError` naming the path.
Formats: ``.json``, ``.npz`` (``allow_pickle=False``), ``.csv`` (pandas), torch state dicts
(loaded with ``weights_only=True``), SB3 ``.zip`` (loaded by the caller through SB3).
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from synth.errors import ArtifactError


def sha256_file(path: str | os.PathLike, chunk: int = 1 << 20) -> str:
    """Return the hex sha256 of a file's bytes."""
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        while block := handle.read(chunk):
            digest.update(block)
    return digest.hexdigest()


def _to_jsonable(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {str(k): _to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _to_jsonable(obj.tolist())
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, Path):
        return str(obj)
    if isinstance(obj, float) and not np.isfinite(obj):
        return None
    return obj


def save_json(path: str | os.PathLike, obj: Any) -> Path:
    """Write ``obj`` as indented, key-sorted JSON (numpy values converted), atomically: to a temporary
    file beside it, then renamed, so another process reading it never sees half a file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(_to_jsonable(obj), indent=2, sort_keys=True) + "\n")
    os.replace(tmp, path)
    return path


def load_json(path: str | os.PathLike) -> Any:
    """Read a JSON file, raising :class:`ArtifactError` with the path on any failure."""
    try:
        return json.loads(Path(path).read_text())
    except (OSError, ValueError) as exc:
        raise ArtifactError(f"cannot read {path}: {exc}") from exc


def save_npz(path: str | os.PathLike, **arrays: np.ndarray) -> Path:
    """Write arrays to a compressed ``.npz``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, **{k: np.asarray(v) for k, v in arrays.items()})
    return path


def load_npz(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """Read every array of an ``.npz`` into memory (never unpickles)."""
    try:
        with np.load(path, allow_pickle=False) as data:
            return {k: data[k] for k in data.files}
    except (OSError, ValueError, EOFError) as exc:
        raise ArtifactError(f"cannot read {path}: {exc}") from exc


def save_state_dict(path: str | os.PathLike, state: dict) -> Path:
    """Save a torch state dict (tensors only), atomically: written beside and renamed into place,
    so a process killed mid-write leaves the previous file (a checkpoint stays loadable)."""
    import torch

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    torch.save(state, tmp)
    os.replace(tmp, path)
    return path


def load_state_dict(path: str | os.PathLike) -> dict:
    """Load a torch state dict with ``weights_only=True`` (no arbitrary unpickling)."""
    import torch

    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises many types for a bad file
        raise ArtifactError(f"cannot read {path}: {exc}") from exc
