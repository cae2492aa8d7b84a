"""Build reports/teacher/REPORT.md and its figures from real runs in a runs root.

Reads every finished teacher and masking run (and the curve so far of teacher runs still
training, from their ``.ckpt/state.json``), writes ``learning_curves.png`` (the curriculum
recipe against SB3's default settings on KeyCorridorS3R3, wall-clock and env steps),
``REPORT.md`` with the 200-episode teacher references and the masking tables next to the
paper's figures. Usage::

    python reports/teacher/make_report.py --root /work/runs
"""

from __future__ import annotations

import argparse
from pathlib import Path

import pandas as pd

from synth.artifacts import load_json

HERE = Path(__file__).resolve().parent
PAPER_MASKING = {  # Section 5.6, "Results", masking paragraph
    "MiniGrid-FourRooms-v0": "unmasked mid-fifties, top 4%, random ~39%",
    "MiniGrid-MemoryS13-v0": "top 0%, random ~53%",
    "MiniGrid-KeyCorridorS3R3-v0": "both masks highly destructive",
    "MiniGrid-UnlockPickup-v0": "both masks highly destructive",
}


def label(config: dict) -> str:
    phases = " -> ".join(f"{p['env_id'].removeprefix('MiniGrid-').removesuffix('-v0')} {p['steps'] / 1e6:g}M"
                         for p in config["curriculum"])
    return (f"{phases}; ent {config['ent_coef']}, {config['n_epochs']} epochs, batch {config['batch_size']}, "
            f"{config['n_envs']} envs x {config['n_steps']}, {config['architecture']}, seed {config['seed']}")


PIPELINES = ("keycorridor", "fourrooms", "unlockpickup", "memory")


def node_configs(root: Path) -> dict[str, tuple[str, dict]]:
    """Key -> (pipeline.node, config) of every teacher node of the paper pipelines, so a run still
    training (whose work folder holds no manifest yet) is named and described by its config."""
    from synth.pipeline.config import config_to_dict
    from synth.pipeline.runner import load_pipeline

    found = {}
    for name in PIPELINES:
        pipe = load_pipeline(name, root=str(root))
        for node, n in pipe.nodes.items():
            if n.spec.name == "teacher":
                found[pipe.key(node)[:12]] = (f"{name}.{node}", config_to_dict(n.config))
    return found


def teacher_rows(root: Path) -> list[dict]:
    named = node_configs(root)
    rows = []
    for manifest_path in sorted((root / "teacher").glob("*/manifest.json")):
        m = load_json(manifest_path)
        curve = pd.read_csv(manifest_path.parent / "curve.csv") if (manifest_path.parent / "curve.csv").is_file() else None
        rows.append({"key": m["key"][:12], "config": m["config"], "metrics": m["metrics"], "curve": curve,
                     "state": "finished", "path": manifest_path.parent})
    for state_path in sorted((root / "teacher").glob(".work-*/.ckpt/state.json")):
        state = load_json(state_path)
        key = state_path.parts[-3].removeprefix(".work-")[:12]
        rows.append({"key": key, "config": named.get(key, (None, None))[1], "metrics": {},
                     "curve": pd.DataFrame(state["curve"]), "state": "training", "path": state_path})
    for row in rows:
        row["node"] = named.get(row["key"], ("-", None))[0]
        # a training run has no metrics yet: its env is its config's, else its current curriculum phase
        row["env"] = (row["metrics"].get("env_id") or (row["config"] or {}).get("env_id")
                      or row["curve"]["phase_env"].iloc[-1])
    return rows


THRESHOLDS = (0.25, 0.5, 0.9)


def threshold_table(teachers: list[dict]) -> list[str]:
    """Env steps and training wall clock at which each run's validation success first reached a threshold."""
    lines = ["### Time to a validation success", "",
             "First validation at or above each level (env steps / training minutes on this machine); "
             "`-` where the run never got there.", "",
             "| env | node | run | state | steps trained | " + " | ".join(f">= {t:.0%}" for t in THRESHOLDS) + " | key |",
             "|---|---|---|---|---|" + "---|" * len(THRESHOLDS) + "---|"]
    for t in teachers:
        curve = t["curve"]
        if curve is None or curve.empty or "loaded_from" in t["metrics"]:
            continue
        env = t["env"]
        name = label(t["config"]) if t["config"] else "(not a pipeline node; config in the run's .ckpt)"
        cells = []
        for level in THRESHOLDS:
            hit = curve[curve["val_success"] >= level]
            cells.append("-" if hit.empty else
                         f"{int(hit['timesteps'].iloc[0]):,} / {hit['wall_s'].iloc[0] / 60:.1f} min")
        lines.append(f"| {env} | `{t['node']}` | {name} | {t['state']} | {int(curve['timesteps'].iloc[-1]):,} | "
                     + " | ".join(cells) + f" | `{t['key']}` |")
    return lines + [""]


def other_curves(teachers: list[dict]) -> list[str]:
    """One panel per other env: the validation curves of its finished teacher runs."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = [t for t in teachers if t["state"] == "finished" and t["curve"] is not None and not t["curve"].empty
            and "KeyCorridorS3R3" not in t["env"]]
    envs = sorted({t["env"] for t in runs})
    if not envs:
        return []
    fig, axes = plt.subplots(1, len(envs), figsize=(4.2 * len(envs), 3.4), squeeze=False)
    for ax, env in zip(axes[0], envs):
        for t in runs:
            if t["env"] == env:
                ax.plot(t["curve"]["timesteps"], t["curve"]["val_success"], marker=".", label=t["key"])
        ax.set_title(env.removeprefix("MiniGrid-"), fontsize=9)
        ax.set_xlabel("env steps")
        ax.set_ylabel("validation success")
        ax.set_ylim(-0.02, 1.02)
        ax.legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(HERE / "learning_curves_other.png", dpi=110)
    plt.close(fig)
    return ["![learning curves of the other teachers](learning_curves_other.png)", ""]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--root", default="runs")
    parser.add_argument("--note", action="append", default=[], help="a paragraph added under the curves")
    parser.add_argument("--bench", nargs="*", default=[], help="outputs of bench/bench_*.py to quote verbatim")
    args = parser.parse_args()
    root = Path(args.root)
    teachers = teacher_rows(root)
    lines = ["# Teacher report", "",
             f"Generated by `python reports/teacher/make_report.py --root {args.root}` from the runs there.", "",
             "## Teacher references (frozen best checkpoint, 200 episodes)", "",
             "| env | recipe | steps | best at | greedy | sampled | steps/s | key |", "|---|---|---|---|---|---|---|---|"]
    for t in teachers:
        if t["state"] != "finished":
            continue
        m, c = t["metrics"], t["config"]
        recipe = f"loaded {m['loaded_from']}" if "loaded_from" in m else label(c)
        lines.append(f"| {m['env_id']} | {recipe} | {m['total_timesteps']:,} | {m.get('best_timesteps', 0):,} | "
                     f"{m['success_greedy']:.1%} | {m['success_sampled']:.1%} | {m.get('fps', float('nan')):.0f} | "
                     f"`{t['key']}` |")
    lines += ["", "Paper: KeyCorridorS3R3 teacher 21.5% over 200 episodes at 3M steps.", ""]

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8))
    for t in teachers:
        curve = t["curve"]
        if curve is None or curve.empty:
            continue
        env = t["env"]
        if "KeyCorridorS3R3" not in env:
            continue
        name = f"{t['node']} ({t['key']}{', still training' if t['state'] != 'finished' else ''})"
        axes[0].plot(curve["timesteps"], curve["val_success"], marker=".", label=name)
        axes[1].plot(curve["wall_s"] / 60, curve["val_success"], marker=".", label=name)
    axes[0].set_xlabel("env steps")
    axes[1].set_xlabel("training wall clock (min, this shared 2-core machine)")
    for ax in axes:
        ax.set_ylabel("validation success on KeyCorridorS3R3 (sampled)")
        ax.set_ylim(-0.02, 1.02)
    axes[0].legend(fontsize=6, loc="center right")
    fig.tight_layout()
    fig.savefig(HERE / "learning_curves.png", dpi=110)
    plt.close(fig)
    lines += ["![learning curves](learning_curves.png)", "",
              "Validation: 40 episodes on KeyCorridorS3R3 in sampled mode every ~100k steps; the curve of a run "
              "still training is read from its checkpoint state.", ""]
    lines += threshold_table(teachers)
    lines += other_curves(teachers)
    lines += [p + "\n" for p in args.note]

    lines += ["## Masking validation (top-20% salient vs random-20%, same count, mask value 0)", "",
              "| env | teacher | unmasked | top-20% | random-20% | episodes each | paper | key |",
              "|---|---|---|---|---|---|---|---|"]
    for manifest_path in sorted((root / "masking").glob("*/manifest.json")):
        m = load_json(manifest_path)
        x = m["metrics"]
        teacher = load_json(root / "teacher" / m["inputs"]["teacher"]["key"][:16] / "manifest.json")["metrics"]
        who = (f"loaded {Path(teacher['loaded_from']).name}" if "loaded_from" in teacher
               else f"{teacher['total_timesteps'] / 1e6:.2f}M steps")
        lines.append(f"| {x['env_id']} | {who} | {x['success_unmasked']:.1%} | {x['success_top']:.1%} | "
                     f"{x['success_random']:.1%} | {x['episodes_top']} | {PAPER_MASKING.get(x['env_id'], '')} | "
                     f"`{m['key'][:12]}` |")
    if args.bench:
        lines += ["", "## Benchmarks (bench/, this shared 2-core machine; outputs quoted verbatim)", ""]
        for path in args.bench:
            lines += [f"`{Path(path).name}`:", "", "```", Path(path).read_text().strip(), "```", ""]
    (HERE / "REPORT.md").write_text("\n".join(lines) + "\n")
    print((HERE / "REPORT.md").read_text())


if __name__ == "__main__":
    main()
