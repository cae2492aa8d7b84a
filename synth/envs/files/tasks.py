"""FilesEnv tasks: what an episode asks for, and how success is read off the real file system.

A task sets an episode up from the generated tree (the goal, the folder the file manager opens
on, where the cursor starts) and then judges each step from the tree snapshot (for file
operations) and the file manager's view (for opening and selecting). The env calls the two
hooks; a task never touches the file manager.

Levels (``level=0`` is where a learning agent can start): the target is under the cursor (0),
somewhere in the start folder (1), one folder down (2), two folders down (3: three steps
through the tree).

``open``    open folder X (levels 0-3: X at depth 1, 1, 2, 3)
``select``  select file Y, alone (levels 0-3: Y at depth 0, 0, 1, 2)
``copy``    copy file Y into folder Z (levels 0-2)
``move``    move file Y into folder Z (levels 0-2)
``rename``  rename file Y to a given name, keeping its extension (levels 0-2)
``delete``  delete file Y (to the sandbox's trash), nothing else (levels 0-2)
``mkdir``   make a folder with a given name in the home folder (0) or in folder X (1)
``find``    multi-step: find file Y two (0) or three (1) folders down and move it into Z
"""

from __future__ import annotations

import posixpath
from dataclasses import dataclass
from typing import Any, Callable, ClassVar

import numpy as np

from synth.envs.files.sandbox import Entry, Tree
from synth.errors import ConfigError

#: Names a goal can ask for (rename targets, new folders); typed as whole tokens.
NAME_TOKENS: tuple[str, ...] = ("final", "inbox")
#: The key vocabulary every FilesEnv task shares, so all tasks have one action space.
FILE_KEYS: tuple[str, ...] = (
    "Enter", "Escape", "Backspace", "Delete", "F2", "alt+Up",
    "ctrl+c", "ctrl+x", "ctrl+v", "ctrl+shift+n",
) + NAME_TOKENS


@dataclass(frozen=True)
class Item:
    """One row of the folder view: its name, screen rectangle ``[x, y, w, h]``, selected."""

    name: str
    rect: tuple[int, int, int, int]
    selected: bool = False

    @property
    def centre(self) -> tuple[int, int]:
        x, y, w, h = self.rect
        return x + min(w, 120) // 2, y + h // 2


@dataclass(frozen=True)
class View:
    """What the file manager shows, read from its accessibility tree.

    Attributes:
        folder: The open folder, relative to the sandbox home (``""`` is home; ``None`` when
            the view is outside the sandbox, e.g. ``/usr`` inside the jail).
        path: The open folder as the jail sees it (``/home/user/notes``).
        items: The rows of the folder view.
        dialog: Title of the topmost dialog (rename, new folder, errors), ``""`` when none.
        ok: False when the view could not be read (file manager gone or hung).
    """

    folder: str | None = None
    path: str = ""
    items: tuple[Item, ...] = ()
    dialog: str = ""
    ok: bool = False

    @property
    def selection(self) -> list[str]:
        return [i.name for i in self.items if i.selected]

    def item(self, name: str) -> Item | None:
        return next((i for i in self.items if i.name == name), None)

    def item_at(self, x: int, y: int) -> str:
        """Name of the row under ``(x, y)``, or ``""``."""
        for i in self.items:
            ix, iy, iw, ih = i.rect
            if ix <= x < ix + iw + 400 and iy <= y < iy + ih:
                return i.name
        return ""


@dataclass(frozen=True)
class Goal:
    """What one episode asks for (``info["goal"]`` is :meth:`as_dict`).

    Attributes:
        task: Task name.
        text: The goal in words.
        source: The file or folder acted on (sandbox-relative), ``""`` when none.
        target: The destination folder, new name or new folder path, ``""`` when none.
        start: The folder the file manager opens on (sandbox-relative, ``""`` is home).
        cursor_on: Name of the row the cursor starts on, ``""`` for a random start.
        digest: Content hash of ``source`` at the start (file tasks).
        keep: Files that must still exist at the end (the delete task's other files).
    """

    task: str
    text: str
    source: str = ""
    target: str = ""
    start: str = ""
    cursor_on: str = ""
    digest: str = ""
    keep: tuple[str, ...] = ()

    def as_dict(self) -> dict[str, str]:
        return {k: getattr(self, k) for k in ("task", "text", "source", "target", "start",
                                               "cursor_on")}


@dataclass(frozen=True)
class Transition:
    """What a reward hook sees: the tree and the view before and after one step."""

    old_tree: Tree
    new_tree: Tree
    old_view: View
    new_view: View
    goal: Goal
    success: bool


#: A shaping hook: ``Transition -> float``, added to the task reward each step.
RewardHook = Callable[[Transition], float]


@dataclass(frozen=True)
class Outcome:
    """A task's verdict on a step."""

    reward: float = 0.0
    terminated: bool = False
    success: bool = False


def _depth(path: str) -> int:
    return 0 if path == "" else path.count("/") + 1


def _parent(path: str) -> str:
    return posixpath.dirname(path)


def folders_at(tree: Tree, depth: int) -> list[str]:
    return sorted(p for p, e in tree.items() if e.kind == "dir" and _depth(p) == depth)


def files_at(tree: Tree, depth: int) -> list[str]:
    return sorted(p for p, e in tree.items() if e.kind == "file" and _depth(p) == depth + 1)


def _choice(rng: np.random.Generator, options: list[str]) -> str:
    if not options:
        raise RuntimeError("the generated tree has no candidate for this task's goal")
    return options[int(rng.integers(len(options)))]


class Task:
    """Base class: subclasses set ``name``, ``LEVELS``, and implement ``setup``/``judge``."""

    name: ClassVar[str] = "task"
    #: Per level: ``depth`` of the target, ``under_cursor``, ``max_steps``.
    LEVELS: ClassVar[tuple[dict[str, Any], ...]] = ()

    def __init__(self, level: int = 0):
        if not isinstance(level, (int, np.integer)) or not 0 <= level < len(self.LEVELS):
            raise ConfigError(
                f"task {self.name!r} has levels 0..{len(self.LEVELS) - 1}, got level={level!r}."
            )
        self.level = int(level)
        self.params = dict(self.LEVELS[self.level])

    @property
    def max_steps(self) -> int:
        return int(self.params["max_steps"])

    def setup(self, tree: Tree, rng: np.random.Generator) -> Goal:
        raise NotImplementedError

    def judge(self, goal: Goal, tree: Tree, view: View) -> Outcome:
        raise NotImplementedError

    def _cursor(self, name: str) -> str:
        return name if self.params.get("under_cursor") else ""


def _lv(depth: int, under: bool, steps: int) -> dict[str, Any]:
    return {"depth": depth, "under_cursor": under, "max_steps": steps}


class OpenTask(Task):
    name = "open"
    LEVELS = (_lv(1, True, 30), _lv(1, False, 100), _lv(2, False, 150), _lv(3, False, 200))

    def setup(self, tree, rng):
        x = _choice(rng, folders_at(tree, self.params["depth"]))
        first = x.split("/")[0]
        return Goal(self.name, f"open the folder {x}", source=x, cursor_on=self._cursor(first))

    def judge(self, goal, tree, view):
        ok = view.folder == goal.source
        return Outcome(float(ok), ok, ok)


class SelectTask(Task):
    name = "select"
    LEVELS = (_lv(0, True, 30), _lv(0, False, 100), _lv(1, False, 150), _lv(2, False, 200))

    def setup(self, tree, rng):
        y = _choice(rng, files_at(tree, self.params["depth"]))
        first = y.split("/")[0]
        return Goal(self.name, f"select the file {y}", source=y, cursor_on=self._cursor(first))

    def judge(self, goal, tree, view):
        ok = view.folder == _parent(goal.source) and view.selection == [
            posixpath.basename(goal.source)]
        return Outcome(float(ok), ok, ok)


def _lost(goal: Goal, tree: Tree) -> bool:
    """The goal's file exists nowhere in the tree any more (deleted, overwritten)."""
    return not any(e.kind == "file" and e.digest == goal.digest for e in tree.values())


class CopyTask(Task):
    name = "copy"
    keep_source: ClassVar[bool] = True
    LEVELS = (_lv(0, True, 60), _lv(0, False, 150), _lv(1, False, 200))

    def setup(self, tree, rng):
        y = _choice(rng, files_at(tree, self.params["depth"]))
        tops = [f for f in folders_at(tree, 1) if not y.startswith(f + "/")]
        z = _choice(rng, tops)
        verb = "copy" if self.keep_source else "move"
        return Goal(self.name, f"{verb} the file {y} into the folder {z}", source=y, target=z,
                    cursor_on=self._cursor(y.split("/")[0]), digest=tree[y].digest)

    def judge(self, goal, tree, view):
        dest = tree.get(posixpath.join(goal.target, posixpath.basename(goal.source)))
        arrived = dest is not None and dest.digest == goal.digest
        src = tree.get(goal.source)
        stayed = src is not None and src.digest == goal.digest
        ok = arrived and (stayed if self.keep_source else not stayed)
        lost = _lost(goal, tree)
        return Outcome(float(ok), ok or lost, ok)


class MoveTask(CopyTask):
    name = "move"
    keep_source = False


class FindTask(CopyTask):
    """Multi-step: the file is two (level 0) or three (level 1) folders down; move it to Z."""

    name = "find"
    keep_source = False
    LEVELS = (_lv(2, False, 250), _lv(3, False, 300))

    def setup(self, tree, rng):
        g = super().setup(tree, rng)
        return Goal(self.name, f"find the file {posixpath.basename(g.source)} and move it into "
                    f"the folder {g.target}", source=g.source, target=g.target, digest=g.digest)


class RenameTask(Task):
    name = "rename"
    LEVELS = (_lv(0, True, 60), _lv(0, False, 150), _lv(1, False, 200))

    def setup(self, tree, rng):
        y = _choice(rng, files_at(tree, self.params["depth"]))
        new = str(NAME_TOKENS[int(rng.integers(len(NAME_TOKENS)))]) + posixpath.splitext(y)[1]
        target = posixpath.join(_parent(y), new)
        return Goal(self.name, f"rename the file {y} to {new}", source=y, target=target,
                    cursor_on=self._cursor(y.split("/")[0]), digest=tree[y].digest)

    def judge(self, goal, tree, view):
        dest = tree.get(goal.target)
        ok = goal.source not in tree and dest is not None and dest.digest == goal.digest
        return Outcome(float(ok), ok or _lost(goal, tree), ok)


class DeleteTask(Task):
    name = "delete"
    LEVELS = (_lv(0, True, 40), _lv(0, False, 120), _lv(1, False, 200))

    def setup(self, tree, rng):
        y = _choice(rng, files_at(tree, self.params["depth"]))
        others = tuple(sorted(p for p, e in tree.items() if e.kind == "file" and p != y))
        return Goal(self.name, f"delete the file {y}", source=y,
                    cursor_on=self._cursor(y.split("/")[0]), keep=others)

    def judge(self, goal, tree, view):
        gone = goal.source not in tree
        kept = all(p in tree for p in goal.keep)
        ok = gone and kept
        return Outcome(float(ok), gone or not kept, ok)


class MkdirTask(Task):
    name = "mkdir"
    LEVELS = (_lv(0, False, 60), _lv(1, False, 150))

    def setup(self, tree, rng):
        where = "" if self.params["depth"] == 0 else _choice(rng, folders_at(tree, 1))
        name = str(NAME_TOKENS[int(rng.integers(len(NAME_TOKENS)))])
        target = posixpath.join(where, name)
        text = f"make a folder {name} in " + (f"the folder {where}" if where else "the home folder")
        return Goal(self.name, text, source=where, target=target)

    def judge(self, goal, tree, view):
        ok = tree.get(goal.target) == Entry("dir")
        return Outcome(float(ok), ok, ok)


TASKS: dict[str, type[Task]] = {
    t.name: t for t in (OpenTask, SelectTask, CopyTask, MoveTask, RenameTask, DeleteTask,
                        MkdirTask, FindTask)
}


def make_task(name: str, level: int = 0) -> Task:
    """The task ``name`` at ``level``.

    Raises:
        ConfigError: unknown task (with the closest name) or level.
    """
    from synth.errors import did_you_mean

    if name not in TASKS:
        raise ConfigError(f"unknown FilesEnv task {name!r}; expected one of {list(TASKS)}."
                          + did_you_mean(name, TASKS))
    return TASKS[name](level)
