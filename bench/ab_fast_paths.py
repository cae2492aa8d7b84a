"""A/B of the fine-tuner's fast paths at a full budget: the keycorridor pipeline's graph rows rerun with
``GraphPPO(fast_paths=...)`` (False, the default here: the reference path, torch forwards per unit, plain
minibatches) and ``env_workers`` (0 by default: the envs stepped in-process), against the same nodes run by the
pipeline with the defaults (fast paths, ``env_workers=auto``).

The reference rows are made by the pipeline's own stage code with that one switch flipped (``GraphPPO`` in
``synth.finetune.stage`` replaced by a partial with ``fast_paths=False``), so their manifests do not record the
switch: they go to their own runs root (default ``runs-ab``), never to a root the pipeline's cache reads.
The upstream runs (teacher, rollouts, saliency, regimes, distillation) are hard-linked from ``--from``.

    python bench/ab_fast_paths.py --from /work/runs-s6 --root runs-ab --seeds 0 1 2 [--fast-paths 0] [--env-workers 0] [--out FILE]
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import shutil
from pathlib import Path

import synth.finetune.stage as finetune_stage
from synth.pipeline.runner import load_pipeline, run_pipeline

from _provenance import tee_output  # bench/_provenance.py, beside this script

UPSTREAM = ("teacher_weak", "rollouts_weak", "saliency_weak", "regimes_weak", "distill_weak")
OVERRIDES = ["teacher_weak.load=zoo/keycorridor-s3r3-weak-seed0/teacher.zip"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--from", dest="source", required=True, help="runs root holding the pipeline's runs")
    parser.add_argument("--root", default="runs-ab", help="runs root of the reference-path rows")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--fast-paths", type=int, choices=(0, 1), default=0, help="GraphPPO's fast_paths in the B rows")
    parser.add_argument("--env-workers", type=int, choices=(0, 1), default=0, help="env_workers of the B rows")
    parser.add_argument("--out", help="also write the output to this file, with its provenance beside it")
    args = parser.parse_args()
    with tee_output(args.out):
        fast = load_pipeline("keycorridor", OVERRIDES, root=args.source)
        sets = OVERRIDES + [f"finetune_weak_s{s}.env_workers={args.env_workers}" for s in args.seeds]
        ref = load_pipeline("keycorridor", sets, root=args.root)
        for node in UPSTREAM:  # the same runs, linked into the reference root
            run = fast.store.get(fast.nodes[node].spec.name, fast.key(node))
            if run is None:
                raise SystemExit(f"{node}: no finished run in {args.source}; run the keycorridor pipeline first")
            dest = Path(args.root) / run.path.parent.name / run.path.name
            if not dest.exists():
                shutil.copytree(run.path, dest, copy_function=os.link)
        finetune_stage.GraphPPO = functools.partial(finetune_stage.GraphPPO, fast_paths=bool(args.fast_paths))
        targets = [f"evaluate_weak_s{s}" for s in args.seeds]
        ref_runs = run_pipeline(ref, targets, quiet=True)
        rows = []
        for s in args.seeds:
            node = f"evaluate_weak_s{s}"
            a = fast.store.get("evaluate", fast.key(node))
            b = ref_runs[node]
            rows.append({"seed": s, "default (fast paths, env_workers auto)": a.metrics["success_rate"] if a else None,
                         "default_key": fast.key(node)[:12],
                         f"B: fast_paths={bool(args.fast_paths)}, env_workers={args.env_workers}": b.metrics["success_rate"],
                         "B_key_in_ab_root": b.key[:12],
                         "finetune_s": ref_runs[f"finetune_weak_s{s}"].manifest.get("duration_s")})
        print("KeyCorridorS3R3, teacher of the paper's strength, saliency graph fine-tuned 1M steps, 200 sampled episodes")
        print(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
