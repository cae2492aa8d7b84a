"""Reference agents for FilesEnv: the random one (BrowserEnv's) and a scripted one.

The scripted agent is privileged: it reads the rows' rectangles from the env's accessibility
view (:attr:`FilesEnv.view`) instead of looking at pixels, then acts only through the
ordinary action space, one action a step. It shows that every task level can be solved with
the declared actions and gives the success ceiling the benchmark quotes. The random agent
and the episode loop are BrowserEnv's, shared.
"""

from __future__ import annotations

import posixpath

import numpy as np

from synth.envs.browser.agents import RandomAgent, run_episode

from synth.envs.files.env import FilesEnv

__all__ = ["RandomAgent", "ScriptedAgent", "run_episode"]

_NUDGE = {
    (0, -1): "move_up", (1, -1): "move_up_right", (1, 0): "move_right",
    (1, 1): "move_down_right", (0, 1): "move_down", (-1, 1): "move_down_left",
    (-1, 0): "move_left", (-1, -1): "move_up_left",
}


class ScriptedAgent:
    """Solves every FilesEnv task with the declared actions (clicks, keys, name tokens).

    Args:
        env: A :class:`FilesEnv` (or a wrapper of one).
    """

    def __init__(self, env):
        self.env: FilesEnv = env.unwrapped
        self.codec = self.env.codec
        self.names = self.codec.names()
        self._plan = None

    def reset(self, info: dict) -> None:
        """Plan the new episode from its goal."""
        self._plan = self._solve()

    def act(self, obs, info: dict):
        """The next action of the plan (a no-op nudge pair once the plan is done)."""
        try:
            return next(self._plan)
        except StopIteration:
            self._plan = iter([self._op("move_up"), self._op("move_down")] * 10**6)
            return next(self._plan)

    # ------------------------------------------------------------------ primitives

    def _op(self, name: str, at: tuple[int, int] | None = None):
        i = self.names.index(name)
        if self.codec.mode == "relative":
            return i
        w, h = self.codec.viewport
        cols, rows = self.codec.grid
        x, y = at if at is not None else self.env.cursor
        return np.array([min(int(x * cols / w), cols - 1), min(int(y * rows / h), rows - 1), i])

    def _key(self, name: str):
        entry = name if name.startswith(("key:", "type:")) else f"key:{name}"
        return self._op(entry)

    def _point(self, target: tuple[int, int]):
        """Actions that bring the cursor within half a nudge of ``target`` (relative mode)."""
        step = self.env.config.cursor_step
        while self.codec.mode == "relative":
            cx, cy = self.env.cursor
            dx, dy = target[0] - cx, target[1] - cy
            if abs(dx) <= step // 2 and abs(dy) <= step // 2:
                return
            sx = int(np.sign(dx)) if abs(dx) > step // 2 else 0
            sy = int(np.sign(dy)) if abs(dy) > step // 2 else 0
            yield self._op(_NUDGE[(sx, sy)])

    def _select(self, name: str, force: bool = False):
        """Make ``name`` the only selected row of the open folder (click it at least once
        when ``force``: right after a folder switch the reported selection can lag)."""
        for attempt in range(4):
            view = self.env.view
            item = view.item(name)
            if item is None:
                return
            if view.selection == [name] and not (force and attempt == 0):
                return
            yield from self._point(item.centre)
            yield self._op("click", item.centre)

    def _navigate(self, target: str):
        """Open folder ``target`` (sandbox-relative) from wherever the view is."""
        for _ in range(12):
            cur = self.env.view.folder
            if cur == target:
                return
            if cur is not None and (cur == "" or target.startswith(cur + "/")):
                rest = target if cur == "" else target[len(cur) + 1:]
                child = rest.split("/")[0]
                yield from self._select(child, force=True)
                yield self._key("Enter")
            else:
                yield self._key("alt+Up")

    def _dialog(self, text: str | None):
        """Type into the dialog that is opening and confirm it."""
        for _ in range(8):
            if self.env.view.dialog:
                break
            # A dialog can take a few frames to map: wait with a no-op (release, not held).
            yield self._op("release")
        else:
            return
        if text:
            yield self._op(f"type:{text}")
        yield self._key("Enter")

    # ------------------------------------------------------------------ plans

    def _solve(self):
        goal = self.env.goal
        task, src, dst = goal.task, goal.source, goal.target
        if task == "open":
            yield from self._navigate(src)
        elif task == "select":
            yield from self._navigate(posixpath.dirname(src))
            yield from self._select(posixpath.basename(src))
        elif task in ("copy", "move", "find"):
            yield from self._navigate(posixpath.dirname(src))
            yield from self._select(posixpath.basename(src), force=True)
            yield self._key("ctrl+c" if task == "copy" else "ctrl+x")
            yield from self._navigate(dst)
            yield self._key("ctrl+v")
        elif task == "rename":
            yield from self._navigate(posixpath.dirname(src))
            yield from self._select(posixpath.basename(src), force=True)
            yield self._key("F2")
            yield from self._dialog(posixpath.splitext(posixpath.basename(dst))[0])
        elif task == "delete":
            yield from self._navigate(posixpath.dirname(src))
            yield from self._select(posixpath.basename(src), force=True)
            yield self._key("Delete")
        elif task == "mkdir":
            yield from self._navigate(src)
            yield self._key("ctrl+shift+n")
            yield from self._dialog(posixpath.basename(dst))
