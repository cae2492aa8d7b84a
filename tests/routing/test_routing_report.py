"""The route report's learned-returns tables, from hand-made runs (metrics and curve.csv)."""

from types import SimpleNamespace

import numpy as np
import pandas as pd

from synth.routing.report import _learned_returns


def _run(tmp_path, name: str, metrics: dict, curve: dict):
    folder = tmp_path / name
    folder.mkdir()
    pd.DataFrame(curve).to_csv(folder / "curve.csv", index=False)
    base = {"method": "hard", "env_id": "MiniGrid-KeyCorridorS3R1-v0", "k": 3, "steps": 2048}
    return SimpleNamespace(stage="route", metrics={**base, **metrics}, file=lambda f, d=folder: d / f,
                           key=name.ljust(12, "0"), manifest={})


def test_termination_diagnostics_table_by_hand(tmp_path):
    """Two seeds of a learned-returns row and one of fixed commitment. Return probability first -> last
    update: 0.2 and 0.2 -> 0.1 and 0.3 (mean 0.2, std 0.141); the last switch rates 0.12 and 0.14 (0.130
    ± 0.014); the gap at returns 0.3 and 0.1 (0.200 ± 0.141); at go-ons 0.2 and nan (no go-on state in
    seed 2's last rollout: 0.200 over the one seed that has it). Fixed commitment: no objective, no
    switch rate in training, 1/k_min = 1/H. Forced returns (25% and 75%) and mean calls are the first
    table's: 50.0 ± 35.4 and the last update's 8 and 6, 7.0 ± 1.4."""
    learned = {"horizon": 10, "k_min": 5, "deliberation_cost": 0.05, "unit_bootstrap": "router",
               "centre_return_gap": False}
    runs = {"route_ret_s1": _run(tmp_path, "route_ret_s1", {**learned, "chosen_returns": 30, "forced_returns": 10,
                                                            "forced_returns_pct": 25.0},
                                 {"returns/return_prob": [0.2, 0.1], "returns/mean_call_steps": [7, 8],
                                  "returns/switch_rate": [0.1, 0.12], "returns/value_gap": [0.5, 0.3],
                                  "returns/value_gap_go_on": [0.4, 0.2]}),
            "route_ret_s2": _run(tmp_path, "route_ret_s2", {**learned, "chosen_returns": 10, "forced_returns": 30,
                                                            "forced_returns_pct": 75.0},
                                 {"returns/return_prob": [0.2, 0.3], "returns/mean_call_steps": [7, 6],
                                  "returns/switch_rate": [0.1, 0.14], "returns/value_gap": [0.5, 0.1],
                                  "returns/value_gap_go_on": [0.4, np.nan]}),
            "route_fixed_s1": _run(tmp_path, "route_fixed_s1", {"horizon": 10, "k_min": 10, "chosen_returns": 0,
                                                                "forced_returns": 40, "forced_returns_pct": 100.0},
                                   {"returns/mean_call_steps": [9.5, 9.0]})}
    md = _learned_returns(runs)
    rows = {line.split(" | ")[0]: line for line in md if line.startswith("| route_")
            and line.count(" | ") == 10}  # the diagnostics table's rows (11 columns)
    assert rows["| route_ret"] == ("| route_ret | 0.05 | router | no | 0.200 ± 0.000 → 0.200 ± 0.141 | 0.130 ± 0.014 | "
                                   "0.200 | 0.100 | 0.200 ± 0.141 | 0.200 | 2 |")
    assert rows["| route_fixed"] == "| route_fixed | — | — | — | — → — | — | 0.100 | 0.100 | — | — | 1 |"
    first = [line for line in md if line.startswith("| route_ret | ")][0]
    assert "| 50.0 ± 35.4 | 7.0 ± 1.4 |" in first  # forced returns (%), mean call


def _eval(name: str, policy: str, metrics: dict):
    base = {"mode": "sampled", "episodes": 50, "chosen_calls": 0, "forced_calls": 0, "expert_fp_per_step": 1.0}
    return SimpleNamespace(stage="route_evaluate", metrics={**base, **metrics}, key=name.ljust(12, "0"),
                           manifest={"inputs": {"policy": {"key": policy.ljust(12, "0")}}})


def test_the_bar_against_fixed_commitment_by_hand(tmp_path):
    """Issue #29's bar. Learned row A (k_min 5): sampled success 96 and 100 against fixed H's 100 and 98:
    difference -1.0 with Welch's interval (variances 8 and 2 over 2 seeds each: se sqrt(5), df 25/17),
    which reaches 0; forced returns 4% and 8% (6.0 <= 10), mean calls 6.5 and 7.5 (7.0 within 5-10): it
    meets the bar. Row B: forced 30% and 40%: it does not. The units-alone line lists each unit's success."""
    from scipy import stats

    learned = {"horizon": 10, "k_min": 5, "forced_returns_pct": 5.0}
    curve = {"returns/switch_rate": [0.1, 0.12], "returns/mean_call_steps": [7, 7]}
    runs = {}
    for row, forced in (("route_a", (4.0, 8.0)), ("route_b", (30.0, 40.0))):
        for seed, (success, f, call) in enumerate(zip((96.0, 100.0), forced, (6.5, 7.5)), 1):
            name = f"{row}_s{seed}"
            runs[name] = _run(tmp_path, name, learned, {**curve, "returns/switch_rate": [0.1, 0.12 + 0.02 * (seed - 1)]})
            runs[f"eval_{name}"] = _eval(f"eval_{name}", name, {"method": "hard", "horizon": 10, "k_min": 5,
                                                                 "success_pct": success, "forced_return_pct": f,
                                                                 "call_duration_mean": call})
    for seed, success in ((1, 100.0), (2, 98.0)):
        name = f"route_fixed_s{seed}"
        runs[name] = _run(tmp_path, name, {"horizon": 10, "k_min": None, "forced_returns_pct": 100.0},
                          {"returns/mean_call_steps": [9.5, 9.5]})
        runs[f"eval_{name}"] = _eval(f"eval_{name}", name, {"method": "hard", "horizon": 10, "success_pct": success,
                                                             "forced_return_pct": 100.0, "call_duration_mean": 9.6})
    runs["alone_u1"] = SimpleNamespace(stage="evaluate", key="alone_u1".ljust(12, "0"), manifest={},
                                       metrics={"kind": "unit", "unit": 1, "env_id": "MiniGrid-KeyCorridorS3R1-v0",
                                                "success_pct": 96.0})
    md = _learned_returns(runs)
    half = stats.t.ppf(0.975, 25 / 17) * np.sqrt(5.0)
    bar = {line.split(" | ")[0]: line for line in md if line.count(" | ") == 11 and line.startswith("| route_")}
    assert bar["| route_a"] == (f"| route_a | MiniGrid-KeyCorridorS3R1-v0 | 98.0 ± 2.8 | 99.0 ± 1.4 | -1.0 "
                                f"[{-1 - half:+.1f}, {-1 + half:+.1f}] | yes | 6.0 | yes | 7.0 | yes | 0.130 ± 0.014 / "
                                f"0.200 | yes |")
    assert "| 35.0 | **no** | 7.0 | yes |" in bar["| route_b"] and bar["| route_b"].endswith("| **no** |")
    assert "Rows that meet the bar: route_a." in md
    assert any("KeyCorridorS3R1-v0 pool alone" in line and "unit 1 96%" in line for line in md)
