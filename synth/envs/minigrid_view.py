"""MiniGrid's egocentric observation without MiniGrid's per-cell grid copies.

MiniGrid's ``gen_obs`` builds the agent's view by slicing a new ``Grid`` out of the world, rotating
it ``agent_dir + 1`` times (each a fresh ``Grid``), sweeping it for visibility (``process_vis``) and
encoding it cell by cell: about 390 Python ``Grid.get``/``set`` calls per step, over 90% of a step's
time. :class:`NumpyView` gives the same dictionary, bit for bit, from the env's grid, agent
position and direction:

* the world's cells are encoded into a numpy table once per episode, and again only when a cell
  holds another object (a pickup, a drop, a box opened); doors (and any class not known to be
  static) are re-read at every view, since they change in place;
* the slice and the ``agent_dir + 1`` rotations are one cached index table per (grid size, view
  size, position, direction), computed by applying MiniGrid's own rotation rule to the cell
  coordinates; cells outside the world are a grey :class:`~minigrid.core.world_object.Wall`, as
  MiniGrid pads them;
* visibility is ``process_vis``'s two sweeps per row on bit masks (:func:`_visible_rows`), cached
  per pattern of see-through cells in the view; hidden cells read ``unseen`` (zeros) and the agent's
  cell what it carries (or ``empty``), as in MiniGrid.

:func:`use_numpy_view` makes an env instance build its observations so (MiniGrid's code, layouts
and generators are untouched; only that instance's ``gen_obs`` is replaced);
:class:`~synth.envs.minigrid.EgocentricImage`, which every MiniGrid stage's env maker uses, calls
it. tests/envs/test_minigrid_view.py checks equality with MiniGrid's ``gen_obs`` on every task the
pipelines use; bench/bench_minigrid_view.py measures the speed.
"""

from __future__ import annotations

import functools

import numpy as np
from minigrid.core.constants import OBJECT_TO_IDX
from minigrid.core.world_object import Ball, Box, Floor, Goal, Key, Lava, Wall
from minigrid.minigrid_env import MiniGridEnv

#: What MiniGrid's slice puts outside the world (a fresh grey wall each time; one is enough here).
_OUTSIDE = Wall()
_EMPTY = (OBJECT_TO_IDX["empty"], 0, 0)


@functools.lru_cache(maxsize=None)
def _view_offsets(size: int, agent_dir: int) -> tuple[np.ndarray, np.ndarray]:
    """World offsets from the agent of each view cell, as ``(dx, dy)`` arrays indexed ``[x, y]``.

    Applies ``get_view_exts``'s corner and ``Grid.rotate_left``'s rule (``new[j, h-1-i] = old[i, j]``)
    ``agent_dir + 1`` times to the slice's coordinates, exactly as ``gen_obs_grid`` moves its cells.
    """
    top = {0: (0, -(size // 2)), 1: (-(size // 2), 0), 2: (-size + 1, -(size // 2)),
           3: (-(size // 2), -size + 1)}[agent_dir]
    dx, dy = np.meshgrid(np.arange(size) + top[0], np.arange(size) + top[1], indexing="ij")
    for _ in range(agent_dir + 1):
        w, h = dx.shape
        ndx, ndy = np.empty((h, w), int), np.empty((h, w), int)
        i, j = np.meshgrid(np.arange(w), np.arange(h), indexing="ij")
        ndx[j, h - 1 - i], ndy[j, h - 1 - i] = dx[i, j], dy[i, j]
        dx, dy = ndx, ndy
    return dx, dy


@functools.lru_cache(maxsize=65536)
def _view_index(width: int, height: int, size: int, x: int, y: int, agent_dir: int) -> np.ndarray:
    """Flat world index of each view cell, in ``[x, y]`` order (``width * height``: outside the world)."""
    dx, dy = _view_offsets(size, agent_dir)
    wx, wy = (x + dx).ravel(), (y + dy).ravel()
    inside = (wx >= 0) & (wx < width) & (wy >= 0) & (wy < height)
    return np.where(inside, wy * width + wx, width * height)


def _visible_rows(opaque: list[bool], size: int) -> list[int]:
    """``Grid.process_vis`` on the view, as one bit mask per row (bit ``i`` = column ``i``).

    ``opaque`` is in ``[x, y]`` order (``opaque[x * size + y]``). Per row, bottom (the agent's) to
    top: the left-to-right sweep lets each visible see-through cell ``i < size-1`` light ``i+1`` in
    its row and ``i``, ``i+1`` above; then the right-to-left sweep lets each visible see-through cell
    ``i > 0`` (visible after the first sweep or lit by ``i+1``) light ``i-1`` and ``i-1``, ``i``
    above. A sweep's cells are read as it reaches them, which is the row's mask after that sweep's
    own propagation (a cell is only lit from the side the sweep comes from), so each sweep is a
    fixed point of one shift.
    """
    full = (1 << size) - 1
    not_last, not_first = full >> 1, full & ~1
    rows = [0] * size
    lit = 1 << (size // 2)  # the agent's cell
    for j in range(size - 1, -1, -1):
        clear = 0
        for i in range(size):
            if not opaque[i * size + j]:
                clear |= 1 << i
        mask = lit
        while True:  # left to right
            grown = mask | ((mask & clear & not_last) << 1)
            if grown == mask:
                break
            mask = grown
        from_left = mask & clear & not_last
        while True:  # right to left
            grown = mask | ((mask & clear & not_first) >> 1)
            if grown == mask:
                break
            mask = grown
        from_right = mask & clear & not_first
        rows[j] = mask
        lit = from_left | (from_left << 1) | from_right | (from_right >> 1)
    return rows


@functools.lru_cache(maxsize=65536)
def _shown_index(view: tuple, clear: bytes | None) -> np.ndarray:
    """Row of :class:`NumpyView`'s code table shown at each view cell: the world's cell where visible,
    the zero row (``unseen``) where hidden, the carried row at the agent's cell.

    ``view`` is :func:`_view_index`'s key, ``clear`` the view's see-through cells (one byte each, in
    ``[x, y]`` order), None where walls are seen through. Views repeat, so this is cached.
    """
    width, height, size = view[:3]
    n = width * height
    shown = _view_index(*view).copy()
    if clear is not None:
        rows = _visible_rows([not c for c in clear], size)
        hidden = [not rows[k % size] >> (k // size) & 1 for k in range(size * size)]
        shown[hidden] = n + _UNSEEN_ROW
    shown[(size // 2) * size + size - 1] = n + _CARRIED_ROW
    return shown


#: Object classes whose code and see-through-ness follow from their type and colour alone, which no
#: MiniGrid env changes after construction. Anything else (a door, or a class this module does not
#: know) is re-read at every observation.
_STATIC = (Wall, Goal, Floor, Lava, Key, Ball, Box, type(None))
#: Rows after the world's cells in :class:`NumpyView`'s code table.
_OUTSIDE_ROW, _UNSEEN_ROW, _CARRIED_ROW = 0, 1, 2


class NumpyView:
    """``gen_obs`` for one MiniGrid env, over a numpy table of its world's codes.

    The world's cells are encoded once per episode into ``codes`` (``uint8 (W*H + 3, 3)``: the cells,
    then the outside wall, ``unseen`` and the carried object) and ``clear`` (see-through), and
    re-encoded only when a cell holds another object than at the last observation (a pickup, a
    drop, a box opened: one C-level list comparison finds out); doors and unknown classes are
    re-read every time. A view is then one gather of the see-through cells, a cached table of the
    rows shown (:func:`_shown_index`) and one gather of the codes.
    """

    def __init__(self, env: MiniGridEnv):
        self.env = env
        self._grid = None
        self._cells: list = []
        self._carried: object = ()

    def _encode_world(self, grid) -> None:
        cells = grid.grid
        n = len(cells)
        codes = np.zeros((n + 3, 3), np.uint8)
        clear = np.zeros(n + 1, np.uint8)
        codes[n + _OUTSIDE_ROW] = _OUTSIDE.encode()
        dynamic = []
        for k, o in enumerate(cells):
            if o is None:
                codes[k], clear[k] = _EMPTY, 1
            else:
                if type(o) not in _STATIC:
                    dynamic.append((k, o))
                codes[k], clear[k] = o.encode(), o.see_behind()
        self.codes, self.clear, self._dynamic = codes, clear, dynamic
        self._states = [(o.encode(), o.see_behind()) for _, o in dynamic]
        self._grid, self._cells, self._carried = grid, list(cells), ()

    def image(self) -> np.ndarray:
        """The ``image`` of MiniGrid's ``gen_obs``, ``uint8 (size, size, 3)``."""
        env = self.env
        grid = env.grid
        if grid is not self._grid or grid.grid != self._cells:
            self._encode_world(grid)
        codes = self.codes
        if self._dynamic:
            states = [(o.encode(), o.see_behind()) for _, o in self._dynamic]
            if states != self._states:
                for (k, _), (code, clear) in zip(self._dynamic, states):
                    codes[k], self.clear[k] = code, clear
                self._states = states
        carried = env.carrying
        if carried is not self._carried or type(carried) not in _STATIC:
            codes[len(self.clear) - 1 + _CARRIED_ROW] = carried.encode() if carried else _EMPTY
            self._carried = carried
        size = env.agent_view_size
        x, y = env.agent_pos
        view = (grid.width, grid.height, size, int(x), int(y), int(env.agent_dir))
        clear = None if env.see_through_walls else self.clear.take(_view_index(*view)).tobytes()
        return codes.take(_shown_index(view, clear), axis=0).reshape(size, size, 3)

    def __call__(self) -> dict:
        env = self.env
        return {"image": self.image(), "direction": env.agent_dir, "mission": env.mission}


def egocentric_image(env: MiniGridEnv) -> np.ndarray:
    """The ``image`` of MiniGrid's ``gen_obs`` for ``env`` (a ``MiniGridEnv``), ``uint8 (size, size, 3)``.

    >>> import gymnasium as gym, numpy as np
    >>> env = gym.make("MiniGrid-KeyCorridorS3R3-v0").unwrapped; _ = env.reset(seed=0)
    >>> bool(np.array_equal(egocentric_image(env), MiniGridEnv.gen_obs(env)["image"]))
    True
    """
    view = env.__dict__.get("gen_obs")
    return (view if isinstance(view, NumpyView) else NumpyView(env)).image()


def use_numpy_view(env) -> bool:
    """Make ``env``'s MiniGrid core build its observations with a :class:`NumpyView`; whether it did.

    Left alone (False): an env that is not a ``MiniGridEnv``, or one whose class builds its own
    view (overrides ``gen_obs`` or ``gen_obs_grid``), which keeps MiniGrid's.
    """
    core = getattr(env, "unwrapped", env)
    if not isinstance(core, MiniGridEnv):
        return False
    cls = type(core)
    if cls.gen_obs is not MiniGridEnv.gen_obs or cls.gen_obs_grid is not MiniGridEnv.gen_obs_grid:
        return False
    if not isinstance(core.__dict__.get("gen_obs"), NumpyView):
        core.gen_obs = NumpyView(core)
    return True
