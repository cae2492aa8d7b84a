"""Scripted units for the demo: BFS navigation over the MiniGrid grid, no learning.

The units read the unwrapped env's grid (a privileged view), which is what makes them
hand-built; the point of the demo is the call-and-return execution and its trace.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from synth.graph import RETURN, PolicyGraph, Return, RouterUnit, Unit

LEFT, RIGHT, FORWARD, PICKUP, TOGGLE, DONE = 0, 1, 2, 3, 5, 6  # DONE: MiniGrid's no-op
DIRS = [(1, 0), (0, 1), (-1, 0), (0, -1)]  # MiniGrid agent_dir 0..3: right, down, left, up


def _find(grid, kind: str):
    for x in range(grid.width):
        for y in range(grid.height):
            obj = grid.get(x, y)
            if obj is not None and obj.type == kind:
                return (x, y), obj
    return None, None


def _passable(grid, x: int, y: int) -> bool:
    obj = grid.get(x, y)
    return obj is None or obj.type == "goal" or (obj.type == "door" and obj.is_open)


def step_towards(env, target: tuple[int, int], adjacent: bool) -> int | None:
    """Action moving the agent along a shortest path to ``target`` (or to face it).

    Returns None once the agent stands on (or, with ``adjacent``, faces) the target.
    """
    grid, pos, facing = env.grid, tuple(env.agent_pos), env.agent_dir
    front = (pos[0] + DIRS[facing][0], pos[1] + DIRS[facing][1])
    if (adjacent and front == target) or (not adjacent and pos == target):
        return None
    goals = {(target[0] + dx, target[1] + dy) for dx, dy in DIRS} if adjacent else {target}
    prev = {pos: None}
    queue = deque([pos])
    end = None
    while queue:
        cell = queue.popleft()
        if cell in goals:
            end = cell
            break
        for dx, dy in DIRS:
            nxt = (cell[0] + dx, cell[1] + dy)
            if nxt not in prev and 0 <= nxt[0] < grid.width and 0 <= nxt[1] < grid.height and (
                    _passable(grid, *nxt) or (not adjacent and nxt == target)):
                prev[nxt] = cell
                queue.append(nxt)
    if end is None:
        return RIGHT  # nothing reachable: turn and hope the view changes
    if end == pos:  # standing next to the target: turn to face it
        want = DIRS.index((target[0] - pos[0], target[1] - pos[1]))
    else:
        cell = end
        while prev[cell] != pos:
            cell = prev[cell]
        want = DIRS.index((cell[0] - pos[0], cell[1] - pos[1]))
    if want == facing:
        return FORWARD
    return RIGHT if (want - facing) % 4 == 1 else LEFT


class _Scripted(Unit):
    """A scripted unit: :meth:`_plan` says what to do; a Return refused by k_min waits.

    When the executor refuses an early Return (the invocation has run fewer than k_min
    steps), the unit is asked once more with ``ctx.return_refused``: it then spends the step
    on MiniGrid's no-op and returns again on a later step, once k_min allows it.
    """

    def __init__(self, env):
        self.env = env

    def _decide(self, obs, ctx):
        decision = self._plan()
        if isinstance(decision, Return) and ctx.return_refused:
            return DONE
        return decision

    def _plan(self):
        raise NotImplementedError


class FetchKey(_Scripted):
    """Walk to the key and pick it up; returns with effect_achieved once carrying it."""

    def _plan(self):
        env = self.env.unwrapped
        if env.carrying is not None and env.carrying.type == "key":
            return Return(effect_achieved=True)
        pos, _ = _find(env.grid, "key")
        if pos is None:
            return RETURN
        action = step_towards(env, pos, adjacent=True)
        return PICKUP if action is None else action


class OpenDoor(_Scripted):
    """Walk to the locked door and toggle it open with the key."""

    def _plan(self):
        env = self.env.unwrapped
        pos, door = _find(env.grid, "door")
        if door is None or door.is_open:
            return Return(effect_achieved=door is not None)
        action = step_towards(env, pos, adjacent=True)
        return TOGGLE if action is None else action


class ReachGoal(_Scripted):
    """Walk onto the goal square."""

    def _plan(self):
        env = self.env.unwrapped
        pos, _ = _find(env.grid, "goal")
        action = step_towards(env, pos, adjacent=False)
        return RETURN if action is None else action


def phase_scores(env) -> np.ndarray:
    """The router's scores over (fetch_key, open_door, reach_goal): one-hot on the phase."""
    e = env.unwrapped
    _, door = _find(e.grid, "door")
    carrying_key = e.carrying is not None and e.carrying.type == "key"
    if door is not None and not door.is_open and not carrying_key:
        phase = 0
    elif door is not None and not door.is_open:
        phase = 1
    else:
        phase = 2
    scores = np.full(3, -5.0)
    scores[phase] = 5.0
    return scores


def build_demo_graph(env, k_min: int, k_max: int) -> PolicyGraph:
    """Router -> {fetch_key, open_door, reach_goal}, each with bounds (k_min, k_max)."""
    names = ["fetch_key", "open_door", "reach_goal"]
    router = RouterUnit(names, lambda obs, ctx: phase_scores(env))
    units = {"router": router, "fetch_key": FetchKey(env), "open_door": OpenDoor(env),
             "reach_goal": ReachGoal(env)}
    return PolicyGraph(units, [("router", n) for n in names], root="router",
                       commitment={n: (k_min, k_max) for n in names})
