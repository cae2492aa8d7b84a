"""The package's rooms import one way (issue #26): no circle between rooms or between modules, the
trainer's room (synth/ppo) below the three that train through it (teacher, finetune, routing), and the runner
(synth/pipeline) below the report, the report below the stage rooms.

Imports are read from the source as the code keys read them (:func:`synth.pipeline.code._imported`):
those inside functions count, those under ``if TYPE_CHECKING:`` do not. A room is a top-level module
or package of ``synth`` (``synth/envs`` with its browser and files packages is one room).
"""

from __future__ import annotations

import ast
from pathlib import Path

import synth
from synth.pipeline.code import _imported

PACKAGE = Path(synth.__file__).parent
TRAINER_ROOM = "ppo"
TRAINER_USERS = ("teacher", "finetune", "routing")


def _graph() -> dict[str, set[str]]:
    """Every module of synth -> the synth modules its import statements name (those that exist), less its
    own packages: ``from synth.envs.browser import _watchdog`` in ``synth.envs.browser.chromium`` names the
    package, whose ``__init__`` has run before any of its modules does, and is no circle."""
    found = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = ("synth", *path.relative_to(PACKAGE).with_suffix("").parts)
        is_package = parts[-1] == "__init__"
        module = ".".join(parts[:-1] if is_package else parts)
        found[module] = _imported(ast.parse(path.read_text()), module, is_package)
    return {m: {n for n in names if n in found and n != m and not m.startswith(n + ".")} for m, names in found.items()}


def _room(module: str) -> str | None:
    """``synth.ppo.trainer`` -> ``ppo``; None for the package's own ``__init__``."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else None


def _circles(edges: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one node (Tarjan's algorithm, iterative)."""
    index, low, on_stack, stack, found, counter = {}, {}, set(), [], [], [0]
    for root in sorted(edges):
        if root in index:
            continue
        work = [(root, iter(sorted(edges[root])))]
        index[root] = low[root] = counter[0]
        counter[0] += 1
        stack.append(root)
        on_stack.add(root)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = counter[0]
                    counter[0] += 1
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(edges[child]))))
                elif child in on_stack:
                    low[node] = min(low[node], index[child])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[node])
            if low[node] == index[node]:
                component = []
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    component.append(member)
                    if member == node:
                        break
                if len(component) > 1:
                    found.append(sorted(component))
    return found


def _room_edges() -> dict[str, set[str]]:
    rooms: dict[str, set[str]] = {}
    for module, names in _graph().items():
        room = _room(module)
        if room is None:
            continue
        rooms.setdefault(room, set()).update(r for r in map(_room, names) if r is not None and r != room)
    return rooms


def test_the_circle_finder_finds_circles():
    assert _circles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert _circles({"a": {"b"}, "b": set()}) == []


def test_no_module_imports_itself_round_a_circle():
    assert _circles(_graph()) == []


def test_no_circle_between_rooms():
    assert _circles(_room_edges()) == []


def test_the_trainer_room_sits_below_the_three_that_train_through_it():
    rooms = _room_edges()
    below, todo = set(), [TRAINER_ROOM]  # every room the trainer's room reaches
    while todo:
        for room in rooms.get(todo.pop(), ()):
            if room not in below:
                below.add(room)
                todo.append(room)
    assert [user for user in TRAINER_USERS if TRAINER_ROOM not in rooms[user]] == []
    assert below.isdisjoint(TRAINER_USERS), sorted(below)


#: Rooms whose modules the report's sections live in; the report must not import them.
STAGE_ROOMS = ("demo", "teacher", "saliency", "regimes", "distill", "finetune", "routing")


def test_pipeline_imports_nothing_of_the_report_and_the_report_no_stage_room():
    """The runner sits below the report, the report below the stage rooms (they import its context)."""
    graph = _graph()
    up = sorted((m, n) for m, names in graph.items() if _room(m) == "pipeline" for n in names if _room(n) == "report")
    stages = sorted((m, n) for m, names in graph.items() if _room(m) == "report"
                    for n in names if _room(n) in STAGE_ROOMS)
    assert up == [] and stages == []


def test_no_module_circle_in_the_runner_and_report_rooms():
    graph = _graph()
    rooms = {m: {n for n in names if _room(n) in ("pipeline", "report")}
             for m, names in graph.items() if _room(m) in ("pipeline", "report")}
    assert _circles(rooms) == []
