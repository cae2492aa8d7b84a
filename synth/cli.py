"""The `synth` command line: run, status, inspect, clean, stages, demo (and env, report).

Errors a user can fix (bad config key or value, unknown stage, pipeline or env id, missing
or corrupted artifact) print one line and exit with status 2, never a traceback.
"""

from __future__ import annotations

import argparse
import json
import logging
import shutil
import signal
import sys
import time
from pathlib import Path

from synth.errors import ConfigError, StageError, SynthError, did_you_mean

log = logging.getLogger(__name__)


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose usage errors are one line, like every other user error.

    argparse prints the whole usage block before the message (``--set`` with no value, a
    missing ``-p``); the message and a pointer to ``--help`` say the same in one line.
    Sub-command parsers inherit the class from :meth:`add_subparsers`.
    """

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see `{self.prog} --help`)\n")


def _age(seconds: float | None) -> str:
    if seconds is None:
        return "-"
    for unit, size in (("d", 86400), ("h", 3600), ("m", 60)):
        if seconds >= size:
            return f"{seconds / size:.0f}{unit}"
    return f"{seconds:.0f}s"


def _common(p: argparse.ArgumentParser, pipeline_required: bool = True, repeat_pipeline: bool = False) -> None:
    if repeat_pipeline:
        p.add_argument("-p", "--pipeline", action="append", required=True,
                       help="pipeline name or YAML path; repeat it for a report over several pipelines")
    else:
        p.add_argument("-p", "--pipeline", required=pipeline_required,
                       help="pipeline name (pipelines/NAME.yaml) or path to a YAML file")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="NODE.KEY=VALUE",
                   help="override a config value (repeatable); VALUE is read as YAML")
    p.add_argument("--root", help="runs root (default: $SYNTH_RUNS, else the pipeline's `root`, else ./runs)")
    p.add_argument("--receipts", metavar="DIR", help="folder of exported receipts (`synth receipts export`) that stand "
                   "for the runs the runs root lacks (default: the pipeline's `receipts`, where it exists)")


def cmd_run(args) -> int:
    from synth.pipeline.runner import dry_run, load_pipeline, run_pipeline
    from synth.pipeline.timebox import deadline_of

    pipe = load_pipeline(args.pipeline, args.overrides, args.root, receipts=args.receipts)
    targets = pipe.targets(args.stages or ["all"])
    force = list(pipe.nodes) if args.force and targets == ["all"] else (targets if args.force else [])
    if args.jobs < 1:
        raise ConfigError(f"-j expects a positive number of workers, got {args.jobs}")
    if args.address and args.executor != "ray":
        raise ConfigError("--address names a Ray cluster; add --executor ray")
    deadline = deadline_of(args.until, args.budget)
    if deadline is not None and args.executor == "ray":
        raise ConfigError("--until/--budget run on local workers (-j N); a Ray cluster's tasks do not see the deadline")
    if args.dry_run:
        for node, action, reason in dry_run(pipe, targets, force):
            print(f"{'would run' if action == 'run' else 'cached':<10} {node:<28} {reason}")
        return 0
    if args.jobs == 1 and args.executor == "local" and deadline is None:
        runs = run_pipeline(pipe, targets, force=force, quiet=args.quiet)
        if not args.quiet:
            for name, run in runs.items():
                print(f"{name:<24} {run.key[:12]}  {run.path}")
        differs = [n for n, r in runs.items() if r.manifest.get("receipt_check", {}).get("equal") is False]
        return _receipts_differ(differs, runs) if differs else 0
    return _run_scheduled(args, pipe, targets, force, deadline)


def _receipts_differ(nodes: list[str], runs) -> int:
    """The loud line of recomputed runs whose files differ from their receipts (same key, another result)."""
    detail = "; ".join(f"{n} {runs[n].key[:12]}: {', '.join(runs[n].manifest['receipt_check']['differing'][:3])}"
                       for n in nodes)
    print(f"synth: error: RECOMPUTED RUNS DIFFER FROM THEIR RECEIPTS (same key, other files): {detail}; "
          "`synth inspect KEY` names each run's numerics and machine", file=sys.stderr)
    return 1


def _run_scheduled(args, pipe, targets, force, deadline: float | None = None) -> int:
    import os

    from synth.pipeline.scheduler import Display, run_scheduled
    from synth.pipeline.timebox import DEADLINE_ENV, EXIT_TIME_BOX

    executor = None
    if args.executor == "ray":
        from synth.pipeline.ray_executor import RayExecutor

        executor = RayExecutor(pipe, address=args.address)
    if deadline is not None:  # before any worker starts: each inherits it
        os.environ[DEADLINE_ENV] = repr(deadline)
    sched = run_scheduled(pipe, targets, jobs=args.jobs, force=force, executor=executor,
                          display=Display(live=False if args.quiet else None), deadline=deadline)
    if deadline is not None:
        print(_time_box_line(sched, deadline), file=sys.stderr)
    status = 0
    if sched.differs:
        runs = {n: pipe.store.get(pipe.nodes[n].spec.name, pipe.key(n)) for n in sched.differs}
        status = _receipts_differ(sched.differs, runs)
    if sched.failed:
        errors = "; ".join(f"{n} ({sched.states[n].error})" for n in sched.failed)
        skipped = f"; not run, an input failed: {', '.join(sched.skipped)}" if sched.skipped else ""
        print(f"synth: error: failed: {errors}{skipped}", file=sys.stderr)
        return 1
    if status:
        return status
    return EXIT_TIME_BOX if sched.stopped or sched.not_started else 0


def _time_box_line(sched, deadline: float) -> str:
    """The last line of a time-boxed run: what finished, what the time box stopped, what it did not start."""
    states = sched.states
    ran = [n for n, s in states.items() if s.state == "done"]
    kept = [n for n, s in states.items() if s.state in ("cached", "receipt")]
    parts = [f"{len(ran) + len(kept)} finished ({len(ran)} run now, {len(kept)} cached or receipts)"]
    if sched.stopped:
        parts.append(f"{len(sched.stopped)} stopped for the time box, resuming from their checkpoints on the next run "
                     f"({', '.join(sched.stopped)})")
    if sched.not_started:
        shown = "; ".join(f"{n}: {states[n].error}" for n in sched.not_started[:4])
        more = f"; and {len(sched.not_started) - 4} more" if len(sched.not_started) > 4 else ""
        parts.append(f"{len(sched.not_started)} not started ({shown}{more})")
    if sched.failed:
        parts.append(f"{len(sched.failed)} failed ({', '.join(sched.failed)})")
    when = time.strftime("%Y-%m-%d %H:%M", time.localtime(deadline))
    rest = "; run the same command again to go on" if sched.stopped or sched.not_started else ""
    return f"synth: time box until {when}: " + "; ".join(parts) + rest


def _status_line(row, first: str) -> str:
    text = " ".join(x for x in (row.headline, row.detail) if x)
    return f"{first:<24} {row.state:<12} {row.key:<13} {_age(row.age_s):>5}  {text}"


def cmd_status(args) -> int:
    from dataclasses import asdict

    from synth.pipeline.runner import load_pipeline, pipeline_status

    pipe = load_pipeline(args.pipeline, args.overrides, args.root, receipts=args.receipts)
    rows = pipeline_status(pipe)
    matrix_of = {node: m for m in pipe.matrices.values() for node in m.nodes.values()}
    if args.json:
        print(json.dumps({"pipeline": pipe.name, "path": str(pipe.path), "root": str(pipe.store.root),
                          "nodes": [{**asdict(r), "key": pipe.key(r.node), "axes": pipe.axes.get(r.node, {}),
                                     "matrix": matrix_of[r.node].template if r.node in matrix_of else None}
                                    for r in rows]}, indent=2, default=str))
        return 0
    receipts = f", receipts in {pipe.store.receipts}" if pipe.store.receipts is not None else ""
    print(f"pipeline {pipe.name} ({pipe.path}), runs in {pipe.store.root}{receipts}")
    print(f"{'stage':<24} {'state':<12} {'key':<13} {'age':>5}  headline / detail")
    by_node = {r.node: r for r in rows}
    shown: set[str] = set()
    for row in rows:
        m = matrix_of.get(row.node)
        if m is None:
            print(_status_line(row, row.node))
            continue
        if m.template in shown:
            continue
        shown.add(m.template)
        members = [by_node[n] for n in m.nodes.values() if n in by_node]
        grid = " x ".join(f"{a}=[{', '.join(map(str, v))}]" for a, v in m.axes.items())
        cached = sum(r.state == "cached" for r in members)
        print(f"{m.template}  matrix {grid}: {len(members)} nodes, {cached} cached")
        for r in members:
            axes = " ".join(f"{a}={v}" for a, v in pipe.axes[r.node].items())
            print(f"  {axes:<20} " + _status_line(r, r.node))
    return 0


def _find_run(args):
    from synth.pipeline.registry import all_stages
    from synth.pipeline.runner import cached_run, load_pipeline
    from synth.pipeline.store import Store, runs_root

    target = args.target
    if args.pipeline:
        pipe = load_pipeline(args.pipeline, args.overrides, args.root, receipts=args.receipts)
        if target in pipe.nodes:
            run = cached_run(pipe, target, verify=True)
            if run is None:
                raise StageError(f"{target} has not run with the current config of pipeline {pipe.name}; "
                                 f"run `synth run {target} -p {pipe.name}` (see `synth status -p {pipe.name}`)")
            return run
        store = pipe.store
    else:
        store = Store(runs_root(args.root), receipts=args.receipts)
    stages = all_stages()
    if target in stages:
        runs = store.runs(target)
        if not runs:
            raise StageError(f"no finished {target} run under {store.root}")
        return runs[-1]
    found = store.find(target) if len(target) >= 4 else []
    if len(found) == 1:
        return found[0]
    if len(found) > 1:
        raise StageError(f"key prefix {target} is ambiguous: {', '.join(r.key[:12] for r in found)}")
    raise StageError(f"`{target}` is neither a stage ({', '.join(sorted(stages))}) nor a run key under {store.root}")


def cmd_inspect(args) -> int:
    from synth.pipeline.registry import get_stage

    run = _find_run(args)
    m = run.manifest
    if args.trace:
        return _export_trace(run, args.trace)
    problems = run.verify()
    if args.json:
        print(json.dumps(m, indent=2, sort_keys=True))
        return 0
    print(f"{m['stage']} run {run.key[:12]} ({m.get('pipeline')}/{m.get('node')})  {run.path}")
    print(f"  finished {m.get('finished')}  in {m.get('duration_s', 0):.1f}s  seed {m.get('seed')}  "
          f"integrity: {'OK' if not problems else 'CORRUPTED: ' + '; '.join(problems)}")
    print("  config: " + ", ".join(f"{k}={v}" for k, v in m.get("config", {}).items()))
    if m.get("settings"):
        print("  settings (not in the key): " + ", ".join(f"{k}={v}" for k, v in m["settings"].items()))
    for slot, ref in m.get("inputs", {}).items():
        print(f"  input {slot}: {ref['stage']} {ref['key'][:12]}")
    _print_numerics(m.get("numerics"))
    print("  files:")
    for f in m.get("files", []):
        print(f"    {f['path']:<40} {f['size']:>10} B  {f['sha256'][:12]}")
    scalars = {k: v for k, v in m.get("metrics", {}).items() if isinstance(v, (int, float, str, bool))}
    if scalars:
        print("  metrics: " + ", ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in scalars.items()))
    for fn in get_stage(m["stage"]).summarize:
        print()
        print(fn(run))
    from synth.pipeline.store import TENSORBOARD_DIR

    if (run.path / TENSORBOARD_DIR).is_dir():
        print(f"\ntensorboard logs: {run.path / TENSORBOARD_DIR}  (tensorboard --logdir {run.path / TENSORBOARD_DIR})")
    figures = [f["path"] for f in m.get("files", []) if f["path"].endswith(".png")]
    if figures:
        print("\nfigures:\n" + "\n".join(f"  {run.path / p}" for p in figures))
    return 0


def _print_numerics(record: dict | None) -> None:
    """The numerics lines of ``synth inspect``: the profile (in the key), what ran, the machine."""
    if not record:
        print("  numerics: not recorded (the run predates numerics profiles)")
        return
    seen = record.get("observed", {})
    print(f"  numerics (in the key): {record['profile']}: {record.get('description', '')}")
    print(f"    ran: torch {seen.get('aten_capability')} kernels, {seen.get('torch_threads')} torch thread(s), "
          f"deterministic={seen.get('deterministic')}, oneDNN max ISA {seen.get('ONEDNN_MAX_CPU_ISA') or 'native'}, "
          f"MKL_CBWR {seen.get('MKL_CBWR') or 'native'}, OpenBLAS {seen.get('openblas_coretype') or '-'}")
    builds = record.get("builds", {})
    print(f"    machine: {record.get('cpu_model') or '?'} ({' '.join(record.get('isa', []))}); "
          + ", ".join(f"{k} {v.split(' ')[0]}" for k, v in builds.items()))


def _export_trace(run, out: str) -> int:
    from synth.artifacts import load_json, save_json
    from synth.graph.trace import chrome_trace

    if "traces.json" not in {f["path"] for f in run.manifest.get("files", [])}:
        raise StageError(f"{run.stage} run {run.key[:12]} has no traces.json; --trace exports the call traces "
                         "of an evaluate (or demo) run")
    episodes = load_json(run.file("traces.json"))
    trace = chrome_trace(episodes, name=f"{run.manifest.get('node', run.stage)} {run.key[:12]}")
    save_json(Path(out), trace)
    calls = sum(e["ph"] == "X" for e in trace["traceEvents"])
    print(f"wrote {out}: {calls} calls over {len(episodes)} episodes (open it in https://ui.perfetto.dev "
          "or chrome://tracing; one track per episode, 1 step = 1 ms)")
    return 0


def cmd_clean(args) -> int:
    from synth.pipeline.runner import load_pipeline

    pipe = load_pipeline(args.pipeline, args.overrides, args.root, receipts=args.receipts)
    doomed: list[Path] = []
    for stage in dict.fromkeys(n.spec.name for n in pipe.nodes.values()):
        doomed += [p.path for p in pipe.store.partials(stage) if not p.running]
        doomed += pipe.store.strays(stage)
    for name, n in pipe.nodes.items():
        current = pipe.key(name)
        doomed += [r.path for r in pipe.store.node_runs(n.spec.name, pipe.name, name)
                   if args.all or r.key != current]
    failed = []
    for path in dict.fromkeys(doomed):
        print(("would remove " if args.dry_run else "removing ") + str(path))
        if not args.dry_run:
            try:
                shutil.rmtree(path)
            except OSError as exc:
                failed.append(f"cannot remove {path}: {exc.strerror or exc} ({exc.filename or path})")
    if not doomed:
        print("nothing to clean")
    for line in failed:
        print(f"synth: error: {line}", file=sys.stderr)
    return 1 if failed else 0


def cmd_receipts_export(args) -> int:
    from synth.pipeline.receipts import INDEX, export_receipts
    from synth.pipeline.runner import _read_pipeline_file, find_pipeline, load_pipeline

    path = find_pipeline(args.pipeline)
    out = args.out or _read_pipeline_file(path).get("receipts") or f"receipts/{path.stem}"
    # the folder's receipts stand for their runs (as --receipts would make them): else an export from a fresh
    # runs root would count their nodes as not finished and rewrite the index without them
    receipts = args.receipts or (str(out) if (Path(out) / INDEX).is_file() else None)
    pipe = load_pipeline(args.pipeline, args.overrides, args.root, receipts=receipts)
    if args.max_file_kib < 1:
        raise ConfigError(f"--max-file-kib expects a positive size in KiB, got {args.max_file_kib}")
    stages = {n.spec.name for n in pipe.nodes.values()}
    for name in args.whole:
        if name not in stages:
            raise ConfigError(f"--whole names a stage of the pipeline's nodes ({', '.join(sorted(stages))}), "
                              f"got {name!r}{did_you_mean(name, stages)}")
    result = export_receipts(pipe, out, max_bytes=args.max_file_kib * 1024, prune=args.prune, whole=tuple(args.whole))
    done = len(result.written) + len(result.unchanged)
    print(f"receipts of {pipe.name} in {result.out}: {done} of {len(pipe.nodes)} nodes ({len(result.written)} written, "
          f"{len(result.unchanged)} unchanged), {result.bytes / 1024:.0f} KiB; {result.left_out} files left out "
          f"(weights, arrays, over {args.max_file_kib} KiB)")
    if result.missing:
        shown = ", ".join(result.missing[:8]) + (f" and {len(result.missing) - 8} more (`synth status` lists them)"
                                                 if len(result.missing) > 8 else "")
        print(f"not finished, no receipt ({len(result.missing)}): {shown}")
    if result.pruned:
        print(f"pruned {len(result.pruned)} receipts of superseded keys")
    if result.stale:
        print(f"{len(result.stale)} receipts of keys no node has now are left in {result.out} (--prune removes them)")
    return 0


def cmd_stages(args) -> int:
    from synth.pipeline.config import describe_config
    from synth.pipeline.registry import all_stages, get_stage

    if args.name:
        spec = get_stage(args.name)
        print(f"{spec.name} (version {spec.version}): {spec.description}")
        print(f"inputs: {', '.join(spec.inputs) or 'none'}")
        for name, tp, default, doc in describe_config(spec.config):
            print(f"  {name:<22} {tp:<28} {default:<24} {doc}")
        return 0
    for spec in all_stages().values():
        print(f"{spec.name:<14} inputs: {', '.join(spec.inputs) or '-':<28} {spec.description}")
    return 0


def cmd_demo(args) -> int:
    from synth.pipeline.registry import get_stage
    from synth.pipeline.runner import load_pipeline, run_pipeline

    t0 = time.time()
    pipe = load_pipeline("demo", args.overrides, args.root)
    run = run_pipeline(pipe, ["demo"], quiet=args.quiet)["demo"]
    for fn in get_stage("demo").summarize:
        print(fn(run))
    print(f"\nrun {run.key[:12]} in {run.path} ({time.time() - t0:.1f}s); "
          f"try `synth status -p demo` and `synth inspect demo -p demo`")
    return 0


def cmd_report(args) -> int:
    from synth.pipeline.runner import load_pipeline
    from synth.report.compare import compare, read_numbers
    from synth.report.core import build_report

    pipes = [load_pipeline(name, args.overrides, args.root, receipts=args.receipts) for name in args.pipeline]
    # a report of nothing but "Not run yet" rows is no report (one pipeline of several may have none)
    if not any(p.store.get(p.nodes[n].spec.name, p.key(n)) is not None for p in pipes for n in p.nodes):
        names = ", ".join(p.name for p in pipes)
        raise SynthError(f"nothing of pipeline{'s' * (len(pipes) > 1)} {names} has run yet under "
                         f"{pipes[0].store.root}: run `synth run all -p {pipes[0].name}` first (or name the runs "
                         "root with --root)")
    reference = read_numbers(args.compare) if args.compare else None  # read first: --out may overwrite it
    path = build_report(pipes, args.out, name=args.name, teacher_level=args.teacher_level)
    print(f"report: {path} (and {path.with_name('REPORT.html').name} beside it)")
    if reference is None:
        return 0
    result = compare(read_numbers(path.parent), reference, args.compare)
    print(result.line())
    return 0 if result.reproduced else 1


def _add_run_parser(sub) -> None:
    """``synth run``: which stages, how many at a time, where, and within which time box."""
    p = sub.add_parser("run", help="run stages of a pipeline (cached runs are reused)")
    p.add_argument("stages", nargs="*", metavar="STAGE", help="stages to run, with what they need (default: all): node names, a matrix entry's "
                   "name for all its nodes, or globs ('eval_*_s1')")
    _common(p)
    p.add_argument("--force", action="store_true", help="rerun the named stages even if cached")
    p.add_argument("-j", "--jobs", type=int, default=1, metavar="N",
                   help="run every stage whose inputs are ready on N local worker processes (default 1)")
    p.add_argument("--executor", choices=("local", "ray"), default="local",
                   help="local worker processes, or each stage a Ray task (pip install 'synth[ray]')")
    p.add_argument("--address", help="Ray cluster address (with --executor ray; default: a local Ray instance)")
    p.add_argument("--dry-run", action="store_true", help="list what would run and why, run nothing")
    p.add_argument("--until", metavar="HH:MM", help="time box: start no node that is not expected to finish by then "
                   "(today's HH:MM, tomorrow's once it has passed, or an ISO date and time), and stop the resumable ones "
                   "still running at it (they resume from their checkpoint on the next run); exit 75 while work is left")
    p.add_argument("--budget", metavar="DURATION", help="time box of this long from now: 90 (minutes), 45m, 6h, 1h30m "
                   "(with --until: the earlier of the two)")
    p.set_defaults(fn=cmd_run)


def _add_report_parsers(sub) -> None:
    """``synth report`` and ``synth receipts``: what is read out of the runs."""
    p = sub.add_parser("report", help="write <runs root>/reports/<pipeline>/REPORT.md from the cached runs (or one "
                       "report over several pipelines: -p A -p B --name NAME)")
    _common(p, repeat_pipeline=True)
    p.add_argument("--name", help="the report's folder under --out (default: the pipeline's name; "
                   "required with several pipelines)")
    p.add_argument("--out", metavar="DIR", help="parent folder of the report (default: <runs root>/reports, "
                   "git-ignored; `--out reports` writes the committed reference reports/<pipeline>)")
    p.add_argument("--compare", metavar="REPORT_DIR", help="compare the new report's numbers with a reference "
                   "report's (e.g. reports/quick) and print one line; exit 1 if they differ")
    p.add_argument("--teacher-level", type=float, metavar="P", help="sampled success under which a teacher makes "
                   "every row below it uninformative (default: the pipeline's report.teacher_level, else 0.8)")
    p.set_defaults(fn=cmd_report)

    p = sub.add_parser("receipts", help="export each finished run's manifest and small outputs into a folder to commit")
    rsub = p.add_subparsers(dest="receipts_command", required=True, metavar="ACTION")
    e = rsub.add_parser("export", help="write receipts/<pipeline>/<stage>/<key>/: manifest.json, metrics, curves, "
                        "tables and figures of every node with a finished run (no weights, no arrays)")
    _common(e)
    e.add_argument("--out", metavar="DIR", help="receipts folder (default: the pipeline's `receipts`, else "
                   "receipts/<pipeline>); the receipts already there stand for their runs (as --receipts DIR would), "
                   "so an export from a fresh runs root keeps them")
    e.add_argument("--max-file-kib", type=int, default=1024, metavar="KIB",
                   help="largest file a receipt holds, in KiB (default 1024); larger ones are listed, not copied")
    e.add_argument("--prune", action="store_true", help="remove the folder's receipts of keys no node has now")
    e.add_argument("--whole", action="append", default=[], metavar="STAGE",
                   help="export every file of this stage's runs, weights too (at most 8 MiB a file), so that a fresh "
                   "machine reads them instead of recomputing them; repeatable (e.g. --whole teacher)")
    e.set_defaults(fn=cmd_receipts_export)


def build_parser() -> argparse.ArgumentParser:
    # --quiet / --verbose work before or after the command (SUPPRESS keeps one from hiding the other)
    flags = _Parser(add_help=False)
    flags.add_argument("--quiet", "-q", action="store_true", default=argparse.SUPPRESS,
                       help="no progress bars or info logs")
    flags.add_argument("--verbose", "-v", action="store_true", default=argparse.SUPPRESS,
                       help="debug logs and tracebacks")
    flags.add_argument("--numerics", default=argparse.SUPPRESS, metavar="PROFILE",
                       help="numerics profile every stage computes under and is keyed by: avx2 (default: AVX2 code paths "
                            "and one thread in every library, for any x86-64 CPU with AVX2), baseline (pre-AVX paths), "
                            "native (each library's own choice: fastest, this kind of CPU only); also $SYNTH_NUMERICS "
                            "(synth/numerics.py)")
    parser = _Parser(prog="synth", description="Policy graphs: synthesis from a teacher, and hard routing over a specialist pool.",
                                     parents=[flags])
    from synth import __version__

    parser.add_argument("--version", action="version", version=f"synth {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    _add_parser = sub.add_parser

    def add_parser(name, **kwargs):
        return _add_parser(name, parents=[flags], **kwargs)

    sub.add_parser = add_parser

    _add_run_parser(sub)

    p = sub.add_parser("status", help="state of each stage of a pipeline (matrix nodes grouped by their axes)")
    _common(p)
    p.add_argument("--json", action="store_true", help="print the state of every node as JSON")
    p.set_defaults(fn=cmd_status)

    p = sub.add_parser("inspect", help="show a run: manifest and a stage-specific summary")
    p.add_argument("target", metavar="STAGE|KEY")
    _common(p, pipeline_required=False)
    p.add_argument("--json", action="store_true", help="print the raw manifest")
    p.add_argument("--trace", metavar="OUT.json", help="export the run's call traces as Chrome trace-event JSON "
                   "(Perfetto, chrome://tracing)")
    p.set_defaults(fn=cmd_inspect)

    p = sub.add_parser("clean", help="remove superseded and interrupted runs of a pipeline")
    _common(p)
    p.add_argument("--all", action="store_true", help="remove every run of the pipeline's stages")
    p.add_argument("--dry-run", action="store_true", help="only list what would be removed")
    p.set_defaults(fn=cmd_clean)

    _add_report_parsers(sub)

    p = sub.add_parser("stages", help="list stages, or one stage's config fields")
    p.add_argument("name", nargs="?")
    p.set_defaults(fn=cmd_stages)

    p = sub.add_parser("demo", help="run a hand-built policy graph on MiniGrid and print its call trace")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="demo.KEY=VALUE")
    p.add_argument("--root", help="runs root (default: $SYNTH_RUNS, else ./runs)")
    p.set_defaults(fn=cmd_demo)

    try:
        from synth.envs.cli import add_env_parser
    except ImportError:
        pass
    else:
        add_env_parser(sub)
    return parser


def _interrupt(signum, frame) -> None:
    raise KeyboardInterrupt


def _apply_numerics(argv: list[str] | None) -> None:
    """Put this process under its numerics profile before anything loads numpy or torch (OpenBLAS
    reads its core type when it loads): ``--numerics`` is read ahead of the parser, which imports them."""
    from synth import numerics

    early = argparse.ArgumentParser(add_help=False)
    early.add_argument("--numerics")
    known, _ = early.parse_known_args(sys.argv[1:] if argv is None else argv)
    numerics.apply(known.numerics)


def main(argv: list[str] | None = None) -> int:
    try:
        _apply_numerics(argv)
    except SynthError as exc:
        print(f"synth: error: {exc}", file=sys.stderr)
        return 2
    parser = build_parser()
    args = parser.parse_args(argv)
    args.quiet = getattr(args, "quiet", False)
    args.verbose = getattr(args, "verbose", False)
    level = logging.DEBUG if args.verbose else logging.WARNING if args.quiet else logging.INFO
    logging.basicConfig(level=level, format="synth: %(message)s", stream=sys.stderr)
    # SIGTERM unwinds like Ctrl-C: a non-resumable stage's work folder is removed, a resumable
    # one keeps its checkpoint, and the lock is released
    signal.signal(signal.SIGTERM, _interrupt)
    try:
        return int(args.fn(args) or 0)
    except SynthError as exc:
        if args.verbose:
            raise
        print(f"synth: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("synth: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # e.g. `synth status | head`
        sys.stderr.close()
        return 0


if __name__ == "__main__":
    sys.exit(main())
