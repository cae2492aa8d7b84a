"""Code-aware keys: the normalised source of the modules a stage runs.

A run's key covers a hash of its stage's module and of every synth module that module imports,
transitively (found by reading the ``import`` statements, also those inside functions, not by
importing anything). Each module is hashed after normalisation: the ``ast.dump`` of its parse
tree with docstrings removed, so comments, docstrings and formatting do not count; renaming a
variable or changing a constant does.

Which modules count:

- the stage's own module (wherever it lives: a plugin from ``SYNTH_STAGE_MODULES`` too) and
  every module of the ``synth`` package (or of the stage module's own top-level package) that
  it imports, with the packages' ``__init__`` files on the way;
- not :data:`EXCLUDED`: ``synth.pipeline`` (the registry, config parser, store and runner
  wrap a stage but do not decide what it writes: a fix to the scheduler must not re-key,
  and so rerun, every run ever made; a change to the store's format is the store's own
  business), ``synth.report`` and each room's ``report`` module (they read runs, they do
  not make them), ``synth.errors`` (message texts), ``synth/__init__.py`` (the version
  string, which every manifest records anyway) and ``synth/envs/__init__.py`` (it registers
  every env's ids with Gymnasium; an env's behaviour lives in its own module, which a stage
  reaches directly, so adding FilesEnv or ViZDoom ids does not re-key every MiniGrid run);
- imports under ``if TYPE_CHECKING:`` do not run, so they do not count; neither do a stage
  module's ``@report_section`` and ``@summary`` functions (they read finished runs).

A stage narrows its code set by config with ``@stage(code=fn)``: ``fn(config)`` returns the
module names the run depends on (their imports are followed as above), or None for the
default. A teacher loaded from a committed zoo file depends on ``synth.teacher.loading`` only,
so it keeps hitting when the training code changes. ``version=`` stays a manual override:
bump it when a run's outputs change for a reason no module shows (a data file, a library).
"""

from __future__ import annotations

import ast
import hashlib
import importlib.util
from functools import lru_cache
from pathlib import Path

#: Module prefixes whose source never enters a key (see the module docstring for why).
EXCLUDED = ("synth.pipeline", "synth.report", "synth.errors", "synth.cli")


def excluded(module: str) -> bool:
    """True for modules left out of every code set: the runner machinery and report code.

    >>> excluded("synth.pipeline.runner"), excluded("synth.finetune.report"), excluded("synth.ppo.core")
    (True, True, False)
    >>> excluded("synth.envs"), excluded("synth.envs.minigrid")
    (True, False)
    """
    if module in ("synth", "synth.envs") or module.endswith(".report") or ".report." in module:
        return True
    return any(module == p or module.startswith(p + ".") for p in EXCLUDED)


#: Decorators of functions that only read runs (``synth report``, ``synth inspect``): left out of the hash.
READ_ONLY_HOOKS = ("report_section", "summary")


def _read_only_hook(node: ast.stmt) -> bool:
    """A module-level function decorated ``@report_section(...)`` or ``@summary(...)``."""
    if not isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
        return False
    for dec in node.decorator_list:
        func = dec.func if isinstance(dec, ast.Call) else dec
        name = func.attr if isinstance(func, ast.Attribute) else getattr(func, "id", None)
        if name in READ_ONLY_HOOKS:
            return True
    return False


def normalised_source(source: str, filename: str = "<module>") -> str:
    """The parse tree of ``source`` without docstrings or report hooks, as ``ast.dump`` text.

    A stage module's ``@report_section`` and ``@summary`` functions read finished runs and never
    run inside a stage, so editing a report section does not re-key (and rerun) the stage.

    >>> normalised_source('"doc"\\nx = 1  # note') == normalised_source("x = (\\n  1)")
    True
    """
    tree = ast.parse(source, filename)
    tree.body = [node for node in tree.body if not _read_only_hook(node)]
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
            body = node.body
            if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant) \
                    and isinstance(body[0].value.value, str):
                node.body = body[1:] or [ast.Pass()]
    return ast.dump(tree, annotate_fields=False, include_attributes=False)


def source_hash(source: str, filename: str = "<module>") -> str:
    """sha256 of :func:`normalised_source` (hex)."""
    return hashlib.sha256(normalised_source(source, filename).encode()).hexdigest()


@lru_cache(maxsize=None)
def _package_dirs(top: str) -> tuple[str, ...]:
    """Folders of a top-level package (or the folder of a top-level module), found without importing it."""
    try:
        spec = importlib.util.find_spec(top)
    except (ImportError, ValueError):
        return ()
    if spec is None:
        return ()
    if spec.submodule_search_locations:
        return tuple(spec.submodule_search_locations)
    return (str(Path(spec.origin).parent),) if spec.origin and spec.origin.endswith(".py") else ()


def _origin(module: str) -> str | None:
    """The source file of ``module`` (a ``.py`` module or a package's ``__init__.py``); None if none.

    Resolved on the file system from its top-level package, so nothing is imported: a name that
    ``from a import b`` imports from module ``a`` (a function, a class) finds no file.
    """
    top, *rest = module.split(".")
    for folder in _package_dirs(top):
        base = Path(folder, *rest) if rest else Path(folder)
        if not rest and not (base / "__init__.py").is_file():
            candidate = base / f"{top}.py"
            if candidate.is_file():
                return str(candidate)
        for candidate in (base / "__init__.py", base.with_suffix(".py")):
            if candidate.is_file():
                return str(candidate)
    return None


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or \
        (isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def _imported(tree: ast.Module, module: str, is_package: bool) -> set[str]:
    """Module names a module's import statements name (``from a import b`` gives ``a`` and ``a.b``)."""
    found: set[str] = set()
    skip: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and _is_type_checking(node.test):
            skip.update(id(n) for child in node.body for n in ast.walk(child))
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = module.split(".")
                parent = parts if is_package else parts[:-1]
                parent = parent[:len(parent) - (node.level - 1)]
                base = ".".join([*parent, base] if base else parent)
            found.add(base)
            found.update(f"{base}.{alias.name}" for alias in node.names if alias.name != "*")
    return found


@lru_cache(maxsize=None)
def _module_info(module: str) -> tuple[str, str, frozenset[str]] | None:
    """``(display path, hash, imported module names)`` of one module, None if it has no source."""
    origin = _origin(module)
    if origin is None:
        return None
    source = Path(origin).read_text()
    tree = ast.parse(source, origin)
    is_package = Path(origin).name == "__init__.py"
    path = module.replace(".", "/") + ("/__init__.py" if is_package else ".py")
    return path, source_hash(source, origin), frozenset(_imported(tree, module, is_package))


def code_hashes(modules: tuple[str, ...] | list[str]) -> dict[str, str]:
    """``{path: hash}`` of the modules and everything of theirs they import, transitively.

    Paths are the module names as files (``synth/ppo/core.py``), the same on every
    machine. Followed: modules of ``synth`` and of each starting module's top-level package.

    >>> "synth/graph/trace.py" in code_hashes(["synth.graph.trace"])
    True
    """
    roots = {"synth", *(m.split(".")[0] for m in modules)}
    hashes: dict[str, str] = {}
    seen: set[str] = set()
    todo = list(modules)
    while todo:
        module = todo.pop()
        if module in seen:
            continue
        seen.add(module)
        parts = module.split(".")
        todo += [".".join(parts[:i]) for i in range(1, len(parts))]  # packages run their __init__
        if module.split(".")[0] not in roots or (excluded(module) and module not in modules):
            continue
        info = _module_info(module)
        if info is None:
            continue
        path, digest, imports = info
        hashes[path] = digest
        todo += [m for m in imports if m.split(".")[0] in roots]
    return dict(sorted(hashes.items()))


def combined_hash(hashes: dict[str, str]) -> str:
    """One sha256 over a ``{path: hash}`` table (sorted), the value a key covers."""
    blob = "\n".join(f"{p} {h}" for p, h in sorted(hashes.items()))
    return hashlib.sha256(blob.encode()).hexdigest()


def changed_modules(old: dict[str, str], new: dict[str, str]) -> list[str]:
    """Paths added, removed or changed between two code tables, sorted.

    >>> changed_modules({"a.py": "1", "b.py": "2"}, {"a.py": "1", "b.py": "3", "c.py": "4"})
    ['b.py', 'c.py']
    """
    return sorted(p for p in set(old) | set(new) if old.get(p) != new.get(p))


def clear_cache() -> None:
    """Forget hashed modules (for a process that edits source and re-keys, e.g. a test)."""
    _package_dirs.cache_clear()
    _module_info.cache_clear()
