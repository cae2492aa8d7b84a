"""The per-episode sandbox tree: generated from the seed, snapshotted, diffed, hashed.

A tree is folders and small text files whose names a goal can refer to. Every name is unique
in the tree (so a name alone says which item a goal means), lower-case ASCII (so it is typed on
any keyboard map), and every modification time is fixed (so the same seed gives the same
listing, to the pixel). Hidden entries (the file manager's settings and trash) are not part
of the tree.
"""

from __future__ import annotations

import hashlib
import os
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np

FOLDER_WORDS = (
    "archive", "budget", "clients", "drafts", "exports", "finance", "garden", "holiday",
    "invoices", "journal", "kitchen", "letters", "music", "notes", "office", "photos",
    "projects", "recipes", "reports", "school", "scans", "travel", "videos", "work",
)
FILE_WORDS = (
    "agenda", "apple", "banana", "cherry", "diary", "essay", "forecast", "grocery", "habits",
    "ideas", "lemon", "minutes", "orange", "plan", "poem", "quote", "receipt", "salary",
    "summary", "ticket", "todo", "update", "voucher", "weather",
)
EXTENSIONS = (".txt", ".md", ".csv", ".log")
#: The fixed modification time of every generated entry (2024-01-02 03:04:05 UTC).
MTIME = 1704164645


@dataclass(frozen=True)
class Entry:
    """One tree entry: a folder, or a file with its size and content hash."""

    kind: str  # "dir" or "file"
    size: int = 0
    digest: str = ""


#: A snapshot: sandbox-relative POSIX path -> Entry.
Tree = dict[str, Entry]


def generate_tree(root: Path, rng: np.random.Generator, depth: int = 3, top_folders: int = 3,
                  sub_folders: int = 2, files: tuple[int, int] = (1, 3)) -> Tree:
    """Fill ``root`` with a tree drawn from ``rng`` and return its snapshot.

    The home folder has ``top_folders`` folders, every folder above ``depth`` has
    ``sub_folders``, so folders lie at depths 1 to ``depth``; every folder (home included) has
    ``files`` (low, high) files. With the defaults: 21 folders, about 45 files, at most 6 rows
    a folder (the view never scrolls).
    """
    fwords = list(rng.permutation(FOLDER_WORDS))
    suffixes = iter(range(10, 100))
    words = list(rng.permutation(FILE_WORDS))

    def fill(folder: Path, level: int) -> None:
        n_dirs = top_folders if level == 0 else (sub_folders if level < depth else 0)
        n_files = int(rng.integers(files[0], files[1] + 1))
        for _ in range(n_dirs):
            if not fwords:
                break
            sub = folder / fwords.pop()
            sub.mkdir()
            fill(sub, level + 1)
        for _ in range(n_files):
            if not words:
                n = next(suffixes)
                words.extend(f"{w}{n}" for w in rng.permutation(FILE_WORDS))
            name = words.pop() + str(rng.choice(EXTENSIONS))
            body = f"{name}: " + " ".join(rng.choice(FILE_WORDS, size=int(rng.integers(3, 12))))
            (folder / name).write_text(body + "\n")

    fill(root, 0)
    fix_mtimes(root)
    return snapshot(root)


def fix_mtimes(root: Path) -> None:
    """Set every visible entry's modification time to :data:`MTIME`."""
    for dirpath, dirnames, filenames in os.walk(root):
        dirnames[:] = [d for d in dirnames if not d.startswith(".")]
        for n in dirnames + [f for f in filenames if not f.startswith(".")]:
            os.utime(os.path.join(dirpath, n), (MTIME, MTIME), follow_symlinks=False)
    os.utime(root, (MTIME, MTIME))


def snapshot(root: Path) -> Tree:
    """The visible tree under ``root``: relative path -> :class:`Entry` (symlinks not followed)."""
    tree: Tree = {}
    root = Path(root)
    for dirpath, dirnames, filenames in os.walk(root):
        dirnames[:] = sorted(d for d in dirnames if not d.startswith("."))
        rel_dir = os.path.relpath(dirpath, root)
        for d in dirnames:
            tree[_rel(rel_dir, d)] = Entry("dir")
        for f in sorted(filenames):
            if f.startswith("."):
                continue
            p = os.path.join(dirpath, f)
            try:
                if os.path.islink(p):
                    tree[_rel(rel_dir, f)] = Entry("link", 0, os.readlink(p))
                    continue
                data = Path(p).read_bytes()
            except OSError:
                continue
            tree[_rel(rel_dir, f)] = Entry("file", len(data), hashlib.sha1(data).hexdigest())
    return tree


def _rel(rel_dir: str, name: str) -> str:
    return name if rel_dir == "." else f"{rel_dir}/{name}"


def diff(old: Tree, new: Tree) -> dict[str, list[str]]:
    """``{"added": [...], "removed": [...], "changed": [...]}`` between two snapshots."""
    return {
        "added": sorted(set(new) - set(old)),
        "removed": sorted(set(old) - set(new)),
        "changed": sorted(p for p in set(old) & set(new) if old[p] != new[p]),
    }


def clear(root: Path) -> None:
    """Remove every visible entry of ``root`` and empty its trash (settings stay)."""
    for child in Path(root).iterdir():
        if child.name.startswith("."):
            continue
        if child.is_dir() and not child.is_symlink():
            shutil.rmtree(child)
        else:
            child.unlink()
    trash = Path(root) / ".local/share/Trash"
    if trash.exists():
        shutil.rmtree(trash)
    trash.mkdir(parents=True)


def hash_tree(root: Path) -> str:
    """One sha256 over every path, type, mode, size, mtime and content under ``root``.

    For escape tests: a decoy tree outside the sandbox must hash the same before and after.
    """
    h = hashlib.sha256()
    for dirpath, dirnames, filenames in os.walk(root):
        dirnames.sort()
        for n in sorted(dirnames + filenames):
            p = os.path.join(dirpath, n)
            st = os.lstat(p)
            h.update(f"{os.path.relpath(p, root)}|{st.st_mode}|{st.st_size}|{st.st_mtime_ns}".encode())
            if os.path.isfile(p) and not os.path.islink(p):
                h.update(Path(p).read_bytes())
    return h.hexdigest()
