"""FilesEnv: a Gymnasium environment over a real desktop file manager (pcmanfm) on Xvfb."""

from __future__ import annotations

import logging
import os
import shutil
import subprocess
import tempfile
import time
import weakref
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from PIL import Image

from synth.envs.common import ActionCodec, Op, draw_cursor, foveate, observation_space
from synth.envs.files import sandbox
from synth.envs.files.config import FilesEnvConfig
from synth.envs.files.manager import (
    DOUBLE_CLICK_MS,
    JAIL_HOME,
    FileManager,
    FileManagerError,
    instance_root,
    watchdog_command,
    write_settings,
)
from synth.envs.files.tasks import FILE_KEYS, Goal, Item, Outcome, Transition, View, make_task
from synth.envs.files.xserver import Xvfb, check_programs
from synth.pipeline.children import spawn

log = logging.getLogger(__name__)

_NO_CHANGE = {"added": [], "removed": [], "changed": []}


def to_view(raw: dict) -> View:
    """A :class:`View` from the accessibility reader's answer."""
    if not raw.get("ok"):
        return View()
    path = raw.get("folder", "")
    if path == JAIL_HOME:
        folder: str | None = ""
    elif path.startswith(JAIL_HOME + "/"):
        folder = path[len(JAIL_HOME) + 1:]
    else:
        folder = None
    items = tuple(Item(i["name"], tuple(i["rect"]), bool(i["selected"])) for i in raw["items"])
    windows = raw.get("windows", [])
    dialog = windows[-1]["title"] if len(windows) > 1 else ""
    return View(folder, path, items, dialog, True)


class FilesEnv(gym.Env):
    """A real pcmanfm on its own Xvfb display, in a sandbox, and file tasks on it.

    Each instance starts (at its first reset) a private Xvfb, a private D-Bus session with the
    accessibility bus, and pcmanfm in a bubblewrap jail whose only writable, visible user
    folder is the instance's sandbox (``/home/user`` inside). Every reset regenerates the
    sandbox tree from the seed and restarts the file manager on the task's start folder, in
    the detailed list view. Frames come from the X server's frame buffer, with the cursor drawn
    in; the view's state (folder, rows, selection, dialogs) is read from pcmanfm's
    accessibility tree; success is checked on the real file system.

    ## Action Space

    ``action_mode="relative"`` (default): ``Discrete(13 + len(keys))``, as BrowserEnv.

    | Num | Action | Effect |
    |-----|--------|--------|
    | 0-7 | move up, up-right, right, down-right, down, down-left, left, up-left | cursor moves
      ``cursor_step`` px, clamped to the screen; drags while the button is held |
    | 8 | click | press and release the left button (two quick clicks open a folder) |
    | 9 | press | left button down (starts a drag); no-op if held |
    | 10 | release | left button up (drops); no-op if not held |
    | 11 | scroll up | wheel up ``scroll_step`` clicks |
    | 12 | scroll down | wheel down ``scroll_step`` clicks |
    | 13+i | key ``keys[i]`` | ``Enter``, ``Escape``, ``Backspace``, ``Delete``, ``F2``,
      ``alt+Up``, ``ctrl+c``, ``ctrl+x``, ``ctrl+v``, ``ctrl+shift+n`` pressed; the name
      tokens ``final``, ``inbox`` typed (see :data:`~.tasks.FILE_KEYS`) |

    ``action_mode="absolute"``: ``MultiDiscrete([columns, rows, 5 + len(keys)])``: move to the
    centre of grid cell (column, row), then op 0 click, 1 press, 2 release, 3/4 scroll, 5+i key.

    ## Observation Space

    RGB ``uint8``, height x width x 3, the cursor drawn in (red while the button is held):
    ``full`` (the screen resized to ``full_size``, default 120 x 160), ``zoomed`` (a
    ``fovea_size`` crop centred on the cursor, zero-padded, default 96 x 96), or ``both``
    (``Dict(full=..., zoomed=...)``).

    ## Rewards

    1 on the step the task succeeds, else 0, plus ``shaping(Transition)`` when given (a typed
    hook seeing the old and new tree, the old and new view, and the goal).

    ## Starting State

    A fresh sandbox tree from the reset seed (21 folders, about 45 files, unique names), the
    file manager open on the home folder, the cursor on the goal's first row (level 0) or at a
    seeded random point.

    ## Termination

    ``terminated`` on success, or when the goal can no longer be reached (the file to copy or
    move lost, another file deleted); ``truncated`` after ``max_steps`` (the level's default).

    ## Info

    Every step: ``folder`` (sandbox-relative; ``""`` is home), ``outside`` (the view left the
    sandbox home, e.g. ``/usr`` in the jail), ``path`` (the jail path), ``items`` (row names),
    ``selection``, ``tree_change`` (``added``/``removed``/``changed`` paths since the last step),
    ``clicked`` (name of the last clicked row, ``""`` if none or empty space) and
    ``clicked_now``, ``dialog`` (topmost dialog title or ``""``), ``cursor``, ``mouse_held``,
    ``is_success``, ``goal``, ``warning`` (a restart, else ``""``), ``restarts``,
    ``action_name``, ``timing_ms``.

    ## Registered Configurations

    ``FilesEnv-v0`` (open, level 1, full frame), ``FilesEnv-Zoomed-v0``, ``FilesEnv-Both-v0``,
    ``FilesEnv-Absolute-v0``, and ``FilesEnv-{Open,Select}-L{0..3}-v0``,
    ``FilesEnv-{Copy,Move,Rename,Delete}-L{0..2}-v0``, ``FilesEnv-Mkdir-L{0,1}-v0``,
    ``FilesEnv-Find-L{0,1}-v0`` (zoomed 96 x 96). Any field of
    :class:`~.config.FilesEnvConfig` can be passed to ``gymnasium.make``.

    Raises:
        ConfigError: an unknown or invalid argument.
        SystemPackageMissingError: Xvfb, pcmanfm, bubblewrap, dbus or at-spi2-core missing.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, **kwargs: Any):
        self.config = cfg = FilesEnvConfig.from_kwargs(**kwargs)
        check_programs()
        self.render_mode = cfg.render_mode
        self.task = make_task(cfg.task, cfg.level)
        keys = cfg.keys if cfg.keys is not None else FILE_KEYS
        self.codec = ActionCodec.build(cfg.action_mode, cfg.screen, cfg.cursor_step,
                                       cfg.scroll_step, keys, cfg.absolute_grid)
        self.action_space = self.codec.space
        self.observation_space = observation_space(cfg.observation_mode, cfg.full_size,
                                                   cfg.fovea_size)
        self.max_steps = cfg.max_steps or self.task.max_steps
        self.instance_dir: str | None = None
        self._x: Xvfb | None = None
        self._fm: FileManager | None = None
        self._watchdog: subprocess.Popen | None = None
        self._finalizer = None
        self._goal: Goal | None = None
        self._view = View()
        self._tree: sandbox.Tree = {}
        self._frame: np.ndarray | None = None
        self._cursor = (cfg.screen[0] // 2, cfg.screen[1] // 2)
        self._held = False
        self._last_press = ((-100, -100), 0.0, -10)
        self._clicked = ""
        self._steps = 0
        self._restarts = 0
        self._warning: list[str] = []
        self._closed = False
        # Processes start at the first reset: making an env to read its spaces costs nothing.

    # ------------------------------------------------------------------ instance plumbing

    @property
    def home(self) -> Path:
        """The sandbox (the file manager's ``/home/user``) on the host."""
        return Path(self.instance_dir) / "home"

    def _start(self) -> None:
        cfg = self.config
        self.instance_dir = folder = tempfile.mkdtemp(prefix="synth-filesenv-", dir=instance_root())
        self._watchdog = spawn(  # outlives this process to sweep up after it: not killed with it
            watchdog_command(folder), die_with_owner=False, stdin=subprocess.PIPE, stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL, start_new_session=True, close_fds=True)
        self.home.mkdir()
        write_settings(self.home, cfg.screen)
        self._x = Xvfb(folder, cfg.screen, cfg.launch_timeout_s)
        self._fm = FileManager(folder, self._x.name, self._x.socket, cfg.launch_timeout_s,
                               cfg.step_timeout_s)
        self._finalizer = weakref.finalize(self, _finalize, folder, self._watchdog, self._x,
                                           self._fm)

    def _settle(self) -> None:
        """Wait until the screen has been still for ``settle_quiet_ms`` (or ``settle_max_ms``)."""
        cfg = self.config
        raw = self._x.raw()
        start = last_change = time.perf_counter()
        prev = np.array(raw)
        while True:
            time.sleep(0.003)
            now = time.perf_counter()
            cur = np.array(raw)
            if not np.array_equal(cur, prev):
                last_change, prev = now, cur
            if (now - last_change) * 1e3 >= cfg.settle_quiet_ms:
                return
            if (now - start) * 1e3 >= cfg.settle_max_ms:
                return

    def _read(self) -> View:
        return to_view(self._fm.view())

    def _restart(self, reason: str) -> View:
        """Restart the file manager where it was (or on the start folder); warn in ``info``."""
        self._restarts += 1
        msg = f"file manager restarted: {reason}"
        log.warning("FilesEnv: %s", msg)
        self._warning.append(msg)
        self._held = False
        where = self._view.path if self._view.folder is not None else self._jail(self._goal.start)
        if not (self.home / os.path.relpath(where, JAIL_HOME)).is_dir():
            where = JAIL_HOME
        self._fm.launch(where)
        self._x.xlib.move(*self._cursor)
        self._settle()
        view = self._read()
        if not view.ok:
            raise FileManagerError(f"the file manager failed again right after a restart ({reason})")
        return view

    @staticmethod
    def _jail(rel: str) -> str:
        return JAIL_HOME if not rel else f"{JAIL_HOME}/{rel}"

    # ------------------------------------------------------------------ input

    def _focus_top(self) -> None:
        wins = self._x.xlib.windows()
        if wins:
            self._x.xlib.focus(wins[-1][0])

    def _space_presses(self, pos: tuple[int, int]) -> None:
        """Wait out the double-click time before a press that is not a double click's second.

        GTK pairs any two presses within its double-click time, even rows apart or across a
        folder change, and the folder view then opens (or acts on) the *first* row: a file
        clicked three steps earlier, the folder just left. A hand cannot click two rows 30 ms
        apart, so the env does not either: only a press on the same spot in the very next
        step (a double click) follows without the wait.
        """
        (lx, ly), t, step = self._last_press
        gap = time.monotonic() - t
        double = max(abs(pos[0] - lx), abs(pos[1] - ly)) <= 5 and step == self._steps - 1
        if not double and gap < DOUBLE_CLICK_MS / 1e3 + 0.02:
            time.sleep(DOUBLE_CLICK_MS / 1e3 + 0.02 - gap)
        self._last_press = (pos, time.monotonic(), self._steps)

    def _apply(self, op: Op, pos: tuple[int, int]) -> None:
        x = self._x.xlib
        if op.kind == "click" or (op.kind == "press" and not self._held):
            self._space_presses(pos)
        if pos != self._cursor or op.kind == "move":
            x.move(*pos)
            self._cursor = pos
        kind = op.kind
        if kind == "click":
            if self._held:
                x.button(False)
                self._held = False
            x.click()
        elif kind == "press" and not self._held:
            x.button(True)
            self._held = True
        elif kind == "release" and self._held:
            x.button(False)
            self._held = False
        elif kind == "scroll":
            for _ in range(self.config.scroll_step):
                x.click(4 if op.dy < 0 else 5)
        elif kind in ("key", "type"):
            # A key right after a click is dropped by pcmanfm (F2 within ~250 ms of selecting a
            # row opens no rename dialog; measured); keys wait out the double-click time too.
            gap = time.monotonic() - self._last_press[1]
            if gap < DOUBLE_CLICK_MS / 1e3 + 0.02:
                time.sleep(DOUBLE_CLICK_MS / 1e3 + 0.02 - gap)
            self._focus_top()
            x.key(op.text) if kind == "key" else x.type(op.text)

    # ------------------------------------------------------------------ observations

    def _observe(self, frame: np.ndarray):
        cfg = self.config
        x, y = self._cursor
        obs = {}
        if cfg.observation_mode in ("full", "both"):
            fw, fh = cfg.full_size
            full = np.array(Image.fromarray(frame).resize((fw, fh), Image.BILINEAR))
            draw_cursor(full, x * fw // cfg.screen[0], y * fh // cfg.screen[1], self._held)
            obs["full"] = full
        if cfg.observation_mode in ("zoomed", "both"):
            zw, zh = cfg.fovea_size
            zoomed = foveate(frame, x, y, zw, zh)
            draw_cursor(zoomed, zw // 2, zh // 2, self._held)
            obs["zoomed"] = zoomed
        return obs if cfg.observation_mode == "both" else obs[cfg.observation_mode]

    def _info(self, view: View, change: dict, clicked_now: bool, success: bool) -> dict:
        warning = "; ".join(self._warning)
        self._warning = []
        return {
            "folder": view.folder if view.folder is not None else "",
            "outside": view.folder is None,
            "path": view.path,
            "items": [i.name for i in view.items],
            "selection": view.selection,
            "tree_change": {k: list(v) for k, v in change.items()},
            "clicked": self._clicked,
            "clicked_now": bool(clicked_now),
            "dialog": view.dialog,
            "cursor": tuple(self._cursor),
            "mouse_held": self._held,
            "is_success": bool(success),
            "goal": self._goal.as_dict() if self._goal else {},
            "warning": warning,
            "restarts": self._restarts,
        }

    # ------------------------------------------------------------------ Gymnasium API

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Regenerate the sandbox from the seed, restart the file manager, place the cursor.

        Args:
            seed: The same seed gives the same tree, goal and cursor.
            options: None (FilesEnv takes no reset options).

        Returns:
            ``(observation, info)``.
        """
        super().reset(seed=seed)
        if options:
            raise ValueError(f"FilesEnv takes no reset options, got {sorted(options)}.")
        if self._closed:
            raise RuntimeError("reset() on a closed FilesEnv")
        t0 = time.perf_counter()
        if self._x is None:
            self._start()
        rng = self.np_random
        sandbox.clear(self.home)
        tree = sandbox.generate_tree(self.home, rng)
        self._goal = self.task.setup(tree, rng)
        point = rng.integers(0, 2**31, size=2)
        if self._held:
            self._x.xlib.button(False)
            self._held = False
        self._fm.launch(self._jail(self._goal.start))
        self._settle()
        view = self._read()
        w, h = self.config.screen
        target = view.item(self._goal.cursor_on) if self._goal.cursor_on else None
        self._cursor = target.centre if target else (int(point[0] % w), int(point[1] % h))
        self._x.xlib.move(*self._cursor)
        self._settle()
        self._view, self._tree = self._read(), sandbox.snapshot(self.home)
        self._clicked, self._steps, self._warning = "", 0, []
        self._frame = self._x.frame()
        info = self._info(self._view, _NO_CHANGE, False, False)
        info["action_name"] = "reset"
        info["timing_ms"] = {"reset": (time.perf_counter() - t0) * 1e3}
        return self._observe(self._frame), info

    def step(self, action):
        """Do one action; returns ``(observation, reward, terminated, truncated, info)``."""
        if self._goal is None:
            raise RuntimeError("call reset() before step()")
        pos, op = self.codec.decode(action, self._cursor)
        self._steps += 1
        old_view, old_tree = self._view, self._tree
        t0 = time.perf_counter()
        if not self._fm.alive():
            view = self._restart("pcmanfm was not running before the step")
            old_view = view
        self._apply(op, pos)
        t1 = time.perf_counter()
        # A round trip through pcmanfm's main loop (the accessibility reader's query) before
        # watching the screen: the input has been handled by then, so a screen that is still
        # means the step's effect is drawn, not that the app has not looked at it yet.
        self._fm.view()
        self._settle()
        t2 = time.perf_counter()
        view = self._read() if self._fm.alive() else View()
        # Checked again after the read: a pcmanfm killed just before the step can still look
        # alive at its start, and the reader can answer from its cache of the dead window.
        if not view.ok or not self._fm.alive():
            why = "pcmanfm died" if not self._fm.alive() else "pcmanfm stopped answering"
            view = self._restart(f"{why} (after {op.name}, dialog {old_view.dialog!r})")
        t3 = time.perf_counter()
        tree = sandbox.snapshot(self.home)
        clicked_now = op.kind in ("click", "press")
        if clicked_now:
            self._clicked = old_view.item_at(*self._cursor) or view.item_at(*self._cursor)
        outcome: Outcome = self.task.judge(self._goal, tree, view)
        reward = outcome.reward
        if self.config.shaping is not None:
            reward += float(self.config.shaping(
                Transition(old_tree, tree, old_view, view, self._goal, outcome.success)))
        change = sandbox.diff(old_tree, tree)
        self._view, self._tree = view, tree
        self._frame = self._x.frame()
        info = self._info(view, change, clicked_now, outcome.success)
        info["action_name"] = op.name
        t4 = time.perf_counter()
        obs = self._observe(self._frame)
        info["timing_ms"] = {"action": (t1 - t0) * 1e3, "settle": (t2 - t1) * 1e3,
                             "view": (t3 - t2) * 1e3, "tree": (t4 - t3) * 1e3,
                             "observe": (time.perf_counter() - t4) * 1e3}
        truncated = self._steps >= self.max_steps and not outcome.terminated
        return obs, float(reward), bool(outcome.terminated), bool(truncated), info

    def render(self):
        """The last frame at screen resolution with the cursor drawn (``rgb_array``)."""
        if self._frame is None:
            return None
        frame = self._frame.copy()
        draw_cursor(frame, *self._cursor, held=self._held)
        return frame

    def close(self):
        """Stop every process of the instance and remove its folder (sandbox included)."""
        if self._closed:
            return
        self._closed = True
        if self._finalizer is not None:
            self._finalizer()

    # ------------------------------------------------------------------ for agents and tests

    @property
    def cursor(self) -> tuple[int, int]:
        """Cursor position in screen pixels."""
        return tuple(self._cursor)

    @property
    def view(self) -> View:
        """The last view read (privileged: row rectangles, for scripted agents and tests)."""
        return self._view

    @property
    def goal(self) -> Goal | None:
        return self._goal

    @property
    def manager_pid(self) -> int | None:
        """Host PID of this instance's pcmanfm (for fault-injection tests)."""
        return self._fm.manager_pid() if self._fm else None

    @property
    def display(self) -> str | None:
        """This instance's X display name."""
        return self._x.name if self._x else None


def _finalize(folder: str, watchdog, xvfb, fm) -> None:
    """Close (or GC / interpreter-exit cleanup): every process gone, the folder removed."""
    try:
        fm.close()
    finally:
        xvfb.close()
        if watchdog.stdin:
            watchdog.stdin.close()  # the watchdog sweeps whatever is left, then exits
        try:
            watchdog.wait(timeout=10)
        except subprocess.TimeoutExpired:
            watchdog.kill()
        shutil.rmtree(folder, ignore_errors=True)
