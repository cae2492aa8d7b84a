"""Pipelines: load a YAML file of stage nodes, key every node, run what is not cached.

A pipeline file::

    description: one line
    seed: 0                 # default for every node whose config has a `seed` field
    root: runs              # optional: --root and $SYNTH_RUNS beat it; else ./runs
    stages:
      teacher: {env_id: MiniGrid-KeyCorridorS3R1-v0, total_timesteps: 50000}
      rollouts: {}                       # stage `rollouts`, input `teacher` from node teacher
      regimes_raw:                       # a second node of the same stage
        stage: regimes
        inputs: {saliency: saliency}
        feature: raw

``stage`` (default: the node's name) and ``inputs`` (default: each slot from the node of
the same name) are reserved; every other key is a config field of the stage. ``matrix`` (and
its ``name`` template) expands a node into a grid of nodes: see :mod:`synth.pipeline.matrix`. An optional
top-level ``report: {labels: {row: "Row label"}, tables: {"Title": [row, ...]}, notes: [...]}``
names and groups the rows of ``synth report`` and adds paragraphs under its header, without
touching any run's key; a table may also be ``{rows: [...], teacher: NODE, paper: "5.4"}`` to
name its reference teacher and the chapter's table whose numbers stand beside ours where the
runs' env is the chapter's (``synth/report/paper.yaml``).

Two optional top-level keys serve long campaigns: ``receipts: receipts/NAME`` names the folder of
the pipeline's committed receipts (:mod:`synth.pipeline.receipts`; ``--receipts`` beats it), and
``estimates: {node or glob: 45m}`` declares how long nodes take, for ``synth run --until/--budget``
(:mod:`synth.pipeline.timebox`). Neither touches a key.
"""

from __future__ import annotations

import fnmatch
import logging
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from synth import numerics as num
from synth.artifacts import sha256_file
from synth.errors import ArtifactError, ConfigError, StageError, did_you_mean
from synth.pipeline.code import changed_modules, code_hashes, combined_hash
from synth.pipeline.config import build_config, config_to_dict, parse_override, set_nested, unkeyed_settings
from synth.pipeline.matrix import Matrix, expand
from synth.pipeline import timebox
from synth.pipeline.registry import StageContext, StageSpec, get_stage
from synth.pipeline.store import Run, RunWriter, Store, compute_key, runs_root

log = logging.getLogger(__name__)

RESERVED = ("stage", "inputs", "matrix", "name")
TOP_LEVEL = ("stages", "seed", "root", "description", "report", "receipts", "estimates")


@dataclass
class Node:
    """One stage run in a pipeline: its stage, validated config and upstream nodes."""

    name: str
    spec: StageSpec
    config: Any
    inputs: dict[str, str]

    @property
    def config_dict(self) -> dict[str, Any]:
        """The config's keyed fields (what the cache key and the manifest's ``config`` hold)."""
        return config_to_dict(self.config, keyed=True)

    @property
    def settings(self) -> dict[str, Any]:
        """The config's unkeyed fields: how the node runs, not what it computes (the manifest's ``settings``)."""
        return unkeyed_settings(self.config)


@dataclass
class Pipeline:
    """A loaded pipeline: nodes in dependency order and the store they write to."""

    name: str
    path: Path | None
    nodes: dict[str, Node]
    store: Store
    description: str = ""
    report: dict = field(default_factory=dict)
    overrides: tuple[str, ...] = ()
    axes: dict[str, dict[str, Any]] = field(default_factory=dict)
    matrices: dict[str, Matrix] = field(default_factory=dict)
    numerics: num.NumericsProfile = field(default_factory=num.get_profile)
    estimates: dict[str, Any] = field(default_factory=dict)
    _keys: dict[str, str] = field(default_factory=dict)

    def key(self, node: str) -> str:
        """Cache key of a node: its stage, version, config, upstream keys and code."""
        if node not in self._keys:
            n = self.nodes[node]
            upstream = {slot: self.key(src) for slot, src in sorted(n.inputs.items())}
            self._keys[node] = compute_key(n.spec.name, n.spec.version, n.config_dict, upstream,
                                           self._file_hashes(n), combined_hash(self.code(node)),
                                           self.numerics.key_payload())
        return self._keys[node]

    def code(self, node: str) -> dict[str, str]:
        """``{module path: normalised-source hash}`` of the code a node's run depends on."""
        n = self.nodes[node]
        return code_hashes(n.spec.code_modules(n.config))

    def _file_hashes(self, n: Node) -> dict[str, str]:
        """sha256 of the external files a node's config names (see ``stage(files=...)``)."""
        if n.spec.files is None:
            return {}
        hashes = {}
        for field_name, path in sorted(n.spec.files(n.config).items()):
            if not Path(path).is_file():
                raise ConfigError(f"{n.name}.{field_name}: no such file: {path}")
            hashes[field_name] = sha256_file(path)
        return hashes

    def targets(self, names: list[str]) -> list[str]:
        """Command-line targets as node names: ``all``, or what :func:`match_nodes` selects (a node, a
        matrix entry's YAML name for all its nodes, e.g. ``route_fresh``, a glob ``'eval_*_s1'``); an
        unknown name or a glob matching nothing is an error."""
        out: list[str] = []
        for name in names:
            found = ["all"] if name == "all" else match_nodes(name, self.nodes, self.matrices)
            if found is None:
                self.node(name)  # raises, with the closest names
            if not found:
                raise StageError(f"pipeline {self.name}: the pattern `{name}` matches no stage")
            out += [n for n in found if n not in out]
        return out

    def node(self, name: str) -> Node:
        if name not in self.nodes:
            raise StageError(
                f"pipeline {self.name} has no stage `{name}`.{did_you_mean(name, self.nodes)} "
                f"Stages: {', '.join(self.nodes)}"
            )
        return self.nodes[name]

    def upstream(self, targets: list[str]) -> list[str]:
        """The targets and everything they depend on, in dependency order."""
        needed: set[str] = set()

        def visit(name: str) -> None:
            if name in needed:
                return
            needed.add(name)
            for src in self.node(name).inputs.values():
                visit(src)

        for t in targets:
            visit(t)
        return [n for n in self.nodes if n in needed]


def pipeline_search_path() -> list[Path]:
    """Folders searched for ``-p NAME``: ./pipelines, then the pipelines beside the package."""
    here = Path(__file__).resolve().parents[2] / "pipelines"
    return [Path.cwd() / "pipelines", here]


def find_pipeline(name: str) -> Path:
    """Resolve ``-p`` to a YAML file: a path, or a name in the search path."""
    candidate = Path(name)
    if candidate.suffix in (".yaml", ".yml") or candidate.exists():
        if not candidate.is_file():
            raise ConfigError(f"pipeline file {name} does not exist")
        return candidate
    known: list[str] = []
    for folder in pipeline_search_path():
        path = folder / f"{name}.yaml"
        if path.is_file():
            return path
        known += [p.stem for p in folder.glob("*.yaml")]
    known = sorted(set(known))
    raise ConfigError(
        f"unknown pipeline `{name}`.{did_you_mean(name, known)} Pipelines: {', '.join(known) or 'none'}"
    )


def load_pipeline(name: str, overrides: list[str] = (), root: str | None = None,
                  numerics: str | None = None, receipts: str | None = None) -> Pipeline:
    """Load, override and validate a pipeline; every error is one ConfigError line.

    Args:
        name: Pipeline name (searched in :func:`pipeline_search_path`) or a YAML path.
        overrides: ``node.key=value`` strings (``--set``), applied before validation.
        root: Runs root (``--root``); see :func:`synth.pipeline.store.runs_root` for the order.
        numerics: Numerics profile its runs compute under, and are keyed by (default: the process's,
            ``$SYNTH_NUMERICS``, else ``avx2``; see :mod:`synth.numerics`).
        receipts: Folder of exported receipts that serve the runs the runs root lacks (``--receipts``;
            default: the pipeline's ``receipts`` key, where that folder exists).
    """
    path = find_pipeline(name)
    raw = _read_pipeline_file(path)
    report = _check_report(path, raw.get("report") or {})
    stages = raw.get("stages") or {}
    if not isinstance(stages, dict) or not stages:
        raise ConfigError(f"{path}: `stages` must be a non-empty mapping of node name to config")
    for node_name, entry in stages.items():
        if entry is not None and not isinstance(entry, dict):
            raise ConfigError(f"{path}: stage `{node_name}` expects a mapping of config values (or {{}}), "
                              f"got {entry!r}")
    stages = {str(k): dict(v or {}) for k, v in stages.items()}
    stages, axes, matrices = expand(path, stages, _fields_of)
    _apply_overrides(stages, overrides, path.stem, matrices)
    seed = raw.get("seed")
    nodes = {node_name: _build_node(node_name, entry, stages, seed) for node_name, entry in stages.items()}
    estimates = raw.get("estimates") or {}
    if not isinstance(estimates, dict):
        raise ConfigError(f"{path}: `estimates` expects a mapping of node name (or glob) to a duration (45m, 2h)")
    from synth.pipeline.timebox import parse_duration

    for pattern, text in estimates.items():
        parse_duration(text, f"{path}: estimates.{pattern}")
    declared = raw.get("receipts")
    if receipts is None and declared and Path(declared).is_dir():  # none exported yet: a campaign's first run
        receipts = declared
    return Pipeline(name=path.stem, path=path, nodes=_topo_order(nodes),
                    store=Store(runs_root(root, raw.get("root")), receipts=receipts),
                    description=str(raw.get("description", "")), report=report,
                    overrides=tuple(overrides), axes=axes, matrices=matrices, numerics=num.get_profile(numerics),
                    estimates={str(k): v for k, v in estimates.items()})


def _fields_of(stage_name: str) -> tuple[set[str], tuple[str, ...]]:
    """Config field names and input slots of a stage (what a matrix axis may name)."""
    spec = get_stage(stage_name)
    return set(spec.config.__dataclass_fields__), spec.input_slots


def _read_pipeline_file(path: Path) -> dict:
    try:
        raw = yaml.safe_load(path.read_text(encoding="utf-8")) or {}
    except yaml.YAMLError as exc:
        raise ConfigError(f"cannot parse {path}: {exc}".replace("\n", " ")) from None
    except UnicodeDecodeError as exc:
        raise ConfigError(f"cannot read {path}: not UTF-8 text (byte {exc.start}); a pipeline is a YAML file") from None
    except OSError as exc:
        raise ConfigError(f"cannot read {path}: {exc.strerror or exc}") from None
    if not isinstance(raw, dict):
        raise ConfigError(f"{path}: expected a mapping with a `stages` key")
    unknown = set(raw) - set(TOP_LEVEL)
    if unknown:
        key = sorted(unknown)[0]
        raise ConfigError(f"{path}: unknown top-level key `{key}`.{did_you_mean(key, TOP_LEVEL)}")
    return raw


def _check_report(path: Path, report: Any) -> dict:
    """The ``report`` block: row labels, tables of rows, and notes (paragraphs printed under the header)."""
    if (not isinstance(report, dict) or set(report) - {"labels", "tables", "notes", "replication"}
            or not isinstance(report.get("labels", {}), dict) or not isinstance(report.get("tables", {}), dict)
            or not isinstance(report.get("notes", []), list)):
        raise ConfigError(f"{path}: `report` expects `labels: {{row: label}}`, `tables: {{title: [row, ...]}}` "
                          "(rows are evaluate stages, without a _s<seed> suffix), `notes: [paragraph, ...]` and `replication: "
                          "{claims: [...], selections: {...}}` (synth/report/replication.py)")
    for title, spec in (report.get("tables") or {}).items():
        as_dict = isinstance(spec, dict) and set(spec) <= {"rows", "teacher", "paper"} and isinstance(spec.get("rows"), list)
        if not (as_dict or isinstance(spec, list)):
            raise ConfigError(f"{path}: report table {title!r} expects a list of rows or "
                              "{rows: [...], teacher: NODE, paper: TABLE}")
    return report


def _build_node(node_name: str, entry: dict, stages: dict[str, dict], seed: Any) -> Node:
    """One node: its stage, its input wiring (checked against the stage's slots) and validated config."""
    entry = dict(entry)
    spec = get_stage(str(entry.pop("stage", node_name)))
    wiring = entry.pop("inputs", {}) or {}
    if not isinstance(wiring, dict):
        raise ConfigError(f"{node_name}.inputs: expected a mapping of slot to stage, got {wiring!r}")
    for slot in wiring:
        if slot not in spec.input_slots:
            raise ConfigError(f"{node_name}.inputs: stage {spec.name} has no input `{slot}`."
                              f"{did_you_mean(slot, spec.input_slots)} Inputs: {', '.join(spec.input_slots) or 'none'}")
    inputs: dict[str, str] = {}
    for slot_decl in spec.inputs:
        slot = slot_decl.rstrip("?")
        src = wiring.get(slot, slot if slot in stages and slot != node_name else None)
        if src is None:
            if slot_decl.endswith("?"):
                continue
            raise ConfigError(f"{node_name}: stage {spec.name} needs input `{slot}`; add a stage named "
                              f"{slot} or `inputs: {{{slot}: NODE}}`")
        if src not in stages:
            raise ConfigError(f"{node_name}.inputs.{slot}: no stage `{src}` in the pipeline."
                              f"{did_you_mean(src, stages)}")
        inputs[slot] = src
    if seed is not None and "seed" in {f for f in spec.config.__dataclass_fields__} and "seed" not in entry:
        entry["seed"] = seed
    return Node(node_name, spec, build_config(spec.config, entry, node_name), inputs)


def match_nodes(name: str, nodes, matrices: dict[str, Matrix] | None = None) -> list[str] | None:
    """The node names ``name`` selects among ``nodes``: itself, a matrix entry's nodes (its YAML name),
    or a glob's matches (``[]`` when it matches none); None when it is none of these."""
    if name in nodes:
        return [name]
    if matrices and name in matrices:
        return list(matrices[name].nodes.values())
    if any(c in name for c in "*?["):
        return fnmatch.filter(nodes, name)
    return None


def _apply_overrides(stages: dict[str, dict], overrides: list[str], pipeline: str,
                     matrices: dict[str, Matrix] | None = None) -> None:
    """Apply ``--set node.key=value`` (``node.a.0.b=value`` for a nested path) to the raw stages;
    ``node`` may be a glob over node names, or a matrix node (then every node of its grid)."""
    for text in overrides:
        node, key, value = parse_override(text)
        if key.split(".")[0] in RESERVED:
            raise ConfigError(f"--set {node}.{key}: `{key}` is part of the pipeline's structure, not a config value")
        matched = match_nodes(node, stages, matrices)  # a glob too: --set 'finetune*.total_timesteps=1e5'
        if matched is None:
            raise ConfigError(f"--set {node}.{key}: pipeline {pipeline} has no stage `{node}`."
                              f"{did_you_mean(node, stages)} Stages: {', '.join(stages)}")
        if not matched:
            raise ConfigError(f"--set {node}.{key}: the pattern matches no stage of pipeline {pipeline}. "
                              f"Stages: {', '.join(stages)}")
        if node not in stages and matrices and node in matrices:
            if key.split(".")[0] in matrices[node].axes:
                raise ConfigError(f"--set {node}.{key}: `{key}` is an axis of matrix {node}; set one node "
                                  f"({matched[0]}.{key}=...) or edit the matrix")
        elif node not in stages:
            log.info("--set %s.%s applies to %s", node, key, ", ".join(matched))
        for name in matched:
            if "." in key:  # a path into a list or mapping; missing fields start from their default
                config = get_stage(str(stages[name].get("stage", name))).config
                set_nested(stages[name], key, value, config, where=name)
            else:
                stages[name][key] = value


def _topo_order(nodes: dict[str, Node]) -> dict[str, Node]:
    order: dict[str, Node] = {}
    visiting: set[str] = set()

    def visit(name: str) -> None:
        if name in order:
            return
        if name in visiting:
            raise ConfigError(f"pipeline has a cycle through stage `{name}`")
        visiting.add(name)
        for src in nodes[name].inputs.values():
            visit(src)
        visiting.discard(name)
        order[name] = nodes[name]

    for name in nodes:
        visit(name)
    return order


def _diff(old: Any, new: Any, prefix: str) -> list[str]:
    if isinstance(old, dict) and isinstance(new, dict):
        out = []
        for k in sorted(set(old) | set(new)):
            out += _diff(old.get(k), new.get(k), f"{prefix}.{k}")
        return out
    return [] if old == new else [prefix]


def why_rerun(pipeline: Pipeline, node: str) -> str:
    """DVC-style reason a node has no cached run: what changed since its last run."""
    n = pipeline.nodes[node]
    previous = pipeline.store.node_runs(n.spec.name, pipeline.name, node)
    if not previous:
        return "no previous run"
    last = previous[-1].manifest
    reasons = []
    if last.get("version") != n.spec.version:
        reasons.append(f"code version changed: {last.get('version')} -> {n.spec.version}")
    if "code" not in last:
        reasons.append("code changed: the previous run predates code-aware keys")
    else:
        changed = changed_modules(last["code"], pipeline.code(node))
        if changed:
            reasons.append("code changed: " + ", ".join(changed))
    changed = _diff(last.get("config", {}), n.config_dict, node)
    if changed:
        reasons.append("config changed: " + ", ".join(changed))
    old_inputs = {k: v.get("key") for k, v in last.get("inputs", {}).items()}
    for slot, src in n.inputs.items():
        if old_inputs.get(slot) != pipeline.key(src):
            reasons.append(f"input changed: {slot}")
    return "; ".join(reasons) or "previous run has another key"


def cached_run(pipeline: Pipeline, node: str, verify: bool = True) -> Run | None:
    """The finished, intact run of a node, None if absent; ArtifactError if corrupted."""
    n = pipeline.nodes[node]
    key = pipeline.key(node)
    try:
        run = pipeline.store.get(n.spec.name, key)
    except ArtifactError as exc:  # an unreadable manifest: the run cannot vouch for itself
        raise ArtifactError(f"{node} run {key[:12]}: {exc}; rerun it with `synth run {node} -p {pipeline.name} "
                            "--force`") from None
    if run is not None and verify:
        problems = run.verify()
        if problems:
            raise ArtifactError(
                f"{node} run {key[:12]} at {run.path} is corrupted ({'; '.join(problems)}); "
                f"rerun it with `synth run {node} -p {pipeline.name} --force`"
            )
    return run


def plan_runs(pipeline: Pipeline, needed: list[str], force: list[str] = (), verify: bool = True) -> dict[str, tuple[str, str]]:
    """What each needed node takes: ``{node: ("cached" | "receipt" | "run" | "recompute", why)}``.

    A receipt (a run exported with its small outputs only) stands for its run unless a node that has
    to run reads it and it lacks files: then it is recomputed first (same key) into the runs root,
    and so on up the chain (``needed`` is in dependency order).
    """
    plan: dict[str, tuple[str, str]] = {}
    for name in needed:
        if name in force:
            plan[name] = ("run", "forced")
            continue
        run = cached_run(pipeline, name, verify=verify)
        if run is None:
            plan[name] = ("run", why_rerun(pipeline, name))
        elif run.receipt is not None:
            plan[name] = ("receipt", f"receipt in {pipeline.store.receipts}, skipping")
        else:
            plan[name] = ("cached", "didn't change, skipping")
    for name in reversed(needed):  # dependants first: a recomputed node's own inputs are visited after it
        if plan[name][0] not in ("run", "recompute"):
            continue
        for src in pipeline.nodes[name].inputs.values():
            if plan.get(src, ("",))[0] != "receipt":
                continue
            receipt = cached_run(pipeline, src, verify=False)
            if receipt.omitted:
                plan[src] = ("recompute", f"its receipt lacks {', '.join(receipt.omitted[:3])}"
                             f"{' ...' if len(receipt.omitted) > 3 else ''}, which {name} reads")
    return plan


def dry_run(pipeline: Pipeline, targets: list[str] | None = None, force: list[str] = ()) -> list[tuple[str, str, str]]:
    """What ``run_pipeline`` would do, without running: ``(node, "run" | "cached", why)`` in order
    (a recomputed receipt is a ``run``, a receipt that stands for its run ``cached``)."""
    if not targets or targets == ["all"]:
        targets = list(pipeline.nodes)
    plan = plan_runs(pipeline, pipeline.upstream(targets), force, verify=False)
    return [(name, "run" if action in ("run", "recompute") else "cached", why) for name, (action, why) in plan.items()]


def run_pipeline(pipeline: Pipeline, targets: list[str] | None = None, *, force: list[str] = (),
                 quiet: bool = False) -> dict[str, Run]:
    """Run the targets (default: every node) and whatever they need that is not cached.

    Args:
        pipeline: A loaded pipeline.
        targets: Node names; ``None`` or ``["all"]`` runs every node.
        force: Nodes to rerun even when cached (a corrupted run is replaced this way).
        quiet: Turn progress bars off.

    Returns:
        The finished run of every node that was needed, by node name.
    """
    if not targets or targets == ["all"]:
        targets = list(pipeline.nodes)
    done: dict[str, Run] = {}
    plan = plan_runs(pipeline, pipeline.upstream(targets), force)
    for name, (action, why) in plan.items():
        n = pipeline.nodes[name]
        key = pipeline.key(name)
        run = None if action in ("run", "recompute") else cached_run(pipeline, name)
        if run is None and name not in force and pipeline.store.is_running(n.spec.name, key):
            log.info("%s: another process is running %s; waiting for it", name, key[:12])
            while pipeline.store.is_running(n.spec.name, key):
                time.sleep(2.0)
            run = cached_run(pipeline, name)
        if run is not None:
            log.info("%s: %s (%s %s)", name, "didn't change, skipping" if run.receipt is None else "receipt, skipping",
                     "cached" if run.receipt is None else "receipt", key[:12])
            done[name] = run
            continue
        reason = why if action == "recompute" else "forced" if name in force else why_rerun(pipeline, name)
        done[name] = _execute(pipeline, n, key, {s: done[src] for s, src in n.inputs.items()},
                              reason, quiet)
    return done


def _execute(pipeline: Pipeline, n: Node, key: str, inputs: dict[str, Run], reason: str,
             quiet: bool) -> Run:
    from synth.pipeline.store import check_against_receipt, file_table

    store = pipeline.store
    receipt = store.receipt_of(n.spec.name, key)  # what the recomputed run must equal
    with RunWriter(store, n.spec.name, key, resumable=n.spec.resumable) as writer:
        verb = "resuming" if writer.resumed else "running"
        log.info("%s: %s %s (%s)", n.name, verb, key[:12], reason)
        ctx = StageContext(config=n.config, inputs=inputs, out=writer.work, node=n.name,
                           key=key, quiet=quiet, resumed=writer.resumed)
        seen = num.check(pipeline.numerics)
        t0 = time.time()
        with timebox.stage_body():  # a time box's deadline stops a resumable stage here, not mid-commit
            metrics = n.spec.fn(ctx) or {}
        if not isinstance(metrics, dict):
            raise TypeError(f"stage {n.spec.name} returned {type(metrics).__name__}, expected a dict of metrics")
        manifest = {
            "stage": n.spec.name,
            "node": n.name,
            "pipeline": pipeline.name,
            "key": key,
            "version": n.spec.version,
            "code": pipeline.code(n.name),
            "config": n.config_dict,
            **({"settings": n.settings} if n.settings else {}),
            "seed": ctx.seed,
            "inputs": {s: {"node": pipeline.nodes[n.name].inputs[s], "stage": r.stage, "key": r.key}
                       for s, r in sorted(inputs.items())},
            "metrics": metrics,
            "headline": n.spec.headline,
            "reason": reason,
            "numerics": num.manifest_record(pipeline.numerics, seen),
            **({"inexact_resume": ctx.inexact} if ctx.inexact else {}),
        }
        if receipt is not None:  # one key, one result: a recomputed run must make its receipt's files
            manifest["receipt_check"] = check_against_receipt(receipt, file_table(writer.work))
            if not manifest["receipt_check"]["equal"]:
                log.error("%s: RECOMPUTED RUN DIFFERS FROM ITS RECEIPT: key %s, %d of %d files differ (%s); the "
                          "receipt in %s says otherwise: same key, another result (another machine's numerics? "
                          "`synth inspect %s`)", n.name, key[:12], len(manifest["receipt_check"]["differing"]),
                          manifest["receipt_check"]["checked"], ", ".join(manifest["receipt_check"]["differing"][:5]),
                          receipt.path, key[:12])
            else:
                log.info("%s: recomputed %s equals its receipt (%d files' sha256)", n.name, key[:12],
                         manifest["receipt_check"]["checked"])
        run = writer.commit(manifest, exact_resume=not ctx.inexact)
        log.info("%s: done in %.1fs -> %s", n.name, time.time() - t0, run.path)
        return run


@dataclass(frozen=True)
class StatusRow:
    """One line of ``synth status``."""

    node: str
    stage: str
    state: str
    key: str
    age_s: float | None
    headline: str
    detail: str


def pipeline_status(pipeline: Pipeline, verify: bool = True) -> list[StatusRow]:
    """State of every node: cached, missing, stale, running, interrupted or corrupted."""
    rows = []
    for name, n in pipeline.nodes.items():
        key = pipeline.key(name)
        age = None
        headline = ""
        detail = ""
        try:
            run = pipeline.store.get(n.spec.name, key)
        except ArtifactError as exc:  # one unreadable manifest is that node's state, not the whole table's
            rows.append(StatusRow(name, n.spec.name, "corrupted", key[:12], None, "",
                                  f"{exc}; rerun it with `synth run {name} -p {pipeline.name} --force`"))
            continue
        if run is not None:
            problems = run.verify() if verify else []
            state = "corrupted" if problems else "cached" if run.receipt is None else "receipt"
            detail = "; ".join(problems)
            if state == "receipt":
                detail = (f"receipt only ({len(run.omitted)} file(s) not exported: recomputed when a run reads them)"
                          if run.omitted else "receipt (every file exported)")
            elif state == "cached" and run.manifest.get("receipt_check", {}).get("equal") is False:
                detail = ("recomputed from a receipt, DIFFERS from it: "
                          + ", ".join(run.manifest["receipt_check"]["differing"][:5]))
            finished = run.manifest.get("finished")
            if finished:
                age = time.time() - time.mktime(time.strptime(finished[:19], "%Y-%m-%dT%H:%M:%S"))
            if n.spec.headline and n.spec.headline in run.metrics:
                value = run.metrics[n.spec.headline]
                headline = f"{n.spec.headline}={value:.4g}" if isinstance(value, float) else f"{n.spec.headline}={value}"
        elif pipeline.store.is_running(n.spec.name, key):
            state = "running"
        elif pipeline.store.has_partial(n.spec.name, key):
            state = "interrupted"
            detail = "resumes on next run" if n.spec.resumable else "restarts on next run"
        elif pipeline.store.run_dir(n.spec.name, key).is_dir():
            state = "corrupted"
            detail = (f"its folder {pipeline.store.run_dir(n.spec.name, key)} has no manifest; the next run replaces it, "
                      "`synth clean` removes it")
        else:
            reason = why_rerun(pipeline, name)
            state = "missing" if reason == "no previous run" else "stale"
            detail = "" if state == "missing" else reason
        rows.append(StatusRow(name, n.spec.name, state, key[:12], age, headline, detail))
    return rows
