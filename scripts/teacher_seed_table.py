#!/usr/bin/env python
"""A table of teacher runs (one row per run) read from their manifests, for a seed/profile study.

Each ROOT is a runs root holding teacher runs (``synth --numerics P run teacher -p quick --root ROOT
--set teacher.seed=S``); every finished teacher run under them is one row: its numerics profile and
CPU, seed, where it stopped, the first validation at each level, the frozen checkpoint's greedy and
sampled success over the evaluation episodes, and its key. Usage::

    python scripts/teacher_seed_table.py --out reports/quick-teacher-seeds/TABLE.md ROOT [ROOT ...]
"""

from __future__ import annotations

import argparse
import csv
import json
import subprocess
import sys
from datetime import datetime, timezone
from pathlib import Path

LEVELS = (0.25, 0.5, 0.95)


def rows(roots: list[Path]) -> list[dict]:
    found = []
    for root in roots:
        for manifest in sorted(root.glob("teacher/*/manifest.json")):
            m = json.loads(manifest.read_text())
            with open(manifest.parent / "curve.csv") as handle:
                curve = [r for r in csv.DictReader(handle) if r["val_success"] != ""]
            first = {level: next((int(r["timesteps"]) for r in curve if float(r["val_success"]) >= level), None)
                     for level in LEVELS}
            numerics = m.get("numerics", {})
            found.append({"profile": numerics.get("profile", "?"), "cpu": numerics.get("cpu_model", "?"),
                          "seed": m["config"]["seed"], "steps": m["metrics"]["total_timesteps"],
                          "first": first, "greedy": m["metrics"]["success_greedy"],
                          "sampled": m["metrics"]["success_sampled"], "key": m["key"][:12],
                          "recipe": " -> ".join(f"{p['env_id'].removeprefix('MiniGrid-').removesuffix('-v0')} "
                                                f"{p['steps'] // 1000}k" for p in m["config"]["curriculum"]),
                          "stop": m["config"].get("stop_at_success"), "every": m["config"]["validate_every"],
                          "ent": m["config"]["ent_coef"],
                          "episodes": m["config"]["eval_episodes"]})
    return sorted(found, key=lambda r: (r["recipe"], r["ent"], r["profile"], r["seed"]))


def _stop(r: dict) -> str:
    return (f", ent {r['ent']:g}" + ("" if r["stop"] is None else f", stop at {r['stop']:.0%}")
            + f", validation every {r['every'] // 1000}k")


def table(found: list[dict]) -> list[str]:
    lines = ["| recipe | profile | seed | steps trained | " + " | ".join(f">= {int(l * 100)}% at" for l in LEVELS)
             + " | greedy (%) | sampled (%) | episodes | CPU | key |",
             "|---|---|---|---|" + "---|" * len(LEVELS) + "---|---|---|---|---|"]
    for r in found:
        firsts = " | ".join("-" if r["first"][l] is None else f"{r['first'][l]:,}" for l in LEVELS)
        lines.append(f"| {r['recipe']}{_stop(r)} "
                     f"| {r['profile']} | {r['seed']} | {r['steps']:,} | {firsts} | {100 * r['greedy']:.1f} | "
                     f"{100 * r['sampled']:.1f} | {r['episodes']} | {r['cpu']} | `{r['key']}` |")
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("roots", nargs="+", type=Path)
    ap.add_argument("--out", type=Path)
    args = ap.parse_args()
    commit = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True).stdout.strip()
    head = [f"Made by `python scripts/teacher_seed_table.py` on commit `{commit}`, "
            f"{datetime.now(timezone.utc):%Y-%m-%d %H:%M} UTC, from the manifests (each names the code it ran) of the teacher runs under "
            + ", ".join(f"`{r}`" for r in args.roots) + ". Validation: 20 episodes on KeyCorridorS3R1 "
            "(sampled) at the first update past each `validate_every` steps; `>= x% at`: the first validation at "
            "that level; greedy/sampled: the frozen checkpoint (the stopping validation's, else the best) over "
            "the evaluation episodes.", ""]
    text = "\n".join(head + table(rows(args.roots))) + "\n"
    sys.stdout.write(text)
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text)


if __name__ == "__main__":
    main()
