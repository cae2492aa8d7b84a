# The chapter's numbers (paper/policy-graphs-chapter.txt, Section 5.6), quoted as the chapter
# writes them: by table, then env, then row. `synth report` prints a table's entry for an env
# only beside runs on that env (synth.report.paper.paper_entry); nothing here is computed.
#
# Each table: `source` (where in the chapter), `columns` (the row fields, in print order) and
# one entry per env id with `rows` (label -> field -> text) and/or `note` (the chapter's prose).

teacher:
  source: Section 5.6, Experimental design (teacher reference) and Table 5.2 (budgets)
  columns: [success_pct, episodes, budget, t_max]
  envs:
    MiniGrid-KeyCorridorS3R3-v0:
      rows:
        teacher: {success_pct: "21.5", episodes: "200", budget: "3M", t_max: "200"}
    MiniGrid-FourRooms-v0:
      rows:
        teacher: {success_pct: "—", episodes: "—", budget: "1M", t_max: "300"}
    MiniGrid-UnlockPickup-v0:
      rows:
        teacher: {success_pct: "—", episodes: "—", budget: "3M", t_max: "500"}
    MiniGrid-MemoryS13-v0:
      rows:
        teacher: {success_pct: "—", episodes: "—", budget: "1.5M", t_max: "200"}
      note: the teacher is a memoryless MLP operating near chance

masking:
  source: Section 5.6, Results (masking paragraph); top 20% salient vs random 20%
  columns: [unmasked, top, random]
  envs:
    MiniGrid-FourRooms-v0:
      rows:
        success_pct: {unmasked: "mid-fifties", top: "4", random: "~39"}
    MiniGrid-MemoryS13-v0:
      rows:
        success_pct: {unmasked: "—", top: "0", random: "~53"}
    MiniGrid-KeyCorridorS3R3-v0:
      note: both masking strategies are highly destructive
    MiniGrid-UnlockPickup-v0:
      note: both masking strategies are highly destructive

"5.3":
  source: Table 5.3, regimes of the silhouette-selected graph
  columns: [share_pct, frames, silhouette, interpretation]
  envs:
    MiniGrid-KeyCorridorS3R3-v0:
      rows:
        "1": {share_pct: "10.4", frames: "7980", silhouette: "0.295", interpretation: Explore / room entry}
        "2": {share_pct: "50.8", frames: "38833", silhouette: "0.295", interpretation: Navigate to goal}
        "3": {share_pct: "11.0", frames: "8398", silhouette: "0.295", interpretation: Search near key}
        "4": {share_pct: "24.7", frames: "18866", silhouette: "0.295", interpretation: Corridor navigation}
        "5": {share_pct: "3.0", frames: "2293", silhouette: "0.295", interpretation: Pick up key}
      note: K=5 selected by silhouette

"5.4":
  source: Table 5.4, KeyCorridorS3R3 (mean ± std over the chapter's seeds where it gives one)
  columns: [return, sr_pct, entropy, collapse]
  envs:
    MiniGrid-KeyCorridorS3R3-v0:
      rows:
        Teacher (reference): {return: "0.190", sr_pct: "21.5", entropy: "—", collapse: "—"}
        Saliency graph (ours): {return: "0.248 ± 0.062", sr_pct: "28.5 ± 7.4", entropy: "0.240", collapse: "0.31"}
        Random decomposition: {return: "0.162 ± 0.001", sr_pct: "18.5 ± 0.0", entropy: "0.338", collapse: "0.16"}
        Raw observation clustering: {return: "0.162 ± 0.018", sr_pct: "17.0 ± 1.8", entropy: "0.279", collapse: "0.28"}
        Hidden-state clustering: {return: "0.147 ± 0.039", sr_pct: "16.8 ± 3.7", entropy: "0.323", collapse: "0.14"}
        No temporal smoothing: {return: "0.055 ± 0.028", sr_pct: "7.0 ± 3.4", entropy: "0.216", collapse: "0.38"}
        Monolithic (std. HP): {return: "0.000", sr_pct: "0.0", entropy: "—", collapse: "—"}
        Monolithic (teacher HP): {return: "0.000", sr_pct: "0.0", entropy: "—", collapse: "—"}

"5.5":
  source: Table 5.5, KeyCorridorS3R3 ablations (the H sweep is on the K=5 graph, the K sweep at H=10)
  columns: [return, sr_pct, collapse]
  envs:
    MiniGrid-KeyCorridorS3R3-v0:
      rows:
        H=1: {return: "0.213", sr_pct: "24.0", collapse: "0.54"}
        H=5: {return: "0.277", sr_pct: "31.5", collapse: "0.60"}
        H=10: {return: "0.273", sr_pct: "31.0", collapse: "0.44"}
        H=20: {return: "0.267", sr_pct: "30.5", collapse: "0.50"}
        H=50: {return: "0.270", sr_pct: "31.5", collapse: "0.56"}
        K=2: {return: "0.473 ± 0.031", sr_pct: "54.2 ± 3.4", collapse: "0.39"}
        K=3: {return: "0.324 ± 0.009", sr_pct: "37.0 ± 1.0", collapse: "0.41"}
        K=4: {return: "0.273 ± 0.054", sr_pct: "31.3 ± 6.3", collapse: "0.32"}
        K=5: {return: "0.248 ± 0.062", sr_pct: "28.5 ± 7.4", collapse: "0.31"}
        K=6: {return: "0.227", sr_pct: "26.0", collapse: "0.31"}
        HMM segmentation (K=2, H=10): {return: "0.398 ± 0.038", sr_pct: "45.7 ± 4.3", collapse: "—"}

# ---- Section 5.7, hard routing over specialists (ViZDoom and Procgen, K=6, H=10, 1M steps, 3 seeds) ----
# Tables 5.9 and 5.11 are over the chapter's envs together, not per env: they sit under the pseudo-env `any`.
"5.8":
  source: Table 5.8, performance per env (ViZDoom score, Procgen normalised return), mean ± std over 3 seeds
  columns: [soft, topk, hard]
  envs:
    synth/VizdoomBasic-v0: {rows: {performance: {soft: "98.2 ± 1.4", topk: "97.8 ± 1.1", hard: "96.5 ± 0.8"}}}
    synth/VizdoomDeadlyCorridor-v0: {rows: {performance: {soft: "72.3 ± 18.7", topk: "71.4 ± 14.2", hard: "68.1 ± 9.3"}}}
    synth/VizdoomHealthGathering-v0: {rows: {performance: {soft: "84.6 ± 12.3", topk: "83.1 ± 9.8", hard: "79.4 ± 7.1"}}}
    synth/VizdoomDefendTheCenter-v0: {rows: {performance: {soft: "58.9 ± 21.4", topk: "55.2 ± 18.9", hard: "52.7 ± 11.6"}}}
    synth/ProcgenHeist-v0: {rows: {performance: {soft: "6.8 ± 1.9", topk: "6.5 ± 1.6", hard: "6.2 ± 1.2"}}}
    synth/ProcgenCoinrun-v0: {rows: {performance: {soft: "8.7 ± 2.1", topk: "8.5 ± 1.8", hard: "8.3 ± 1.3"}}}
    any:
      rows: {mean relative performance: {soft: "100.0%", topk: "96.8%", hard: "94.3%"}}
      note: mean std over envs 13.0 (soft), 10.6 (top-2), 7.2 (hard); expert FP per step 6.0 (soft) vs 1.0 (hard)

"5.9":
  source: Table 5.9, compute per env step (K=6, H=10)
  columns: [expert_fp, router_fp, total_fp, params_m]
  envs:
    any:
      rows:
        soft: {expert_fp: "6.00", router_fp: "1.00", total_fp: "7.00", params_m: "74.2"}
        topk: {expert_fp: "2.00", router_fp: "1.00", total_fp: "3.00", params_m: "74.2"}
        hard: {expert_fp: "1.00", router_fp: "0.10", total_fp: "1.10", params_m: "74.2"}

"5.10":
  source: Table 5.10, routing behaviour of hard routing (K=6, H=10)
  columns: [usage_entropy, switch_rate, call_duration, forced_pct]
  envs:
    synth/VizdoomBasic-v0: {rows: {hard: {usage_entropy: "0.72 ± 0.09", switch_rate: "0.096", call_duration: "10.4 ± 1.2", forced_pct: "4.2"}}}
    synth/VizdoomDeadlyCorridor-v0: {rows: {hard: {usage_entropy: "0.94 ± 0.18", switch_rate: "0.092", call_duration: "10.9 ± 1.8", forced_pct: "8.7"}}}
    synth/VizdoomHealthGathering-v0: {rows: {hard: {usage_entropy: "0.89 ± 0.12", switch_rate: "0.095", call_duration: "10.5 ± 1.4", forced_pct: "5.3"}}}
    synth/VizdoomDefendTheCenter-v0: {rows: {hard: {usage_entropy: "0.91 ± 0.21", switch_rate: "0.091", call_duration: "11.0 ± 2.1", forced_pct: "9.1"}}}
    synth/ProcgenHeist-v0: {rows: {hard: {usage_entropy: "0.83 ± 0.15", switch_rate: "0.098", call_duration: "10.2 ± 1.3", forced_pct: "2.8"}}}
    synth/ProcgenCoinrun-v0: {rows: {hard: {usage_entropy: "0.79 ± 0.11", switch_rate: "0.097", call_duration: "10.3 ± 1.1", forced_pct: "3.4"}}}
    any:
      rows: {hard (mean): {usage_entropy: "0.85", switch_rate: "0.095", call_duration: "10.6", forced_pct: "5.6"}}
      note: soft MoE usage entropy 1.21 ± 0.09 (uniform over K=6 is log 6 = 1.79)

"5.11":
  source: Table 5.11, ablations (the chapter names no env; its H=10 row equals Deadly Corridor's hard row of Table 5.8, its K=6 row Health Gathering's)
  columns: [return, std, usage_entropy]
  envs:
    any:
      rows:
        H=5: {return: "65.3", std: "14.8", usage_entropy: "1.02"}
        H=10: {return: "68.1", std: "9.3", usage_entropy: "0.94"}
        H=20: {return: "63.7", std: "8.1", usage_entropy: "0.89"}
        K=3: {return: "74.2", std: "8.9", usage_entropy: "0.61"}
        K=6: {return: "79.4", std: "7.1", usage_entropy: "0.89"}
        K=9: {return: "76.8", std: "9.4", usage_entropy: "1.15"}
        λ_ac=0: {return: "23% lower", std: "—", usage_entropy: "0.34 ± 0.21"}
      note: the chapter gives no rows for the switching penalty or for top-k vs full beyond Table 5.8
