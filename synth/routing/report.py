"""The report section of the routing stages: Tables 5.8-5.11 analogues (Section 5.7).

Read-only: it reads finished `route` / `route_evaluate` / `route_distill` runs (a room's ``report``
module never enters a run's key, so the tables can change without rerunning anything).
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from synth.pipeline.store import Run
from synth.report.context import ReportContext

DEFAULT_K = 6


#: The chapter's numbers the section quotes beside ours (Section 5.7, Tables 5.9 and 5.10).
PAPER = {
    "fp": {"soft": "6.00 / 1.00 / 7.00", "topk": "2.00 / 1.00 / 3.00", "hard": "1.00 / 0.10 / 1.10"},
    "behaviour": "hard routing, mean over its six envs: usage entropy 0.85, switch rate 0.095, mean call 10.6 steps, "
                 "forced returns 5.6% (2.8-9.1%); soft MoE usage entropy 1.21",
    "relative": "hard 94.3% and top-2 96.8% of soft MoE's performance (Table 5.8 mean)",
}
METHODS = {"soft": "Soft MoE", "topk": "Soft top-k", "hard": "Hard routing"}


def _rows(runs: dict[str, Run]) -> dict[str, list[Run]]:
    from synth.finetune.report import SEED_SUFFIX

    rows: dict[str, list[Run]] = {}
    for name, run in runs.items():
        if run.stage == "route_evaluate":
            match = SEED_SUFFIX.match(name)
            rows.setdefault(match["row"] if match else name, []).append(run)
    return rows


def _ms(values, digits: int = 2) -> str:
    values = [v for v in values if v is not None]
    if not values:
        return "—"
    values = [v + 0.0 for v in values]  # no "-0.00"
    return f"{values[0]:.{digits}f}" if len(values) == 1 else f"{np.mean(values) + 0.0:.{digits}f} ± {np.std(values):.{digits}f}"


def _setting(m: dict) -> str:
    bits = [f"K={m['k']}"] + ([f"H={m['horizon']}"] if m["method"] == "hard" else [])
    bits += [f"k={m['top_k']}"] if m["method"] == "topk" else []
    if m["method"] == "hard" and m.get("usage_coef") is not None:
        bits += [f"λ_ac={m['usage_coef']}"] + ([f"switch {m['switch_penalty']}"] if m.get("switch_penalty") else [])
    extra = (", distilled pool" if m.get("pool") else "") + (", router distilled from soft MoE" if m.get("distilled_from")
                                                           else "")
    return ", ".join(bits) + extra


def routing_section(ctx: ReportContext) -> list[str]:
    """Tables 5.8-5.11 analogues from the pipeline's `route_evaluate` runs (seeds aggregated by ``_s<seed>``)."""
    runs, dest = ctx.runs, ctx.dest
    rows = _rows(runs)
    if not rows:
        return []
    first = lambda row: rows[row][0].metrics  # noqa: E731
    md = ["## Hard routing vs soft MoE vs soft top-k (Tables 5.8-5.10 analogues)", "",
          "Each row: one configuration, mean ± std over its seeds (`_s<seed>` nodes). Success and return over each "
          "run's evaluation episodes; forward passes (FP) per env step are counted module calls (rows through each "
          "expert's and the router's encoder), in evaluation and, in brackets, in training collection.", "",
          "| row | env | method | setting | train steps | success (%) | return | expert FP/step | router FP/step "
          "| total FP/step | params | usage entropy | switch rate | mean call (steps) | forced returns (%) | seeds "
          "| keys |", "|" + "---|" * 17]
    for row in sorted(rows, key=lambda r: (first(r)["env_id"], r)):
        ms = [r.metrics for r in rows[row]]
        m = ms[0]
        train_fp = f" [{_ms([x.get('train_expert_fp_per_step') for x in ms])}]"
        train_rfp = f" [{_ms([x.get('train_router_fp_per_step') for x in ms], 3)}]"
        md.append(f"| {row} | {m['env_id']} | {METHODS[m['method']]} | {_setting(m)} | {m.get('trained_steps') or 0} | "
                  f"{_ms([x['success_pct'] for x in ms], 1)} | {_ms([x['return_mean'] for x in ms], 3)} | "
                  f"{_ms([x['expert_fp_per_step'] for x in ms])}{train_fp} | "
                  f"{_ms([x['router_fp_per_step'] for x in ms], 3)}{train_rfp} | "
                  f"{_ms([x['total_fp_per_step'] for x in ms])} | {m['params']:,} | "
                  f"{_ms([x['usage_entropy'] for x in ms])} | {_ms([x['switch_rate'] for x in ms], 3)} | "
                  f"{_ms([x['call_duration_mean'] for x in ms], 1)} | {_ms([x['forced_return_pct'] for x in ms], 1)} | "
                  f"{len(ms)} | {', '.join(f'`{r.key[:12]}`' for r in rows[row])} |")
    episodes, mode = first(next(iter(rows)))["episodes"], first(next(iter(rows)))["mode"]
    md += ["", f"{episodes} evaluation episodes per seed, {mode} actions. Paper (Table 5.9), expert / router / total "
           f"FP per step: soft MoE {PAPER['fp']['soft']}, top-2 {PAPER['fp']['topk']}, hard {PAPER['fp']['hard']}. "
           f"Paper (Table 5.10): {PAPER['behaviour']}. Paper (Table 5.8): {PAPER['relative']}.", ""]
    md += _notes(rows) + _relative(rows) + _ablations(rows) + _soft_to_hard(rows) + _curves(runs, dest, ctx.files)
    return md


def _ablations(rows: dict[str, list[Run]]) -> list[str]:
    """Table 5.11's layout: hard-routing rows of one env that differ from the default in H, K, λ_ac or switching."""
    hard = {row: runs for row, runs in rows.items() if runs[0].metrics["method"] == "hard"
            and not runs[0].metrics.get("distilled_from") and not runs[0].metrics.get("pool")}
    envs = {}
    for row, runs in hard.items():
        envs.setdefault(runs[0].metrics["env_id"], []).append(row)
    md = []
    for env, names in sorted(envs.items()):
        if len(names) < 2:
            continue
        md += [f"### Ablations on {env} (Table 5.11 layout, hard routing)", "",
               "| row | setting | mean return | std over seeds | success (%) | usage entropy | switch rate | seeds |",
               "|---|---|---|---|---|---|---|---|"]
        for row in sorted(names, key=lambda r: (hard[r][0].metrics["k"], hard[r][0].metrics["horizon"], r)):
            ms = [r.metrics for r in hard[row]]
            std = f"{np.std([x['return_mean'] for x in ms]):.3f}" if len(ms) > 1 else "—"
            md.append(f"| {row} | {_setting(ms[0])} | {np.mean([x['return_mean'] for x in ms]):.3f} | {std} | "
                      f"{_ms([x['success_pct'] for x in ms], 1)} | {_ms([x['usage_entropy'] for x in ms])} | "
                      f"{_ms([x['switch_rate'] for x in ms], 3)} | {len(ms)} |")
        md += ["", "Paper (Table 5.11, ViZDoom, return / std / usage entropy): H=5 65.3 / 14.8 / 1.02, H=10 68.1 / 9.3 / "
               "0.94, H=20 63.7 / 8.1 / 0.89; K=3 74.2 / 8.9 / 0.61, K=6 79.4 / 7.1 / 0.89, K=9 76.8 / 9.4 / 1.15; "
               "λ_ac=0: usage entropy 0.34 ± 0.21 and 23% lower performance.", ""]
    return md


def _soft_to_hard(rows: dict[str, list[Run]]) -> list[str]:
    """How much of the soft MoE's return a router distilled from it keeps, at hard routing's compute."""
    soft = {}
    for runs in rows.values():
        m = runs[0].metrics
        if m["method"] == "soft" and m["k"] == DEFAULT_K and not m.get("pool"):
            soft.setdefault(m["env_id"], []).extend(r.metrics for r in runs)
    out = []
    for row, runs in sorted(rows.items()):
        m = runs[0].metrics
        if not m.get("distilled_from") or m["env_id"] not in soft:
            continue
        ref = soft[m["env_id"]]
        kept = np.mean([r.metrics["return_mean"] for r in runs]) / max(np.mean([x["return_mean"] for x in ref]), 1e-9)
        out.append(f"| {row} | {m['env_id']} | {m.get('trained_steps') or 0} | {_ms([r.metrics['return_mean'] for r in runs], 3)} "
                   f"| {_ms([x['return_mean'] for x in ref], 3)} | {100 * kept:.1f}% | "
                   f"{_ms([r.metrics['total_fp_per_step'] for r in runs])} vs {_ms([x['total_fp_per_step'] for x in ref])} |")
    if not out:
        return []
    return ["### Soft MoE distilled into a hard router (the chapter's stated next step)", "",
            "A fresh router imitates the soft MoE's dominant unit on the MoE's own states (`route_distill`), over the "
            "MoE's units at H=10; then optionally fine-tuned with commitment (`route` with a `start` input).", "",
            "| row | env | hard fine-tune steps | return | soft MoE return | kept | total FP/step (hard vs soft) |",
            "|---|---|---|---|---|---|---|", *out, ""]


def _notes(rows: dict[str, list[Run]]) -> list[str]:
    """What the chapter's numbers mean next to ours."""
    hard = [r.metrics for runs in rows.values() for r in runs if r.metrics["method"] == "hard"]
    if not hard:
        return []
    return ["**Reading the routing columns.** With `k_min = k_max = H` (the chapter's primary setting, and the only "
            "one trained here: the shared trainer's units never return early) every call that does not end with "
            "its episode is force-returned, so forced returns are 100% of the finished calls and Table 5.10's "
            "2.8-9.1% cannot hold as written; they need `k_min < k_max` with a learned return decision. For the same "
            "reason a call lasts H steps except the last of each episode, so the mean call is at most H, not 10.4-11.0. "
            "Router FP per step exceeds 1/H because every episode starts with a call and its last call is cut "
            "short (short episodes, such as a solved Empty-5x5 at ~10 steps, push it towards 1/length). Under soft "
            "routing, usage entropy is that of the mean mixture weights and the switch rate counts changes of the "
            "highest-weighted unit per step; soft routing has no calls. The usage band itself bounds the usage "
            f"entropy: with every unit's usage in [0.10, 0.40] and K=6 it is at least {_band_entropy_floor():.3f} nats "
            "(usage 0.4, 0.2 and four at 0.1), so the chapter's 0.85 ± 0.14 for hard routing is only reachable "
            "with the penalty's band violated.", ""]


def _band_entropy_floor(k: int = DEFAULT_K, low: float = 0.10, high: float = 0.40) -> float:
    """Least entropy of a usage vector with every share in ``[low, high]`` (a vertex of that polytope:
    as many shares at ``high`` as fit, one remainder, the rest at ``low``)."""
    from synth.graph import usage_entropy

    n_high = int((1 - k * low) // (high - low))
    rest = 1 - n_high * high - (k - n_high - 1) * low
    return usage_entropy([high] * n_high + [rest] + [low] * (k - n_high - 1))


def _relative(rows: dict[str, list[Run]]) -> list[str]:
    """Table 5.8's layout: per env, success of soft / top-k / hard at the default setting, and hard vs soft."""
    by_env: dict[str, dict[str, list[float]]] = {}
    for runs in rows.values():
        m = runs[0].metrics
        default = (m["k"] == DEFAULT_K and m["horizon"] == 10 and not m.get("switch_penalty") and not m.get("pool")
                   and not m.get("distilled_from"))
        if m["method"] == "hard" and m.get("usage_coef") != 5.0:
            default = False
        if default:
            by_env.setdefault(m["env_id"], {})[m["method"]] = [r.metrics["success_pct"] for r in runs]
    if not by_env:
        return []
    md = ["### Per environment (Table 5.8 layout, success %, K=6, H=10)", "",
          "| env | Soft MoE | Soft top-2 | Hard routing | hard / soft |", "|---|---|---|---|---|"]
    for env, ms in sorted(by_env.items()):
        soft, hard = np.mean(ms.get("soft", [np.nan])), np.mean(ms.get("hard", [np.nan]))
        ratio = f"{100 * hard / soft:.1f}%" if soft and np.isfinite(soft) and np.isfinite(hard) else "—"
        md.append(f"| {env} | {_ms(ms.get('soft', []), 1)} | {_ms(ms.get('topk', []), 1)} | {_ms(ms.get('hard', []), 1)} "
                  f"| {ratio} |")
    return md + [""]


def _curves(runs: dict[str, Run], dest, written: list[str]) -> list[str]:
    """Training success against env steps per env and method, mean over seeds (one figure per env)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    groups: dict[str, dict[str, list[pd.DataFrame]]] = {}
    for run in runs.values():
        m = run.metrics
        if run.stage == "route" and m["k"] == DEFAULT_K and m["horizon"] == 10 and not m.get("switch_penalty"):
            if m["method"] != "hard" or m.get("usage_coef") == 5.0:
                groups.setdefault(m["env_id"], {}).setdefault(m["method"], []).append(pd.read_csv(run.file("curve.csv")))
    md = []
    for env, methods in sorted(groups.items()):
        fig, ax = plt.subplots(figsize=(5, 3.2))
        for method, curves in methods.items():
            joined = pd.concat(curves).groupby("steps")["train_success"]
            mean, std = joined.mean(), joined.std().fillna(0)
            ax.plot(mean.index, mean.values, label=METHODS[method])
            ax.fill_between(mean.index, mean - std, mean + std, alpha=0.2)
        ax.set_xlabel("env steps")
        ax.set_ylabel("success (last 100 train episodes)")
        ax.set_title(env)
        ax.legend(fontsize=8)
        fig.tight_layout()
        name = f"routing_curve_{env.replace('/', '_')}.png"
        fig.savefig(dest / name, dpi=110)
        plt.close(fig)
        written.append(name)  # the next rebuild removes it with the report's other figures
        md += [f"![{env}: training success vs env steps, mean ± std over seeds]({name})", ""]
    return md



__all__ = ["routing_section"]
