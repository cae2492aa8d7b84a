"""Pointer, fovea and action-mode code shared by the interface environments.

BrowserEnv (and the later FilesEnv) expose the same observation and action interfaces:

* observations: a ``full`` frame resized to a configured size, a ``zoomed`` crop of a configured
  size centred on the cursor (padded at the edges), or ``both`` as a ``Dict``;
* actions: ``relative`` (a ``Discrete`` table of cursor nudges, button and wheel operations and
  a small key vocabulary) or ``absolute`` (a ``MultiDiscrete`` of a pointer position and an
  operation performed there).

Everything here is pure array / table code with no browser in it, so it is tested on hand-made
inputs (``tests/envs/test_envs_common.py``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
from gymnasium import spaces

from synth.errors import ConfigError, did_you_mean

ObservationMode = Literal["full", "zoomed", "both"]
ActionMode = Literal["relative", "absolute"]
OBSERVATION_MODES: tuple[str, ...] = ("full", "zoomed", "both")
ACTION_MODES: tuple[str, ...] = ("relative", "absolute")

#: Keys that are pressed as keys; any other vocabulary entry longer than one character is a
#: *token*, typed as a whole string in one action.
SPECIAL_KEYS: tuple[str, ...] = (
    "Tab",
    "Enter",
    "Backspace",
    "Escape",
    "Space",
    "ArrowUp",
    "ArrowDown",
    "ArrowLeft",
    "ArrowRight",
    "Delete",
    "F2",
    "Home",
    "End",
)

#: Modifiers of a key chord entry (``ctrl+c``, ``alt+Up``, ``ctrl+shift+n``): pressed as a key.
CHORD_MODIFIERS: tuple[str, ...] = ("ctrl", "alt", "shift")


def is_chord(entry: str) -> bool:
    """Whether a vocabulary entry is a key chord (modifiers joined to a key by ``+``).

    >>> is_chord("ctrl+c"), is_chord("ctrl+shift+n"), is_chord("c++"), is_chord("a+b")
    (True, True, False, False)
    """
    parts = entry.split("+")
    return len(parts) > 1 and parts[-1] != "" and all(p in CHORD_MODIFIERS for p in parts[:-1])

#: The eight nudge directions, clockwise from north, as (dx, dy) unit steps (y grows down).
NUDGES: tuple[tuple[str, int, int], ...] = (
    ("up", 0, -1),
    ("up_right", 1, -1),
    ("right", 1, 0),
    ("down_right", 1, 1),
    ("down", 0, 1),
    ("down_left", -1, 1),
    ("left", -1, 0),
    ("up_left", -1, -1),
)


def check_choice(kind: str, value: str, choices: Sequence[str]) -> None:
    """Raise :class:`~synth.errors.ConfigError` naming the choices if ``value`` is not one.

    Args:
        kind: What the value is, for the message (``"observation_mode"``).
        value: The value given.
        choices: The valid values.

    Raises:
        ConfigError: ``value`` is not in ``choices`` (with the closest one, if any).

    >>> check_choice("observation_mode", "zoomd", OBSERVATION_MODES)
    Traceback (most recent call last):
    ...
    synth.errors.ConfigError: unknown observation_mode 'zoomd'; expected one of ['full', 'zoomed', 'both']. Did you mean: `zoomed`?
    """
    if value not in choices:
        raise ConfigError(
            f"unknown {kind} {value!r}; expected one of {list(choices)}."
            + did_you_mean(str(value), choices)
        )


# --------------------------------------------------------------------------------------------
# Cursor sprite
# --------------------------------------------------------------------------------------------

# A classic 12 x 19 arrow: "X" outline (black), "." fill (white), " " transparent. The hotspot
# is the top-left pixel, as on a desktop.
_ARROW = (
    "X           ",
    "XX          ",
    "X.X         ",
    "X..X        ",
    "X...X       ",
    "X....X      ",
    "X.....X     ",
    "X......X    ",
    "X.......X   ",
    "X........X  ",
    "X.........X ",
    "X......XXXXX",
    "X...X..X    ",
    "X..XX..X    ",
    "X.X  X..X   ",
    "XX   X..X   ",
    "X     X..X  ",
    "      X..X  ",
    "       XX   ",
)
CURSOR_OUTLINE = np.array([[c == "X" for c in row] for row in _ARROW], dtype=bool)
CURSOR_FILL = np.array([[c == "." for c in row] for row in _ARROW], dtype=bool)
#: Fill colour while no button is held, and while the button is held (a drag in progress).
CURSOR_COLOURS: dict[bool, tuple[int, int, int]] = {False: (255, 255, 255), True: (255, 64, 64)}


def draw_cursor(frame: np.ndarray, x: int, y: int, held: bool = False, scale: int = 1) -> None:
    """Draw the arrow cursor into ``frame`` in place, hotspot at ``(x, y)``, clipped at edges.

    Headless Chromium (and an Xvfb screenshot) shows no cursor, so every observation gets this
    sprite. It is filled red while the mouse button is held so a policy can see a drag.

    Args:
        frame: ``(H, W, 3)`` uint8 image, modified in place.
        x: Column of the hotspot in ``frame`` pixels.
        y: Row of the hotspot in ``frame`` pixels.
        held: Whether the mouse button is held.
        scale: Integer magnification of the sprite (1 is 12 x 19 pixels).
    """
    outline, fill = CURSOR_OUTLINE, CURSOR_FILL
    if scale > 1:
        outline = np.kron(outline, np.ones((scale, scale), dtype=bool))
        fill = np.kron(fill, np.ones((scale, scale), dtype=bool))
    h, w = frame.shape[:2]
    sh, sw = outline.shape
    x0, y0 = max(x, 0), max(y, 0)
    x1, y1 = min(x + sw, w), min(y + sh, h)
    if x0 >= x1 or y0 >= y1:
        return
    sub = frame[y0:y1, x0:x1]
    o = outline[y0 - y : y1 - y, x0 - x : x1 - x]
    f = fill[y0 - y : y1 - y, x0 - x : x1 - x]
    sub[o] = (0, 0, 0)
    sub[f] = CURSOR_COLOURS[held]


def foveate(frame: np.ndarray, cx: int, cy: int, width: int, height: int) -> np.ndarray:
    """Crop a ``height x width`` window centred on ``(cx, cy)``, padding outside with zeros.

    The window's top-left corner is ``(cx - width // 2, cy - height // 2)``, so the centre
    pixel of the crop is always the cursor, wherever it is on the frame.

    Args:
        frame: ``(H, W, C)`` image.
        cx: Centre column in frame pixels.
        cy: Centre row in frame pixels.
        width: Crop width.
        height: Crop height.

    Returns:
        A new ``(height, width, C)`` array of ``frame``'s dtype.

    >>> img = np.arange(16, dtype=np.uint8).reshape(4, 4, 1)
    >>> foveate(img, 0, 0, 3, 3)[..., 0].tolist()
    [[0, 0, 0], [0, 0, 1], [0, 4, 5]]
    """
    h, w = frame.shape[:2]
    out = np.zeros((height, width) + frame.shape[2:], dtype=frame.dtype)
    left, top = cx - width // 2, cy - height // 2
    x0, y0 = max(left, 0), max(top, 0)
    x1, y1 = min(left + width, w), min(top + height, h)
    if x0 < x1 and y0 < y1:
        out[y0 - top : y1 - top, x0 - left : x1 - left] = frame[y0:y1, x0:x1]
    return out


def image_space(width: int, height: int) -> spaces.Box:
    """The ``uint8`` ``(height, width, 3)`` Box of an RGB frame."""
    return spaces.Box(0, 255, shape=(height, width, 3), dtype=np.uint8)


def observation_space(
    mode: str, full_size: tuple[int, int], fovea_size: tuple[int, int]
) -> spaces.Space:
    """Observation space for an observation mode.

    Args:
        mode: ``"full"``, ``"zoomed"`` or ``"both"``.
        full_size: ``(width, height)`` of the resized full frame.
        fovea_size: ``(width, height)`` of the crop around the cursor.

    Returns:
        A ``Box`` for ``full``/``zoomed``; a ``Dict(full=..., zoomed=...)`` for ``both``.
    """
    check_choice("observation_mode", mode, OBSERVATION_MODES)
    full = image_space(*full_size)
    zoomed = image_space(*fovea_size)
    if mode == "full":
        return full
    if mode == "zoomed":
        return zoomed
    return spaces.Dict({"full": full, "zoomed": zoomed})


# --------------------------------------------------------------------------------------------
# Actions
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Op:
    """One primitive interaction.

    Attributes:
        kind: ``"move"`` (by ``dx, dy`` pixels), ``"click"``, ``"press"`` (button down),
            ``"release"`` (button up), ``"scroll"`` (wheel by ``dy`` pixels), ``"key"`` (press a
            special key) or ``"type"`` (type a token or character).
        dx: Horizontal pixels for ``move``.
        dy: Vertical pixels for ``move`` and ``scroll``.
        text: The key name for ``key``, the string for ``type``.
    """

    kind: Literal["move", "click", "press", "release", "scroll", "key", "type"]
    dx: int = 0
    dy: int = 0
    text: str = ""

    @property
    def name(self) -> str:
        """A short human-readable name (``"move_up"``, ``"click"``, ``"key:Tab"``)."""
        if self.kind == "move":
            for n, ux, uy in NUDGES:
                if (np.sign(self.dx), np.sign(self.dy)) == (ux, uy):
                    return f"move_{n}"
        if self.kind == "scroll":
            return "scroll_up" if self.dy < 0 else "scroll_down"
        if self.kind in ("key", "type"):
            return f"{self.kind}:{self.text}"
        return self.kind


def key_op(entry: str) -> Op:
    """The :class:`Op` for one key-vocabulary entry.

    Special key names (:data:`SPECIAL_KEYS`) and chords (:func:`is_chord`) are pressed as
    keys; anything else (a single
    character or a multi-character task token) is typed as text.

    Raises:
        ValueError: ``entry`` is empty.
    """
    if not isinstance(entry, str) or not entry:
        raise ValueError(f"key vocabulary entries must be non-empty strings, got {entry!r}.")
    if entry in SPECIAL_KEYS or is_chord(entry):
        return Op("key", text=" " if entry == "Space" else entry)
    return Op("type", text=entry)


def pointer_ops(scroll_step: int, keys: Sequence[str]) -> list[Op]:
    """The operations an action performs *at* the pointer: buttons, wheel, keys.

    Order: click, press, release, scroll up, scroll down, then one op per key entry.
    """
    ops = [
        Op("click"),
        Op("press"),
        Op("release"),
        Op("scroll", dy=-scroll_step),
        Op("scroll", dy=scroll_step),
    ]
    ops.extend(key_op(k) for k in keys)
    return ops


def relative_ops(cursor_step: int, scroll_step: int, keys: Sequence[str]) -> list[Op]:
    """The table of a ``relative`` action space: 8 nudges, then :func:`pointer_ops`.

    Args:
        cursor_step: Pixels a nudge moves the cursor (diagonals move this far on both axes).
        scroll_step: Pixels one wheel action scrolls.
        keys: The key vocabulary.

    Returns:
        ``8 + 5 + len(keys)`` ops; action ``i`` performs ``ops[i]``.

    >>> [op.name for op in relative_ops(10, 100, ["Tab"])][7:]
    ['move_up_left', 'click', 'press', 'release', 'scroll_up', 'scroll_down', 'key:Tab']
    """
    if cursor_step <= 0:
        raise ConfigError(f"cursor_step must be a positive number of pixels, got {cursor_step}.")
    if scroll_step <= 0:
        raise ConfigError(f"scroll_step must be a positive number of pixels, got {scroll_step}.")
    nudges = [Op("move", dx=ux * cursor_step, dy=uy * cursor_step) for _, ux, uy in NUDGES]
    return nudges + pointer_ops(scroll_step, keys)


@dataclass(frozen=True)
class ActionCodec:
    """Translates actions of either mode into a pointer target and one :class:`Op`.

    Attributes:
        mode: ``"relative"`` or ``"absolute"``.
        viewport: ``(width, height)`` of the screen the pointer lives on.
        ops: For ``relative``, the full table (nudges first); for ``absolute``, the pointer ops.
        grid: For ``absolute``, ``(columns, rows)`` of the pointing grid (the viewport size for
            pixel-precise pointing); a cell maps to its centre pixel.
    """

    mode: str
    viewport: tuple[int, int]
    ops: tuple[Op, ...]
    grid: tuple[int, int]

    @classmethod
    def build(
        cls,
        mode: str,
        viewport: tuple[int, int],
        cursor_step: int,
        scroll_step: int,
        keys: Sequence[str],
        grid: tuple[int, int] | None = None,
    ) -> ActionCodec:
        """Build the codec for a mode (see the env docstring for the layouts)."""
        check_choice("action_mode", mode, ACTION_MODES)
        grid = tuple(grid) if grid is not None else tuple(viewport)
        if len(grid) != 2 or min(grid) < 1:
            raise ConfigError(f"absolute_grid must be two positive integers, got {grid!r}.")
        if mode == "relative":
            ops = relative_ops(cursor_step, scroll_step, keys)
        else:
            ops = pointer_ops(scroll_step, keys)
        return cls(mode, tuple(viewport), tuple(ops), grid)  # type: ignore[arg-type]

    @property
    def space(self) -> spaces.Space:
        """``Discrete(len(ops))`` or ``MultiDiscrete([columns, rows, len(ops)])``."""
        if self.mode == "relative":
            return spaces.Discrete(len(self.ops))
        return spaces.MultiDiscrete([self.grid[0], self.grid[1], len(self.ops)])

    def decode(self, action, cursor: tuple[int, int]) -> tuple[tuple[int, int], Op]:
        """Map an action to ``(new_cursor, op)``; the cursor is clamped to the viewport.

        For ``relative`` a nudge's op is the move itself (the caller moves the pointer there);
        other ops happen at the unchanged cursor. For ``absolute`` the pointer first moves to
        the cell's centre, then the op happens there.

        Raises:
            ValueError: the action is not in :attr:`space`.
        """
        w, h = self.viewport
        if self.mode == "relative":
            a = int(np.asarray(action).reshape(()))
            if not 0 <= a < len(self.ops):
                raise ValueError(f"action {action!r} outside Discrete({len(self.ops)}).")
            op = self.ops[a]
            x, y = cursor
            if op.kind == "move":
                x = min(max(x + op.dx, 0), w - 1)
                y = min(max(y + op.dy, 0), h - 1)
            return (x, y), op
        arr = np.asarray(action).reshape(-1)
        if arr.shape != (3,):
            raise ValueError(f"absolute actions are (column, row, op), got {action!r}.")
        c, r, o = (int(v) for v in arr)
        if not (0 <= c < self.grid[0] and 0 <= r < self.grid[1] and 0 <= o < len(self.ops)):
            raise ValueError(f"action {action!r} outside {self.space}.")
        x = min(int((c + 0.5) * w / self.grid[0]), w - 1)
        y = min(int((r + 0.5) * h / self.grid[1]), h - 1)
        return (x, y), self.ops[o]

    def names(self) -> list[str]:
        """Human-readable names of the ops (action indices for ``relative``)."""
        return [op.name for op in self.ops]
