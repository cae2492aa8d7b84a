"""The report section of the routing stages: Tables 5.8-5.11 analogues (Section 5.7).

Read-only: it reads finished `route` / `route_evaluate` / `route_distill` runs (a room's ``report``
module never enters a run's key, so the tables can change without rerunning anything). The
chapter's numbers come from ``synth/report/paper.yaml`` (tables ``5.8`` to ``5.11``).

A row is one `route_evaluate` node without its ``_s<seed>`` suffix; its seeds are aggregated as
mean ± sample std (n-1) and the interquartile range over seeds of the per-seed mean.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from synth.pipeline.store import Run
from synth.report.context import ReportContext
from synth.report.inconsistencies import band_entropy_floor
from synth.report.paper import paper_entry

DEFAULT_K = 6
METHODS = {"soft": "Soft MoE", "topk": "Soft top-k", "hard": "Hard routing"}


def _rows(runs: dict[str, Run]) -> dict[str, list[Run]]:
    from synth.report.tables import SEED_SUFFIX

    rows: dict[str, list[Run]] = {}
    for name, run in runs.items():
        if run.stage == "route_evaluate":
            match = SEED_SUFFIX.match(name)
            rows.setdefault(match["row"] if match else name, []).append(run)
    return rows


def _vals(values) -> list[float]:
    return [float(v) + 0.0 for v in values if v is not None]  # + 0.0: no "-0.00"


def _ms(values, digits: int = 2) -> str:
    """``mean ± sample std`` over seeds (just the value for one seed)."""
    values = _vals(values)
    if not values:
        return "—"
    if len(values) == 1:
        return f"{values[0]:.{digits}f}"
    return f"{np.mean(values) + 0.0:.{digits}f} ± {np.std(values, ddof=1):.{digits}f}"


def _iqr(values, digits: int = 2) -> str:
    """Interquartile range over seeds (``q25-q75``), ``—`` below two seeds."""
    values = _vals(values)
    if len(values) < 2:
        return "—"
    q25, q75 = np.percentile(values, [25, 75])
    return f"{q25:.{digits}f}–{q75:.{digits}f}"


def _pool(m: dict) -> str:
    return "synthesis" if m.get("pool") else "fresh"


def _learned(m: dict) -> bool:
    """A hard-routing run or evaluation with learned returns (``k_min < k_max = H``)."""
    return m.get("method") == "hard" and (m.get("k_min") or m["horizon"]) < m["horizon"]


def _setting(m: dict) -> str:
    bits = [f"K={m['k']}"] + ([f"H={m['horizon']}"] if m["method"] == "hard" else [])
    bits += [f"k_min={m['k_min']}"] if _learned(m) else []
    bits += [b for b in (m.get("off_main") or []) if b.endswith("steps")]
    bits += [f"k={m['top_k']}"] if m["method"] == "topk" else []
    if m["method"] == "hard" and m.get("usage_coef") is not None:
        bits += [f"λ_ac={m['usage_coef']}"] + ([f"switch {m['switch_penalty']}"] if m.get("switch_penalty") else [])
    if m.get("reward_scale") not in (None, 1.0):
        bits += [f"reward ×{m['reward_scale']}"]
    extra = (", synthesis pool" if m.get("pool") else "") + (", router distilled from soft MoE" if m.get("distilled_from")
                                                            else "")
    return ", ".join(bits) + extra


def _is_default(m: dict) -> bool:
    """The chapter's primary setting of a method: H=10, λ_ac=5, no switching penalty, fixed commitment, not
    distilled, K=6 for fresh units; and the main rows' K and budget of its env and pool (``off_main``, set by
    :func:`_mark_main`: a synthesis pool at a forced K, or a hard row at another budget, is an ablation)."""
    if m.get("distilled_from") or m.get("switch_penalty") or m["horizon"] != 10 or _learned(m) or m.get("off_main"):
        return False
    if not m.get("pool") and m["k"] != DEFAULT_K:
        return False
    return m["method"] != "hard" or m.get("usage_coef") == 5.0


def _mark_main(metrics: list[dict], steps_key: str) -> None:
    """Per env and pool, the main rows' K and budget are those of its soft / top-k rows (the synthesis pool's K
    is the silhouette's pick; a hard row over a pool at a forced K, or trained for more steps, is an ablation):
    each metric dict that differs gets ``off_main`` (in memory only), naming how."""
    main: dict[tuple, list[tuple]] = {}
    for m in metrics:
        if m.get("method") in ("soft", "topk") and not m.get("distilled_from"):
            main.setdefault((m["env_id"], _pool(m)), []).append((m["k"], m.get(steps_key)))
    for m in metrics:
        ref = main.get((m["env_id"], _pool(m)))
        if not ref or m.get("distilled_from") or "start" in m:
            continue
        k, steps = max(set(ref), key=ref.count)
        off = ([f"K={m['k']} pool"] if m.get("pool") and m["k"] != k else []) + (
            [f"{m.get(steps_key)} steps"] if m.get(steps_key) != steps else [])
        m["off_main"] = off or None


def _attach_training(runs: dict[str, Run]) -> None:
    """Copy what an evaluation's policy run measured in training (reward scale, throughput) into its metrics
    (in memory only, for the tables)."""
    by_key = {run.key: run for run in runs.values()}
    for run in runs.values():
        if run.stage != "route_evaluate":
            continue
        policy = by_key.get(((run.manifest.get("inputs") or {}).get("policy") or {}).get("key"))
        if policy is not None:
            pm = policy.metrics
            run.metrics.setdefault("reward_scale", pm.get("reward_scale"))
            run.metrics["train_steps_per_s"] = pm.get("train_steps_per_s")
            run.metrics["train_wall_s"] = pm.get("train_wall_s")


def routing_section(ctx: ReportContext) -> list[str]:
    """Tables 5.8-5.11 analogues from the pipeline's `route_evaluate` runs (seeds aggregated by ``_s<seed>``)."""
    runs, dest = ctx.runs, ctx.dest
    _attach_training(runs)
    rows = _rows(runs)
    _mark_main([r.metrics for rs in rows.values() for r in rs], "trained_steps")
    if not rows:
        return _learned_returns(runs)
    first = lambda row: rows[row][0].metrics  # noqa: E731
    md = ["## Hard routing vs soft MoE vs soft top-k (Tables 5.8-5.10 analogues)", "",
          "Each row: one configuration, mean ± sample std over its seeds (`_s<seed>` nodes; IQR: interquartile range "
          "over seeds of each seed's mean return). Success and return over each run's evaluation episodes; forward "
          "passes (FP) per env step are counted module calls (rows through each expert's and the router's encoder), "
          "in evaluation and, in brackets, in training collection. Train steps/s: the whole training loop "
          "(collection and PPO updates) on this machine's shared CPU, with its load at the time.", "",
          "| row | env | method | setting | train steps | success (%) | return | return IQR | expert FP/step "
          "| router FP/step | total FP/step | params | usage entropy | switch rate | mean call (steps) "
          "| forced returns (%) | train steps/s | seeds | keys |", "|" + "---|" * 19]
    for row in sorted(rows, key=lambda r: (first(r)["env_id"], _pool(first(r)), r)):
        ms = [r.metrics for r in rows[row]]
        m = ms[0]
        train_fp = f" [{_ms([x.get('train_expert_fp_per_step') for x in ms])}]"
        train_rfp = f" [{_ms([x.get('train_router_fp_per_step') for x in ms], 3)}]"
        md.append(f"| {row} | {m['env_id']} | {METHODS[m['method']]} | {_setting(m)} | {m.get('trained_steps') or 0} | "
                  f"{_ms([x['success_pct'] for x in ms], 1)} | {_ms([x['return_mean'] for x in ms], 3)} | "
                  f"{_iqr([x['return_mean'] for x in ms], 3)} | "
                  f"{_ms([x['expert_fp_per_step'] for x in ms])}{train_fp} | "
                  f"{_ms([x['router_fp_per_step'] for x in ms], 3)}{train_rfp} | "
                  f"{_ms([x['total_fp_per_step'] for x in ms])} | {m['params']:,} | "
                  f"{_ms([x['usage_entropy'] for x in ms])} | {_ms([x['switch_rate'] for x in ms], 3)} | "
                  f"{_ms([x['call_duration_mean'] for x in ms], 1)} | {_ms([x['forced_return_pct'] for x in ms], 1)} | "
                  f"{_ms([x.get('train_steps_per_s') for x in ms], 0)} | "
                  f"{len(ms)} | {', '.join(f'`{r.key[:12]}`' for r in rows[row])} |")
    m0 = first(next(iter(rows)))
    md += ["", f"{m0['episodes']} evaluation episodes per seed, {m0['mode']} actions.", ""]
    md += (_notes(rows) + _relative(rows) + _compute(rows) + _behaviour(rows, runs) + _ablations(rows)
           + _soft_to_hard(rows) + _learned_returns(runs) + _curves(runs, dest, ctx.files))
    return md


def _learned_returns(runs: dict[str, Run]) -> list[str]:
    """k_min < k_max: hard-routing `route` runs whose units' return heads may end a call between the bounds;
    forced returns (k_max reached) as a share of the calls completed in training, and in each `route_evaluate`
    of the run (the executor runs the heads: sampled, and greedy where evaluated), beside fixed commitment."""
    from synth.report.tables import SEED_SUFFIX

    groups: dict[str, list[Run]] = {}
    for name, run in runs.items():
        m = run.metrics
        if run.stage == "route" and m.get("method") == "hard" and "forced_returns_pct" in m:
            match = SEED_SUFFIX.match(name)
            groups.setdefault(match["row"] if match else name, []).append(run)
    if not any(_learned(r.metrics) for g in groups.values() for r in g):
        return []
    evals: dict[str, dict[str, list[dict]]] = {}  # route key -> mode -> evaluation metrics
    for run in runs.values():
        if run.stage == "route_evaluate":
            key = ((run.manifest.get("inputs") or {}).get("policy") or {}).get("key")
            evals.setdefault(key, {}).setdefault(run.metrics["mode"], []).append(run.metrics)
    md = ["### Learned early returns (k_min < k_max; Table 5.10's forced returns)", "",
          "Hard routing with each unit's return head (the shared trainer's: from k_min steps into a call a unit may "
          "return, at k_max = H it is forced). Training: forced returns as a share of the calls completed in "
          "training (calls cut by an episode's end aside), over the whole run; mean call: the last update's "
          "completed calls. Evaluation: `route_evaluate` through the executor with each unit's return head "
          "(`synth/graph/returning.py`): sampled (a Bernoulli draw of the head per step between the bounds, the "
          "reference mode) and greedy (a return where its probability exceeds 0.5); forced returns as a share of "
          "the evaluation's finished calls, chosen / forced calls summed over its episodes.", "",
          "| row | env | K | H (k_max) | k_min | train steps | train forced returns (%) | train mean call | "
          "eval mode | eval success (%) | eval forced returns (%) | eval chosen / forced calls | eval mean call "
          "(steps) | eval expert FP/step | seeds | keys |",
          "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    order = sorted(groups.items(), key=lambda kv: (kv[1][0].metrics["horizon"], kv[1][0].metrics.get("k_min") or 0, kv[0]))
    for row, rs in order:
        ms = [r.metrics for r in rs]
        m = ms[0]
        calls = []
        for r in rs:
            curve = pd.read_csv(r.file("curve.csv"))
            if "returns/mean_call_steps" in curve:
                calls.append(float(curve["returns/mean_call_steps"].iloc[-1]))
        train = (f"| {row} | {m['env_id']} | {m['k']} | {m['horizon']} | {m.get('k_min') or m['horizon']} | "
                 f"{m['steps']} | {_ms([x['forced_returns_pct'] for x in ms], 1)} | {_ms(calls, 1)} | ")
        modes = {}
        for r in rs:
            for mode, xs in evals.get(r.key, {}).items():
                modes.setdefault(mode, []).extend(xs)
        keys = ", ".join(f"`{r.key[:12]}`" for r in rs)
        if not modes:
            md.append(train + f"not evaluated | — | — | — | — | — | {len(ms)} | {keys} |")
        for mode in sorted(modes, key=lambda x: x != "sampled"):
            xs = modes[mode]
            chosen = sum(x.get("chosen_calls") or 0 for x in xs)
            forced = sum(x.get("forced_calls") or 0 for x in xs)
            md.append(train + f"{mode} | {_ms([x['success_pct'] for x in xs], 1)} | "
                      f"{_ms([x['forced_return_pct'] for x in xs], 1)} | {chosen} / {forced} | "
                      f"{_ms([x['call_duration_mean'] for x in xs], 1)} | {_ms([x['expert_fp_per_step'] for x in xs])} | "
                      f"{len(xs)} | {keys} |")
    md += _termination(order)
    paper = paper_entry("5.10", "any")
    if paper:
        md += ["", f"Chapter (Table 5.10): forced returns 2.8-9.1% per env, mean {paper.rows['hard (mean)']['forced_pct']}%, "
               f"mean call {paper.rows['hard (mean)']['call_duration']} steps at H=10.", ""]
    md += ["Expert FP per step above 1.0 with learned returns: a step where a unit's head returns spends that unit's "
           "forward on the decision, and the next unit forwards the same state again.", ""]
    return md


def _termination(order: list[tuple[str, list[Run]]]) -> list[str]:
    """The termination objective in training, per row (mean ± std over seeds of each run's curve.csv): the
    heads' return probability at the first and last update, the last update's switch rate beside its bounds
    and the critics' gap at the return and go-on states (forced returns and the mean call: the table above)."""
    md = ["", "Training diagnostics of the termination objective (issue #29; `curve.csv`'s `returns/*` columns, one "
          "row per update): ξ the deliberation cost (a margin on the termination advantage V_router(s) − V_unit(s) "
          "− centre − ξ), the critic a unit bootstraps from where its call returns (own, or the router's), centred "
          "(the rollout's mean gap over its decision states taken off). Return probability: the heads' mean over "
          "the decision states (k_min ≤ steps < k_max), first → last update; switch rate: changes of the acting "
          "unit per step in training, beside its bounds 1/k_min (learned returns) and 1/H (fixed commitment); "
          "gap: V_router − V_unit at the states where a head returned and where it went on.", "",
          "| row | ξ | bootstrap | centred | return prob (first → last) | switch rate (last) | 1/k_min | 1/H | "
          "gap at returns (last) | gap at go-ons (last) | seeds |",
          "|---|---|---|---|---|---|---|---|---|---|---|"]
    for row, rs in order:
        m, curves = rs[0].metrics, [pd.read_csv(r.file("curve.csv")) for r in rs]
        col = lambda name, at=-1: [float(c[name].iloc[at]) for c in curves  # noqa: E731
                                   if name in c and len(c) and not np.isnan(c[name].iloc[at])]
        k_min = m.get("k_min") or m["horizon"]
        learned = _learned(m)
        md.append(f"| {row} | {m.get('deliberation_cost', 0.0) if learned else '—'} | "
                  f"{m.get('unit_bootstrap', 'own') if learned else '—'} | "
                  f"{('yes' if m.get('centre_return_gap') else 'no') if learned else '—'} | "
                  f"{_ms(col('returns/return_prob', 0), 3)} → {_ms(col('returns/return_prob'), 3)} | "
                  f"{_ms(col('returns/switch_rate'), 3)} | {1 / k_min:.3f} | "
                  f"{1 / m['horizon']:.3f} | {_ms(col('returns/value_gap'), 3)} | {_ms(col('returns/value_gap_go_on'), 3)} | "
                  f"{len(rs)} |")
    return md + [""]


def _ablations(rows: dict[str, list[Run]]) -> list[str]:
    """Table 5.11's layout: hard-routing rows of one env and pool that differ from the default in H, K, λ_ac or
    switching, plus the soft rows (top-k vs full)."""
    groups: dict[tuple[str, str], list[str]] = {}
    for row, runs in rows.items():
        m = runs[0].metrics
        if not m.get("distilled_from") and not _learned(m):  # learned returns: their own table
            groups.setdefault((m["env_id"], _pool(m)), []).append(row)
    md = []
    paper = paper_entry("5.11", "any")
    for (env, pool), names in sorted(groups.items()):
        hard = [n for n in names if rows[n][0].metrics["method"] == "hard"]
        if len(hard) < 2:
            continue
        md += [f"### Ablations on {env}, {pool} pool (Table 5.11 layout)", "",
               "| row | setting | mean return | std over seeds | return IQR | success (%) | usage entropy | switch rate "
               "| mean call | seeds | chapter (return / std / usage entropy) |", "|---|---|---|---|---|---|---|---|---|---|---|"]
        order = sorted(names, key=lambda r: ({"hard": 0, "topk": 1, "soft": 2}[rows[r][0].metrics["method"]],
                                             rows[r][0].metrics["k"], rows[r][0].metrics["horizon"], r))
        for row in order:
            ms = [r.metrics for r in rows[row]]
            m = ms[0]
            rets = [x["return_mean"] for x in ms]
            std = f"{np.std(rets, ddof=1):.3f}" if len(ms) > 1 else "—"
            md.append(f"| {row} | {METHODS[m['method']]}, {_setting(m)} | {np.mean(rets):.3f} | {std} | {_iqr(rets, 3)} | "
                      f"{_ms([x['success_pct'] for x in ms], 1)} | {_ms([x['usage_entropy'] for x in ms])} | "
                      f"{_ms([x['switch_rate'] for x in ms], 3)} | {_ms([x['call_duration_mean'] for x in ms], 1)} | "
                      f"{len(ms)} | {_paper_ablation(paper, m)} |")
        md += ["", f"Chapter: {paper.source}; {paper.note}." if paper else "", ""]
    return md


def _paper_ablation(paper, m: dict) -> str:
    """The chapter's Table 5.11 row for a hard-routing setting that differs from the default in one knob."""
    if paper is None or m["method"] != "hard" or any(b.endswith("steps") for b in m.get("off_main") or []):
        return "—"
    if m.get("usage_coef") == 0:
        return paper.cell("λ_ac=0")
    if m.get("switch_penalty"):
        return "—"
    if m["horizon"] != 10:
        return paper.cell(f"H={m['horizon']}")
    if (m.get("pool") and m.get("off_main")) or (not m.get("pool") and m["k"] != DEFAULT_K):  # a K ablation
        return paper.cell(f"K={m['k']}")
    return f"H=10: {paper.cell('H=10')}; K=6: {paper.cell('K=6')}"


def _soft_to_hard(rows: dict[str, list[Run]]) -> list[str]:
    """How much of the soft MoE's return a router distilled from it keeps, at hard routing's compute."""
    soft, hard = {}, {}
    for runs in rows.values():
        m = runs[0].metrics
        if _is_default(m) and m["method"] in ("soft", "hard"):
            (soft if m["method"] == "soft" else hard).setdefault((m["env_id"], _pool(m)), []).extend(
                r.metrics for r in runs)
    out = []
    for row, runs in sorted(rows.items()):
        m = runs[0].metrics
        group = (m["env_id"], _pool(m))
        if not m.get("distilled_from") or group not in soft:
            continue
        ref = soft[group]
        ours = [r.metrics["return_mean"] for r in runs]
        kept = np.mean(ours) / max(np.mean([x["return_mean"] for x in ref]), 1e-9)
        href = hard.get(group, [])
        out.append(f"| {row} | {m['env_id']} | {_pool(m)} | {m.get('trained_steps') or 0} | {_ms(ours, 3)} | "
                   f"{_ms([x['return_mean'] for x in ref], 3)} | {_ms([x['return_mean'] for x in href], 3)} | "
                   f"{100 * kept:.1f}% | {_ms([r.metrics['success_pct'] for r in runs], 1)} vs "
                   f"{_ms([x['success_pct'] for x in ref], 1)} | {_ms([r.metrics['total_fp_per_step'] for r in runs])} vs "
                   f"{_ms([x['total_fp_per_step'] for x in ref])} | {len(runs)} |")
    if not out:
        return []
    return ["### Soft MoE distilled into a hard router (the chapter's stated next step)", "",
            "A fresh router imitates the soft MoE's dominant unit on the MoE's own states (`route_distill`), over the "
            "MoE's units at H=10; then fine-tuned with commitment (`route` with a `start` input; its train steps are "
            "the fine-tuning steps, on top of the soft MoE's). Kept: its mean return over the soft MoE's (same seeds).",
            "", "| row | env | pool | hard fine-tune steps | return | soft MoE return | hard routing (trained alone) "
            "return | kept of soft | success (%) vs soft | total FP/step vs soft | seeds |",
            "|---|---|---|---|---|---|---|---|---|---|---|", *out, ""]


def _notes(rows: dict[str, list[Run]]) -> list[str]:
    """What the chapter's numbers mean next to ours."""
    hard = [r.metrics for runs in rows.values() for r in runs if r.metrics["method"] == "hard"]
    if not hard:
        return []
    return ["**Reading the routing columns.** With `k_min = k_max = H` (the chapter's primary setting, and every "
            "row of these tables but the learned-returns table's) every call that does not end with "
            "its episode is force-returned, so forced returns are 100% of the finished calls and Table 5.10's "
            "2.8-9.1% cannot hold as written; they need `k_min < k_max` with a learned return decision. For the same "
            "reason a call lasts H steps except the last of each episode, so the mean call is at most H, not 10.4-11.0. "
            "Router FP per step exceeds 1/H because every episode starts with a call and its last call is cut "
            "short (short episodes push it towards 1/length). Under soft routing, usage entropy is that of the mean "
            "mixture weights and the switch rate counts changes of the highest-weighted unit per step; soft routing "
            "has no calls. The usage band itself bounds the usage entropy of a hard router's training distribution: "
            f"with every unit's usage in [0.10, 0.40] and K=6 it is at least {band_entropy_floor(DEFAULT_K):.3f} nats "
            "(usage 0.4, 0.2 and four at 0.1), so the chapter's 0.85 ± 0.14 for hard routing is only reachable "
            "with the penalty's band violated. Greedy evaluation (argmax routing) can sit below that floor: the band "
            "constrains the router's mean probabilities, not its argmax. With K=2 or 3 (a small synthesis pool) "
            "the band is infeasible (K × 0.40 < 1), so the penalty never vanishes.", ""]


def _defaults(rows: dict[str, list[Run]]) -> dict[tuple[str, str], dict[str, list[dict]]]:
    """(env, pool) -> method -> per-seed metrics of the default setting."""
    out: dict[tuple[str, str], dict[str, list[dict]]] = {}
    for runs in rows.values():
        m = runs[0].metrics
        if _is_default(m) and m.get("reward_scale", 1.0) == _main_scale(rows, m["env_id"]):
            out.setdefault((m["env_id"], _pool(m)), {}).setdefault(m["method"], []).extend(r.metrics for r in runs)
    return out


def _main_scale(rows: dict[str, list[Run]], env: str) -> float | None:
    """The reward scale most of an env's rows use (a row at another scale is a side experiment)."""
    scales = [r.metrics.get("reward_scale", 1.0) for runs in rows.values() for r in runs if r.metrics["env_id"] == env]
    return max(set(scales), key=scales.count) if scales else None


def _relative(rows: dict[str, list[Run]]) -> list[str]:
    """Table 5.8's layout: per env and pool, success and return of soft / top-k / hard at the default setting."""
    groups = _defaults(rows)
    if not groups:
        return []
    md = ["### Per environment (Table 5.8 layout, K=6 fresh or the pool's K, H=10)", "",
          "Success % / return, mean ± sample std over seeds; hard / soft and top-k / soft: ratios of mean returns "
          "(of mean success on MiniGrid, where the return is a discounted success). Chapter: soft / top-2 / hard.",
          "", "| env | pool | Soft MoE | Soft top-k | Hard routing | top-k / soft | hard / soft | chapter (Table 5.8) "
          "| seeds |", "|---|---|---|---|---|---|---|---|---|"]
    for (env, pool), ms in sorted(groups.items()):
        minigrid = env.startswith("MiniGrid") or "/" not in env
        key = "success_pct" if minigrid else "return_mean"

        def cell(method):
            xs = ms.get(method, [])
            return f"{_ms([x['success_pct'] for x in xs], 1)} / {_ms([x['return_mean'] for x in xs], 3)}" if xs else "—"

        def ratio(method):
            a, b = ms.get(method), ms.get("soft")
            if not a or not b:
                return "—"
            num, den = np.mean([x[key] for x in a]), np.mean([x[key] for x in b])
            return f"{100 * num / den:.1f}%" if den > 0 and num >= 0 else f"— (mean {num:.3g} over {den:.3g})"

        paper = paper_entry("5.8", env)
        seeds = "/".join(str(len(ms.get(k, []))) for k in ("soft", "topk", "hard"))
        md.append(f"| {env} | {pool} | {cell('soft')} | {cell('topk')} | {cell('hard')} | {ratio('topk')} | "
                  f"{ratio('hard')} | {paper.cell('performance') if paper else '—'} | {seeds} |")
    paper = paper_entry("5.8", "any")
    md += ["", f"Chapter (Table 5.8): mean relative performance {paper.cell('mean relative performance')} "
           f"(soft / top-2 / hard); {paper.note}.", ""]
    return md


def _compute(rows: dict[str, list[Run]]) -> list[str]:
    """Table 5.9's layout: expert, router and total FP per step and parameters, per env and pool, counted."""
    groups = _defaults(rows)
    if not groups:
        return []
    paper = paper_entry("5.9", "any")
    md = ["### Compute per env step (Table 5.9 layout, counted in evaluation)", "",
          "| env | pool | method | expert FP/step | router FP/step | total FP/step | params | chapter (expert / router "
          "/ total / params M) |", "|---|---|---|---|---|---|---|---|"]
    for (env, pool), ms in sorted(groups.items()):
        for method in ("soft", "topk", "hard"):
            xs = ms.get(method)
            if xs:
                md.append(f"| {env} | {pool} | {METHODS[method]} | {_ms([x['expert_fp_per_step'] for x in xs])} | "
                          f"{_ms([x['router_fp_per_step'] for x in xs], 3)} | {_ms([x['total_fp_per_step'] for x in xs])} "
                          f"| {xs[0]['params']:,} | {paper.cell(method) if paper else '—'} |")
    return md + [""]


def _behaviour(rows: dict[str, list[Run]], runs: dict[str, Run]) -> list[str]:
    """Table 5.10's layout: hard routing's usage entropy, switch rate, call durations (their distribution over
    every seed's calls) and forced returns, per env and pool; soft MoE's usage entropy beside."""
    groups = _defaults(rows)
    if not groups:
        return []
    md = ["### Routing behaviour (Table 5.10 layout, default setting)", "",
          "Call durations pooled over the seeds' evaluation calls (`call_durations.csv`): share of calls that ran the "
          "full H, and the 10th / 50th / 90th percentiles.", "",
          "| env | pool | hard usage entropy | switch rate | mean call (steps) | calls at H (%) | call p10 / p50 / p90 "
          "| forced returns (%) | soft MoE usage entropy | top-k usage entropy | chapter hard (entropy / switch / "
          "call / forced %) |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    by_key = {run.key: run for run in runs.values()}
    any_paper = paper_entry("5.10", "any")
    for (env, pool), ms in sorted(groups.items()):
        xs = ms.get("hard")
        if not xs:
            continue
        durations = _durations([r for row in rows.values() for r in row if r.metrics in xs], by_key)
        if durations.size:
            h = xs[0]["horizon"]
            full = f"{100 * np.mean(durations == h):.1f}"
            pct = "/".join(f"{q:g}" for q in np.percentile(durations, [10, 50, 90]))
        else:
            full = pct = "—"
        paper = paper_entry("5.10", env)
        md.append(f"| {env} | {pool} | {_ms([x['usage_entropy'] for x in xs])} | {_ms([x['switch_rate'] for x in xs], 3)} | "
                  f"{_ms([x['call_duration_mean'] for x in xs], 1)} | {full} | {pct} | "
                  f"{_ms([x['forced_return_pct'] for x in xs], 1)} | "
                  f"{_ms([x['usage_entropy'] for x in ms.get('soft', [])])} | "
                  f"{_ms([x['usage_entropy'] for x in ms.get('topk', [])])} | {paper.cell('hard') if paper else '—'} |")
    if any_paper:
        md += ["", f"Chapter (Table 5.10), mean over its six envs: {any_paper.cell('hard (mean)')}; "
               f"{any_paper.note}.", ""]
    return md


def _durations(evals: list[Run], by_key: dict[str, Run]) -> np.ndarray:
    out = []
    for run in evals:
        if any(f["path"] == "call_durations.csv" for f in run.manifest.get("files", [])):
            table = pd.read_csv(run.file("call_durations.csv"))
            out.append(np.repeat(table["duration"].to_numpy(), table["calls"].to_numpy()))
    return np.concatenate(out) if out else np.zeros(0)


def _curves(runs: dict[str, Run], dest, written: list[str]) -> list[str]:
    """Training success and return against env steps per env, pool and method, mean ± std over seeds."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    groups: dict[tuple[str, str], dict[str, list[pd.DataFrame]]] = {}
    scales: dict[str, list[float]] = {}
    for run in runs.values():
        if run.stage == "route":
            scales.setdefault(run.metrics["env_id"], []).append(run.metrics.get("reward_scale", 1.0))
    trained = {k: dict(r.metrics, start=True) if "start" in (r.manifest.get("inputs") or {}) else dict(r.metrics)
               for k, r in runs.items() if r.stage == "route"}
    _mark_main(list(trained.values()), "steps")
    for name, run in runs.items():
        if run.stage != "route" or "start" in (run.manifest.get("inputs") or {}):
            continue
        m = trained[name]
        main = max(set(scales[m["env_id"]]), key=scales[m["env_id"]].count)
        if _is_default({**m, "distilled_from": None}) and m.get("reward_scale", 1.0) == main:
            groups.setdefault((m["env_id"], _pool(m)), {}).setdefault(m["method"], []).append(pd.read_csv(run.file("curve.csv")))
    md = []
    for (env, pool), methods in sorted(groups.items()):
        fig, axes = plt.subplots(1, 2, figsize=(9, 3.2))
        for method, curves in sorted(methods.items()):
            joined = pd.concat(curves).groupby("steps")
            for ax, col in zip(axes, ("train_success", "train_return")):
                mean, std = joined[col].mean(), joined[col].std().fillna(0)
                ax.plot(mean.index, mean.values, marker="o", ms=3, label=f"{METHODS[method]} ({len(curves)} seeds)")
                ax.fill_between(mean.index, mean - std, mean + std, alpha=0.2)
        for ax, label in zip(axes, ("success (last 100 train episodes)", "return (train, scaled)")):
            ax.set_xlabel("env steps")
            ax.set_ylabel(label)
        axes[0].set_title(f"{env}, {pool} pool", fontsize=9)
        axes[0].legend(fontsize=7)
        fig.tight_layout()
        name = f"routing_curve_{env.replace('/', '_')}_{pool}.png"
        fig.savefig(dest / name, dpi=110)
        plt.close(fig)
        written.append(name)  # the next rebuild removes it with the report's other figures
        md += [f"![{env}, {pool} pool: training success and return vs env steps, mean ± std over seeds]({name})", ""]
    return md


__all__ = ["routing_section"]
