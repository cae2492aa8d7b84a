"""The scheduler: run every stage whose inputs are ready, on N workers (``synth run -j N``).

The scheduler only orders stages by their inputs; an executor runs them. A worker runs one node
exactly as ``synth run NODE`` would (:func:`run_node`: load the pipeline, find the node's inputs
cached, run it through the store), so keys and artifacts are the same whoever runs it, and a
killed worker leaves what a killed ``synth run`` leaves: no finished-looking half run, the
checkpoint of a resumable stage, a released lock. Executors:

- ``local``: N worker processes (multiprocessing ``spawn``, each imports synth once);
- ``ray``: each stage a Ray task reserving the stage's ``num_cpus`` (:mod:`synth.pipeline.ray_executor`).

A node is handed to the executor only when it has room for it (a free worker; on Ray, free CPUs of the
cluster), so a node said to be running is running, its elapsed time is its own, and the time box is
asked whether it fits when it would start, not when it joined a queue.

A failed stage stops its dependants only; the others run on, and the run ends naming it.
"""

from __future__ import annotations

import concurrent.futures as cf
import importlib
import logging
import multiprocessing
import os
import signal
import sys
import time
from dataclasses import dataclass, field
from typing import Any

from synth.errors import SynthError
from synth.pipeline.cores import SHARE_ENV, scheduler_share
from synth.pipeline.children import die_with_parent, process_tree, wait_gone
from synth.pipeline.timebox import TimeBoxStop, stopped_at_deadline

log = logging.getLogger("synth")


@dataclass(frozen=True)
class NodeJob:
    """What a worker needs to run one node of a pipeline (plain values: it crosses processes)."""

    pipeline: str
    overrides: tuple[str, ...]
    root: str
    node: str
    force: bool
    modules: tuple[str, ...]
    receipts: str | None = None


def _import_stage_modules(modules: tuple[str, ...]) -> None:
    for module in modules:
        importlib.import_module(module)


_in_stage = False
_stopping = False


def _worker_init(modules: tuple[str, ...], cpu_share: int | None = None, scheduler: int | None = None) -> None:
    """A worker dies with the scheduler (pid ``scheduler``: a SIGKILLed ``synth run -j N`` leaves no worker
    running its stage), unwinds on SIGTERM like ``synth run`` does (checkpoints kept, work folder cleaned), and
    knows its share of the cores (``cpu_share``, in :data:`synth.pipeline.cores.SHARE_ENV`: what its
    stages' ``env_workers: auto`` may use).

    Ctrl-C reaches the worker through the scheduler (which sends SIGTERM to each worker), not
    straight from the terminal; an idle worker just exits, and a busy one exits before it would start
    another node (the pool may already have handed it the next one).
    """

    def interrupt(signum, frame):
        global _stopping
        _stopping = True
        if _in_stage:
            raise KeyboardInterrupt
        os._exit(128 + signum)

    if cpu_share is not None:
        os.environ[SHARE_ENV] = str(cpu_share)
    die_with_parent(scheduler)
    signal.signal(signal.SIGTERM, interrupt)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    logging.basicConfig(level=logging.WARNING, format="synth: %(message)s", stream=sys.stderr)
    _import_stage_modules(modules)


def run_node(job: NodeJob) -> dict[str, Any]:
    """Run one node whose inputs are finished; return its key, path and headline metric."""
    from synth.pipeline.runner import load_pipeline, run_pipeline

    global _in_stage
    if _stopping:  # told to stop while its last stage unwound: start nothing new
        os._exit(128 + signal.SIGTERM)
    _import_stage_modules(job.modules)
    pipe = load_pipeline(job.pipeline, list(job.overrides), job.root, receipts=job.receipts)
    _in_stage = True
    try:
        with stopped_at_deadline(pipe.nodes[job.node].spec.resumable):
            run = run_pipeline(pipe, [job.node], force=[job.node] if job.force else [], quiet=True)[job.node]
    finally:
        _in_stage = False
    spec = pipe.nodes[job.node].spec
    value = run.metrics.get(spec.headline) if spec.headline else None
    return {"key": run.key, "path": str(run.path), "headline": _headline(spec.headline, value),
            "receipt_check": run.manifest.get("receipt_check")}


def _headline(name: str | None, value: Any) -> str:
    if name is None or value is None:
        return ""
    return f"{name}={value:.4g}" if isinstance(value, float) else f"{name}={value}"


class LocalExecutor:
    """N spawned worker processes."""

    def __init__(self, jobs: int, modules: tuple[str, ...]):
        ctx = multiprocessing.get_context("spawn")
        self.jobs = jobs
        self.pool = cf.ProcessPoolExecutor(max_workers=jobs, mp_context=ctx, initializer=_worker_init,
                                           initargs=(modules, scheduler_share(jobs), os.getpid()))

    def slots(self) -> int:
        """How many nodes run at once: one per worker process."""
        return self.jobs

    def cost(self, num_cpus: int) -> int:
        """Slots a node takes: a worker, whatever its ``num_cpus``."""
        return 1

    def submit(self, job: NodeJob, num_cpus: int):
        return self.pool.submit(run_node, job)

    def wait(self, handles: list, timeout: float) -> list:
        done, _ = cf.wait(handles, timeout=timeout, return_when=cf.FIRST_COMPLETED)
        return list(done)

    def result(self, handle) -> dict[str, Any]:
        return handle.result()

    def shutdown(self, cancel: bool) -> None:
        """Wait for the workers to finish (``cancel`` False), or stop them: SIGTERM (each stage unwinds
        and keeps its checkpoint), :data:`STOP_GRACE_S` to do so, then SIGKILL to whatever is left of
        each worker and of what it started. Never an unbounded wait: a worker stuck in a stage, or a
        child of one holding the pool's pipes open, would otherwise hang the pool's own shutdown."""
        if not cancel:
            self.pool.shutdown(wait=True)
            return
        procs = [p for p in list(getattr(self.pool, "_processes", {}).values()) if p.is_alive()]
        trees = {}
        for proc in procs:
            trees.update(process_tree(proc.pid))
            try:
                os.kill(proc.pid, signal.SIGTERM)
            except ProcessLookupError:
                pass
        end = time.monotonic() + STOP_GRACE_S
        for proc in procs:
            proc.join(timeout=max(0.0, end - time.monotonic()))
        for proc in procs:
            if proc.is_alive():
                trees.update(process_tree(proc.pid))  # with the children started since the first look
                proc.kill()
        # A worker's children die with it (synth.pipeline.children); its watchdogs sweep up their
        # instance first. Anything still running after that is killed.
        for pid in wait_gone(trees, STOP_GRACE_S):
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        self.pool.shutdown(wait=False, cancel_futures=True)
        manager = getattr(self.pool, "_executor_manager_thread", None)
        if manager is not None:
            manager.join(timeout=STOP_GRACE_S)


#: Seconds a SIGTERMed worker has to unwind its stage before it and its children are SIGKILLed.
STOP_GRACE_S = 5.0


@dataclass
class NodeState:
    """One row of the live table."""

    node: str
    stage: str
    state: str = "waiting"
    started: float | None = None
    ended: float | None = None
    headline: str = ""
    error: str = ""
    receipt_differs: bool = False

    def elapsed(self) -> str:
        if self.started is None:
            return "-"
        return f"{(self.ended or time.time()) - self.started:.0f}s"


@dataclass
class Schedule:
    """The outcome of :func:`run_scheduled`: every needed node's final state."""

    states: dict[str, NodeState] = field(default_factory=dict)

    @property
    def failed(self) -> list[str]:
        return [n for n, s in self.states.items() if s.state == "failed"]

    @property
    def skipped(self) -> list[str]:
        return [n for n, s in self.states.items() if s.state == "skipped"]

    @property
    def stopped(self) -> list[str]:
        """Nodes the time box stopped (checkpointed: they resume on the next run)."""
        return [n for n, s in self.states.items() if s.state == "stopped"]

    @property
    def not_started(self) -> list[str]:
        """Nodes the time box did not start (they did not fit, or an input did not finish in it)."""
        return [n for n, s in self.states.items() if s.state == "not started"]

    @property
    def differs(self) -> list[str]:
        """Nodes recomputed from a receipt whose files differ from the receipt's."""
        return [n for n, s in self.states.items() if s.receipt_differs]


class PipelineFailed(SynthError):
    """One or more stages failed; their dependants did not run."""


def run_scheduled(pipe, targets: list[str] | None, *, jobs: int = 2, force: list[str] = (), executor=None,
                  display=None, deadline: float | None = None) -> Schedule:
    """Run the targets and what they need, every ready stage at once on ``jobs`` workers.

    Args:
        pipe: A loaded pipeline (its file, overrides and runs root are what workers load).
        targets: Node names; None or ``["all"]`` is every node.
        jobs: Local worker processes (ignored when ``executor`` is given).
        force: Nodes to rerun even if cached.
        executor: An executor (default: :class:`LocalExecutor` with ``jobs`` workers).
        display: ``fn(states)`` called on every change (the live table), or None.
        deadline: End of the time box (seconds since the epoch): no node starts that is not expected
            to finish by then (:mod:`synth.pipeline.timebox`; the stages themselves stop at it).

    Raises:
        KeyboardInterrupt: after stopping every worker (each stage resumes from its checkpoint).
    """
    from synth.pipeline.runner import cached_run, plan_runs

    if not targets or targets == ["all"]:
        targets = list(pipe.nodes)
    needed = pipe.upstream(targets)
    sched = Schedule({n: NodeState(n, pipe.nodes[n].spec.name) for n in needed})
    plan = plan_runs(pipe, needed, force)
    # a receipt recomputed for its dependants is run by its worker as `synth run NODE --force` would
    force = [*force, *(n for n, (action, _) in plan.items() if action == "recompute")]
    for name, (action, _) in plan.items():
        if action in ("cached", "receipt"):
            sched.states[name].state = action
            run = cached_run(pipe, name, verify=False)
            sched.states[name].headline = _headline(pipe.nodes[name].spec.headline,
                                                    run.metrics.get(pipe.nodes[name].spec.headline or ""))
    if all(s.state in ("cached", "receipt") for s in sched.states.values()):
        _show(display, sched)
        return sched
    modules = tuple(dict.fromkeys(pipe.nodes[n].spec.module for n in needed))
    executor = executor or LocalExecutor(jobs, modules)
    try:
        _loop(pipe, sched, executor, modules, force, display, deadline)
    except BaseException:
        executor.shutdown(cancel=True)
        raise
    executor.shutdown(cancel=False)
    return sched


def _loop(pipe, sched: Schedule, executor, modules: tuple, force, display,
          deadline: float | None = None) -> None:
    from synth.pipeline.timebox import fits

    states = sched.states
    root = str(pipe.store.root)
    receipts = str(pipe.store.receipts) if pipe.store.receipts is not None else None
    running: dict[Any, tuple[str, int]] = {}  # handle -> its node, and the slots the node holds
    # deepest first: a free worker takes the next step of a chain already begun (the evaluation of a finished
    # training) before it starts another chain, so results come chain by chain and a time box's end finds
    # finished chains, not trainings whose evaluations never started; the file's order among equals
    depth: dict[str, int] = {}
    order = sorted(states, key=lambda name: -_depth(pipe, name, depth))
    while True:
        room = executor.slots() - sum(cost for _, cost in running.values())
        for name in order:
            st = states[name]
            if st.state != "waiting":
                continue
            if all(states[src].state in ("done", "cached", "receipt") for src in pipe.nodes[name].inputs.values()):
                node = pipe.nodes[name]
                cpus = node.spec.cpus(node.config)
                cost = executor.cost(cpus)
                if running and cost > room:
                    continue  # no free worker: it stays waiting, and is asked again (and timed) when one is
                if deadline is not None:
                    ok, why = fits(pipe, name, deadline)
                    if not ok:
                        st.state, st.error = "not started", why
                        continue
                job = NodeJob(str(pipe.path), tuple(pipe.overrides), root, name, name in force, modules, receipts)
                handle = executor.submit(job, cpus)
                running[handle] = name, cost
                room -= cost
                st.state, st.started = "running", time.time()
        _settle(pipe, states)  # below a failure or what the time box stopped or left out (none of it starts above)
        _show(display, sched)
        if not running:
            return
        for handle in executor.wait(list(running), timeout=1.0):
            st = states[running.pop(handle)[0]]
            st.ended = time.time()
            try:
                out = executor.result(handle)
            except KeyboardInterrupt:
                raise
            except TimeBoxStop as exc:  # checkpointed at the deadline: resumes on the next run
                st.state, st.error = "stopped", str(exc)
                continue
            except BaseException as exc:  # a stage's failure stops its dependants only
                st.state, st.error = "failed", f"{type(exc).__name__}: {exc}".splitlines()[0]
                log.warning("%s failed: %s", st.node, st.error)
                log.debug("%s failed", st.node, exc_info=exc)
                continue
            if out["key"] != pipe.key(st.node):  # a worker with other code or files than this machine's
                st.state, st.error = "failed", f"the worker made key {out['key'][:12]}, expected {pipe.key(st.node)[:12]}"
                continue
            st.state, st.headline = "done", out["headline"]
            check = out.get("receipt_check")
            if check and not check.get("equal"):
                st.receipt_differs = True
                st.error = f"DIFFERS from its receipt: {', '.join(check['differing'][:3])}"


def _settle(pipe, states: dict[str, NodeState]) -> None:
    """Mark the waiting nodes that will not run: skipped below a failure, not started below a node the time
    box stopped or left out. ``states`` is in dependency order (``Pipeline.upstream``), so one pass reaches the
    end of every chain."""
    for name, st in states.items():
        if st.state != "waiting":
            continue
        ups = [states[src].state for src in pipe.nodes[name].inputs.values()]
        if any(u in ("failed", "skipped") for u in ups):
            st.state, st.error = "skipped", "an input failed"
        elif any(u in ("stopped", "not started") for u in ups):
            st.state, st.error = "not started", "an input did not finish in the time box"


def _depth(pipe, name: str, memo: dict[str, int]) -> int:
    """The longest chain of inputs above ``name`` (0 for a node with none)."""
    if name not in memo:
        memo[name] = 1 + max((_depth(pipe, src, memo) for src in pipe.nodes[name].inputs.values()), default=-1)
    return memo[name]


def _show(display, sched: Schedule) -> None:
    if display is not None:
        display(sched.states)


class Display:
    """The live table on a terminal (redrawn in place), plain lines otherwise (one per change)."""

    def __init__(self, stream=None, live: bool | None = None):
        self.stream = stream or sys.stderr
        self.live = self.stream.isatty() if live is None else live
        self._lines = 0
        self._last: dict[str, str] = {}

    def __call__(self, states: dict[str, NodeState]) -> None:
        if self.live:
            rows = [f"{'stage':<28} {'state':<9} {'elapsed':>8}  headline"]
            rows += [f"{s.node:<28} {s.state:<9} {s.elapsed():>8}  {s.headline or s.error}" for s in states.values()]
            if self._lines:
                self.stream.write(f"\x1b[{self._lines}F")
            self.stream.write("".join(f"\x1b[2K{r}\n" for r in rows))
            self._lines = len(rows)
        else:
            for s in states.values():
                if self._last.get(s.node) != s.state:
                    self._last[s.node] = s.state
                    extra = f" in {s.elapsed()}" if s.state in ("done", "failed") else ""
                    detail = f"  {s.headline or s.error}" if (s.headline or s.error) else ""
                    self.stream.write(f"synth: {s.node}: {s.state}{extra}{detail}\n")
        self.stream.flush()
