"""The stage registry: every stage declares its config type, its inputs and its code.

A stage is a function ``run(ctx) -> metrics`` decorated with :func:`stage`. Its cache key is
derived from the stage name, its validated config, its inputs' keys, the normalised source of
its module and the synth modules that imports (:mod:`synth.pipeline.code`) and a manual
``version``, bumped only when outputs change for a reason no module's source shows.

Extra stages (yours, or a test's) are loaded from the modules named in the environment
variable ``SYNTH_STAGE_MODULES`` (comma separated), the way pytest loads plugins.
"""

from __future__ import annotations

import dataclasses
import importlib
import logging
import os
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from synth.errors import StageError, did_you_mean

if TYPE_CHECKING:
    from synth.pipeline.store import Run
    from synth.report.context import ReportContext

#: Modules that define the built-in stages, imported on first use of the registry.
STAGE_MODULES = (
    "synth.demo.stage",
    "synth.teacher.stage",
    "synth.teacher.rollouts",
    "synth.saliency.stage",
    "synth.regimes.stage",
    "synth.distill.stage",
    "synth.finetune.stage",
    "synth.routing.stage",
    "synth.routing.browser",
    "synth.teacher.browser",
    "synth.saliency.browser",
    "synth.regimes.browser",
)

_REGISTRY: dict[str, StageSpec] = {}
_loaded = False


@dataclass(frozen=True)
class StageSpec:
    """What the runner needs to know about a stage."""

    name: str
    fn: Callable[[StageContext], dict[str, Any] | None]
    config: type
    inputs: tuple[str, ...]
    version: str
    headline: str | None
    resumable: bool
    description: str
    files: Callable[[Any], dict[str, Any]] | None = None
    module: str = ""
    code: Callable[[Any], Iterable[str] | None] | None = None
    num_cpus: int | Callable[[Any], int] = 1
    summarize: list[Callable[[Run], str]] = field(default_factory=list, compare=False)
    report: list[Callable[[ReportContext], list[str]]] = field(default_factory=list, compare=False)
    report_across: list[Callable[[ReportContext], list[str]]] = field(default_factory=list, compare=False)

    @property
    def required_inputs(self) -> tuple[str, ...]:
        """Input slots the stage cannot run without."""
        return tuple(s for s in self.inputs if not s.endswith("?"))

    def code_modules(self, config: Any) -> tuple[str, ...]:
        """Modules whose source a run with ``config`` depends on (their imports are followed)."""
        narrowed = self.code(config) if self.code is not None else None
        return tuple(narrowed) if narrowed is not None else (self.module,)

    def cpus(self, config: Any) -> int:
        """CPU cores one run with ``config`` uses (what ``--executor ray`` reserves for it)."""
        return max(1, int(self.num_cpus(config) if callable(self.num_cpus) else self.num_cpus))

    @property
    def input_slots(self) -> tuple[str, ...]:
        """All input slot names, without the ``?`` that marks optional ones."""
        return tuple(s.rstrip("?") for s in self.inputs)


@dataclass
class StageContext:
    """What a running stage sees.

    Attributes:
        config: The validated, frozen config dataclass.
        inputs: Finished upstream runs by input slot (each has ``.path`` and ``.manifest``).
        out: Folder to write outputs into; it becomes ``runs/<stage>/<key>/`` on success. For
            resumable stages it survives a killed run, so checkpoints written there resume.
        node: Name of the pipeline node being run.
        key: The run's cache key.
        quiet: True when progress bars are off (``--quiet``).
        resumed: True when this run continues an interrupted one's work folder (a resumable stage).
    """

    config: Any
    inputs: dict[str, Run]
    out: Path
    node: str
    key: str
    quiet: bool = False
    resumed: bool = False
    log: logging.Logger = field(default_factory=lambda: logging.getLogger("synth"))
    inexact: list[str] = field(default_factory=list)

    def inexact_resume(self, why: str) -> None:
        """Say that this resumed run cannot equal an uninterrupted one (an env whose state no checkpoint
        holds: Chromium, ViZDoom): the manifest then records its ``resumes`` and the report marks its rows."""
        if self.resumed and why not in self.inexact:
            self.inexact.append(why)

    @property
    def seed(self) -> int | None:
        """The config's ``seed`` field, if it has one."""
        return getattr(self.config, "seed", None)

    def progress(self, iterable: Iterable | None = None, *, total: int | None = None,
                 desc: str | None = None, unit: str = "it"):
        """A tqdm progress bar on stderr: shown on a terminal, silent under ``--quiet`` or in logs.

        Its lock is a thread lock. tqdm's default is a multiprocessing RLock, a named semaphore made by the
        first bar, disabled or not; a ``synth run -j N`` worker that leaves by ``os._exit`` or SIGKILL never
        unlinks it, and the resource tracker then warns of "leaked semaphore objects" at the end of every
        interrupted run. A spawned worker shares no lock with another process anyway."""
        import threading

        from tqdm.auto import tqdm

        if not isinstance(getattr(tqdm, "_lock", None), type(threading.RLock())):
            tqdm.set_lock(threading.RLock())
        return tqdm(iterable, total=total, desc=desc or self.node, unit=unit,
                    disable=True if self.quiet else None, leave=False, dynamic_ncols=True)


def stage(name: str, *, config: type, inputs: Iterable[str] = (), version: str = "1",
          headline: str | None = None, resumable: bool = False,
          files: Callable[[Any], dict[str, Any]] | None = None,
          code: Callable[[Any], Iterable[str] | None] | None = None,
          num_cpus: int | Callable[[Any], int] = 1):
    """Register ``fn(ctx) -> metrics`` as the stage ``name``.

    Args:
        name: Stage name, also the folder under the runs root.
        config: Frozen dataclass type of the stage's config.
        inputs: Input slot names (a trailing ``?`` marks an optional slot). By default slot
            ``x`` is fed by the pipeline node named ``x``.
        version: Manual code version, part of the cache key: the source of the stage's module
            and what it imports is already (see :mod:`synth.pipeline.code`); bump it when
            outputs change for another reason.
        headline: Metric shown by ``synth status``.
        resumable: Keep the work folder of a killed run so the stage can resume from it.
        files: ``fn(config) -> {field: path}`` for config fields that name external files; the
            sha256 of each file's content becomes part of the cache key.
        code: ``fn(config) -> module names | None`` narrows the code a run depends on (e.g. a
            loaded teacher depends on its loading module only); None keeps the default, the
            stage's module and its transitive synth imports.
        num_cpus: CPU cores one run uses, or ``fn(config) -> cores`` (a teacher with 8
            subprocess envs uses 8); what ``--executor ray`` reserves for each run.
    """
    if not dataclasses.is_dataclass(config):
        raise TypeError(f"stage {name}: config must be a dataclass type, got {config!r}")

    def decorate(fn):
        _REGISTRY[name] = StageSpec(
            name=name, fn=fn, config=config, inputs=tuple(inputs), version=str(version),
            headline=headline, resumable=resumable, files=files, module=fn.__module__, code=code,
            num_cpus=num_cpus,
            description=(fn.__doc__ or "").strip().split("\n")[0],
        )
        return fn

    return decorate


def summary(name: str):
    """Register ``fn(run) -> str`` as extra text shown by ``synth inspect`` for a stage."""

    def decorate(fn):
        _REGISTRY[name].summarize.append(fn)
        return fn

    return decorate


def report_section(name: str, *, across: bool = False):
    """Register ``fn(ctx) -> lines`` as stage ``name``'s section of ``synth report``.

    ``synth report`` calls the sections of a pipeline's stages in pipeline order (the order of
    each stage's first node) and joins the Markdown lines they return; a section returns ``[]``
    when it has nothing to show. ``ctx`` is a :class:`synth.report.context.ReportContext`:
    ``ctx.nodes(stage)`` are the finished nodes of that stage, ``ctx.runs[node]`` their runs.

    Args:
        name: The stage whose section this is (registered before, by :func:`stage`).
        across: A section of the report over several pipelines (``synth report -p A -p B
            --name N``), which reads every run of the pipelines' nodes of this stage
            (``ctx.node_runs(stage)``), not only the current ones.
    """

    def decorate(fn):
        spec = _REGISTRY[name]
        (spec.report_across if across else spec.report).append(fn)
        return fn

    return decorate


def _load() -> None:
    global _loaded
    if _loaded:
        return
    _loaded = True
    extra = [m.strip() for m in os.environ.get("SYNTH_STAGE_MODULES", "").split(",") if m.strip()]
    for module in (*STAGE_MODULES, *extra):
        try:
            importlib.import_module(module)
        except ModuleNotFoundError as exc:
            if module in extra and exc.name == module:
                raise StageError(f"SYNTH_STAGE_MODULES names {module!r}, which cannot be imported") from exc
            raise


def get_stage(name: str) -> StageSpec:
    """Return the registered stage ``name`` or raise a StageError listing the valid ones."""
    _load()
    if name not in _REGISTRY:
        raise StageError(
            f"unknown stage `{name}`.{did_you_mean(name, _REGISTRY)} "
            f"Stages: {', '.join(sorted(_REGISTRY))}"
        )
    return _REGISTRY[name]


def all_stages() -> dict[str, StageSpec]:
    """Every registered stage by name."""
    _load()
    return dict(_REGISTRY)
