"""Regime descriptors read from BrowserEnv's ``info`` and their alignment with the form's phases.

`browser_regime_labels` describes each regime of a `regimes` run over BrowserEnv rollouts
(``browser_rollouts``) by the labels stored with every state: what the cursor is over, what is focused,
the form page, the dominant actions, and the form phase the state is in. The phases of a one-page form
episode are read from the same labels: *find the field* (no text field focused yet), *type* (a text field
focused, nothing typed yet), *to submit* (after typing). Alignment is measured as the normalised mutual
information between regimes and phases and as each regime's purity (its largest phase share), next to
the same numbers for a label sequence drawn at random with the regimes' sizes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from synth.artifacts import load_npz, save_json
from synth.pipeline.registry import StageContext, report_section, stage
from synth.report.context import ReportContext, short_key

PHASES = ("find field", "type", "to submit")


@dataclass(frozen=True)
class BrowserRegimeLabelsConfig:
    """Describe regimes of BrowserEnv rollouts by their ``info`` labels and form phases."""

    seed: int = 0
    """Seed of the size-matched random labelling the alignment is compared with."""


def form_phases(episode_starts: np.ndarray, text_focus: np.ndarray, typed: np.ndarray) -> np.ndarray:
    """Phase of every state: 0 before a text field is first focused, 1 focused but nothing typed yet,
    2 after the first typing (``typed[t]``: the action taken in state t typed into the page).

    >>> form_phases(np.array([1, 0, 0, 0, 1, 0], bool), np.array([0, 1, 1, 1, 0, 0], bool),
    ...             np.array([0, 0, 1, 0, 0, 0], bool)).tolist()
    [0, 1, 1, 2, 0, 0]
    """
    out = np.zeros(len(episode_starts), np.int64)
    focused = done = False
    for t in range(len(episode_starts)):
        if episode_starts[t]:
            focused = done = False
        focused = focused or bool(text_focus[t])
        out[t] = 2 if done else (1 if focused else 0)
        done = done or bool(typed[t] and text_focus[t])
    return out


def nmi(a: np.ndarray, b: np.ndarray) -> float:
    """Normalised mutual information (arithmetic mean of the entropies) of two labellings.

    >>> round(nmi(np.array([0, 0, 1, 1]), np.array([1, 1, 0, 0])), 3), round(nmi(np.array([0, 1, 0, 1]), np.array([0, 0, 1, 1])), 3)
    (1.0, 0.0)
    """
    from sklearn.metrics import normalized_mutual_info_score

    return float(normalized_mutual_info_score(a, b))


@stage("browser_regime_labels", config=BrowserRegimeLabelsConfig, inputs=("rollouts", "regimes"), version="1",
       headline="phase_nmi")
def browser_regime_labels(ctx: StageContext) -> dict:
    """Each regime's share of cursor-over, focus, page, actions and form phase, and regime/phase alignment."""
    cfg: BrowserRegimeLabelsConfig = ctx.config
    d = load_npz(ctx.inputs["rollouts"].file("rollouts.npz"))
    labels = load_npz(ctx.inputs["regimes"].file("labels.npz"))["labels"]
    names = ctx.inputs["rollouts"].metrics["action_names"]
    phases = form_phases(d["episode_starts"], d["text_focus"], d["typed"])
    k = int(labels.max()) + 1
    rows = []
    for r in range(k):
        m = labels == r
        counts = np.bincount(d["actions"][m], minlength=len(names))
        top = [a for a in np.argsort(-counts)[:2] if counts[a]]
        rows.append({
            "regime": r + 1, "share_pct": 100 * float(m.mean()),
            "dominant_actions": " / ".join(f"{names[a]} {100 * counts[a] / max(counts.sum(), 1):.0f}%" for a in top),
            "cursor_over_submit_pct": 100 * float(d["over_submit"][m].mean()) if m.any() else 0.0,
            "cursor_over_field_pct": 100 * float((d["cursor_over"][m] == 1).mean()) if m.any() else 0.0,
            "text_focus_pct": 100 * float(d["text_focus"][m].mean()) if m.any() else 0.0,
            "page2_pct": 100 * float((d["page"][m] == 1).mean()) if m.any() else 0.0,
            **{f"phase_{p.replace(' ', '_')}_pct": 100 * float((phases[m] == i).mean()) if m.any() else 0.0
               for i, p in enumerate(PHASES)},
            "purity_pct": 100 * float(np.bincount(phases[m], minlength=3).max() / max(m.sum(), 1)),
        })
    table = pd.DataFrame(rows)
    table.to_csv(ctx.out / "regime_labels.csv", index=False)
    shuffled = np.random.default_rng(cfg.seed).permutation(labels)
    phase_share = np.bincount(phases, minlength=3) / len(phases)
    metrics = {"k": k, "frames": int(len(labels)), "phase_nmi": nmi(labels, phases),
               "phase_nmi_shuffled": nmi(shuffled, phases),
               "purity_weighted_pct": float((table.purity_pct * table.share_pct).sum() / 100),
               "phase_share_pct": [100 * float(x) for x in phase_share],
               "feature": ctx.inputs["regimes"].metrics.get("feature")}
    save_json(ctx.out / "metrics.json", metrics)
    return metrics


@report_section("browser_regime_labels")
def report(ctx: ReportContext) -> list[str]:
    """Regime descriptors from BrowserEnv's info and whether the regimes line up with the form's phases."""
    nodes = ctx.nodes("browser_regime_labels")
    if not nodes:
        return []
    md = ["## Regimes described by BrowserEnv's info (cursor over what, focus, page, form phase)", ""]
    for name in nodes:
        run = ctx.runs[name]
        m = run.metrics
        shares = " / ".join(f"{p} {s:.0f}%" for p, s in zip(PHASES, m["phase_share_pct"]))
        md += [f"### `{name}` (feature {m['feature']}, K={m['k']}, {m['frames']} frames, key `{short_key(run)}`)", "",
               f"Form phases over all states: {shares}. Regime/phase alignment: normalised mutual information "
               f"**{m['phase_nmi']:.3f}** (the same regimes shuffled over the states: {m['phase_nmi_shuffled']:.3f}); "
               f"size-weighted purity {m['purity_weighted_pct']:.1f}% (largest phase alone: "
               f"{max(m['phase_share_pct']):.1f}%).", ""]
        table = pd.read_csv(run.file("regime_labels.csv"))
        md += ["| " + " | ".join(table.columns) + " |", "|" + "---|" * len(table.columns)]
        for _, row in table.iterrows():
            md.append("| " + " | ".join(f"{v:.1f}" if isinstance(v, float) else str(v) for v in row) + " |")
        md.append("")
        ctx.data.setdefault("browser_regime_labels", {})[name] = m
    return md


__all__ = ["browser_regime_labels", "form_phases", "nmi"]
