"""The runner and report rooms import one way: stages above the report, the report above the runner.

Imports are read as the code keys read them (:func:`synth.pipeline.code._imported`): those inside
functions count, those under ``if TYPE_CHECKING:`` do not.
"""

import ast
from pathlib import Path

import synth
from synth.pipeline.code import _imported

PACKAGE = Path(synth.__file__).parent
#: Rooms whose modules the report's sections live in; the report must not import them.
STAGE_ROOMS = ("demo", "teacher", "saliency", "regimes", "distill", "finetune", "routing")


def _imports(room: str) -> dict[str, set[str]]:
    """Module -> the synth modules its import statements name, for every module of ``synth/<room>``."""
    found = {}
    for path in sorted((PACKAGE / room).rglob("*.py")):
        parts = ("synth", *path.relative_to(PACKAGE).with_suffix("").parts)
        is_package = parts[-1] == "__init__"
        module = ".".join(parts[:-1] if is_package else parts)
        names = _imported(ast.parse(path.read_text()), module, is_package)
        found[module] = {n for n in names if n.startswith("synth.")}
    return found


def _in(module: str, room: str) -> bool:
    return module == f"synth.{room}" or module.startswith(f"synth.{room}.")


def test_pipeline_imports_nothing_of_the_report_and_the_report_no_stage_room():
    pipeline, report = _imports("pipeline"), _imports("report")
    up = sorted((m, n) for m, names in pipeline.items() for n in names if _in(n, "report"))
    stages = sorted((m, n) for m, names in report.items() for n in names if any(_in(n, r) for r in STAGE_ROOMS))
    assert up == [] and stages == []


def test_no_module_circle_in_the_runner_and_report_rooms():
    graph = {**_imports("pipeline"), **_imports("report")}
    edges = {m: {n for n in names if n in graph and n != m} for m, names in graph.items()}

    def reaches(start: str, goal: str) -> bool:
        seen, todo = set(), [start]
        while todo:
            current = todo.pop()
            if current == goal:
                return True
            if current not in seen:
                seen.add(current)
                todo += edges[current]
        return False

    circles = sorted((a, b) for a in edges for b in edges[a] if reaches(b, a))
    assert circles == []
