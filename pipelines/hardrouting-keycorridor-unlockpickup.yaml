description: >-
  Section 5.7 on the two MiniGrid tasks the issue names, KeyCorridorS3R3 (T_max 200) and UnlockPickup
  (T_max 500): hard routing (H=10, usage-threshold penalty) vs soft MoE vs soft top-2, trained end to end
  with PPO at the chapter's hyperparameters (Adam 3e-4, 2048 steps per update, minibatch 32, 4 epochs), over
  two pools each: the synthesis route's (the distilled graph's K specialists, each under a fresh router) and
  K=6 fresh units; 3 seeds; and Table 5.11's hard-routing ablations (H 5 and 20, lambda_ac 0, switching penalty
  0.05 over each synthesis pool; K 3 and 9 over fresh units), 3 seeds. The KeyCorridorS3R3 synthesis pool is pipelines/keycorridor.yaml's weak chain
  (the committed teacher of the paper's strength, zoo/keycorridor-s3r3-weak-seed0: the same nodes and configs,
  so the same keys as reports/keycorridor); the UnlockPickup pool is the same chain over the committed
  zoo/unlockpickup-seed0 teacher (pipelines/unlockpickup.yaml's teacher, rollouts and saliency configs).
  REDUCED BUDGET: 30,720 env steps per run (15 updates: the chapter's evaluation interval), so that the 36
  main runs fit one shared core in about an hour (the 36 ablation runs are hard routing's, the cheapest);
  the chapter's 1M is one --set away (scripts/campaign.sh routing runs it)
  (--set 'route_*.total_timesteps=1000000'). Final evaluation: 50 episodes per seed with sampled actions and
  routing decisions (the teachers' reference mode).
seed: 0
stages:
  # ---- KeyCorridorS3R3: pipelines/keycorridor.yaml's weak chain, unchanged ----
  teacher_weak:
    stage: teacher
    env_id: MiniGrid-KeyCorridorS3R3-v0
    t_max: 200
    architecture: cnn
    curriculum:
      - {env_id: MiniGrid-KeyCorridorS3R1-v0, steps: 400000}
      - {env_id: MiniGrid-KeyCorridorS3R2-v0, steps: 600000}
      - {env_id: MiniGrid-KeyCorridorS3R3-v0, steps: 32768}
    ent_coef: 0.01
    n_epochs: 4
    batch_size: 256
    load: zoo/keycorridor-s3r3-weak-seed0/teacher.zip
  rollouts_weak: {stage: rollouts, frames: 76000, inputs: {teacher: teacher_weak}}
  saliency_weak: {stage: saliency, norm: max, inputs: {teacher: teacher_weak, rollouts: rollouts_weak}}
  regimes_weak: {stage: regimes, feature: saliency, inputs: {rollouts: rollouts_weak, saliency: saliency_weak}}
  distill_weak: {stage: distill, inputs: {teacher: teacher_weak, rollouts: rollouts_weak, regimes: regimes_weak}}
  # ---- UnlockPickup: pipelines/unlockpickup.yaml's teacher (loaded from zoo/), then the same chain ----
  teacher_up:
    stage: teacher
    env_id: MiniGrid-UnlockPickup-v0
    t_max: 500
    architecture: cnn
    curriculum:
      - {env_id: MiniGrid-Unlock-v0, steps: 500000}
      - {env_id: MiniGrid-UnlockPickup-v0, steps: 2500000}
    ent_coef: 0.01
    n_epochs: 4
    batch_size: 256
    load: zoo/unlockpickup-seed0/teacher.zip
  rollouts_up: {stage: rollouts, frames: 76000, inputs: {teacher: teacher_up}}
  saliency_up: {stage: saliency, norm: max, inputs: {teacher: teacher_up, rollouts: rollouts_up}}
  regimes_up: {stage: regimes, feature: saliency, inputs: {rollouts: rollouts_up, saliency: saliency_up}}
  distill_up: {stage: distill, inputs: {teacher: teacher_up, rollouts: rollouts_up, regimes: regimes_up}}
  # ---- each synthesis pool under its own distilled router (the synthesis route's graph before any routing
  # training; evaluate_kc_distilled is pipelines/keycorridor.yaml's evaluate_weak_distilled, the same key) ----
  evaluate_kc_distilled: {stage: evaluate, inputs: {student: distill_weak, teacher: teacher_weak}}
  evaluate_up_distilled: {stage: evaluate, inputs: {student: distill_up, teacher: teacher_up}}
  # ---- Tables 5.8-5.10: three methods x two pools x 3 seeds, per task ----
  route_kc_pool: &route
    stage: route
    name: "route_kc_pool_{method}"
    matrix: {method: [hard, soft, topk], seed: [1, 2, 3]}
    inputs: {pool: distill_weak}
    env_id: MiniGrid-KeyCorridorS3R3-v0
    t_max: 200
    total_timesteps: 30720
    eval_every: 30720
    log_every: 1
  eval_kc_pool: &eval
    stage: route_evaluate
    name: "eval_kc_pool_{method}"
    matrix: {method: [hard, soft, topk], seed: [1, 2, 3]}
    inputs: {policy: route_kc_pool}
    episodes: 50
    mode: sampled
  route_kc_fresh: {<<: *route, name: "route_kc_fresh_{method}", inputs: {}}
  eval_kc_fresh: {<<: *eval, name: "eval_kc_fresh_{method}", inputs: {policy: route_kc_fresh}}
  route_up_pool: {<<: *route, name: "route_up_pool_{method}", inputs: {pool: distill_up}, env_id: MiniGrid-UnlockPickup-v0, t_max: 500}
  eval_up_pool: {<<: *eval, name: "eval_up_pool_{method}", inputs: {policy: route_up_pool}}
  route_up_fresh: {<<: *route, name: "route_up_fresh_{method}", inputs: {}, env_id: MiniGrid-UnlockPickup-v0, t_max: 500}
  eval_up_fresh: {<<: *eval, name: "eval_up_fresh_{method}", inputs: {policy: route_up_fresh}}
  # ---- Table 5.11 layout: hard-routing ablations, 3 seeds: H, lambda_ac and the switching penalty over each
  # synthesis pool, K over fresh units (K=6 is the main fresh row) ----
  route_kc_abl_h: {<<: *route, name: "route_kc_pool_hard_h{horizon}", matrix: {horizon: [5, 20], seed: [1, 2, 3]}, method: hard}
  eval_kc_abl_h: {<<: *eval, name: "eval_kc_pool_hard_h{horizon}", matrix: {horizon: [5, 20], seed: [1, 2, 3]}, inputs: {policy: route_kc_abl_h}}
  route_kc_abl_ac: {<<: *route, name: "route_kc_pool_hard_ac{usage_coef}", matrix: {usage_coef: [0.0], seed: [1, 2, 3]}, method: hard}
  eval_kc_abl_ac: {<<: *eval, name: "eval_kc_pool_hard_ac{usage_coef}", matrix: {usage_coef: [0.0], seed: [1, 2, 3]}, inputs: {policy: route_kc_abl_ac}}
  route_kc_abl_switch: {<<: *route, name: "route_kc_pool_hard_switch{switch_penalty}", matrix: {switch_penalty: [0.05], seed: [1, 2, 3]}, method: hard}
  eval_kc_abl_switch: {<<: *eval, name: "eval_kc_pool_hard_switch{switch_penalty}", matrix: {switch_penalty: [0.05], seed: [1, 2, 3]}, inputs: {policy: route_kc_abl_switch}}
  route_kc_abl_k: {<<: *route, name: "route_kc_fresh_hard_k{k}", matrix: {k: [3, 9], seed: [1, 2, 3]}, method: hard, inputs: {}}
  eval_kc_abl_k: {<<: *eval, name: "eval_kc_fresh_hard_k{k}", matrix: {k: [3, 9], seed: [1, 2, 3]}, inputs: {policy: route_kc_abl_k}}
  route_up_abl_h: {<<: *route, name: "route_up_pool_hard_h{horizon}", matrix: {horizon: [5, 20], seed: [1, 2, 3]}, method: hard,
                   inputs: {pool: distill_up}, env_id: MiniGrid-UnlockPickup-v0, t_max: 500}
  eval_up_abl_h: {<<: *eval, name: "eval_up_pool_hard_h{horizon}", matrix: {horizon: [5, 20], seed: [1, 2, 3]}, inputs: {policy: route_up_abl_h}}
  route_up_abl_ac: {<<: *route, name: "route_up_pool_hard_ac{usage_coef}", matrix: {usage_coef: [0.0], seed: [1, 2, 3]}, method: hard,
                    inputs: {pool: distill_up}, env_id: MiniGrid-UnlockPickup-v0, t_max: 500}
  eval_up_abl_ac: {<<: *eval, name: "eval_up_pool_hard_ac{usage_coef}", matrix: {usage_coef: [0.0], seed: [1, 2, 3]}, inputs: {policy: route_up_abl_ac}}
  route_up_abl_switch: {<<: *route, name: "route_up_pool_hard_switch{switch_penalty}", matrix: {switch_penalty: [0.05], seed: [1, 2, 3]},
                        method: hard, inputs: {pool: distill_up}, env_id: MiniGrid-UnlockPickup-v0, t_max: 500}
  eval_up_abl_switch: {<<: *eval, name: "eval_up_pool_hard_switch{switch_penalty}", matrix: {switch_penalty: [0.05], seed: [1, 2, 3]}, inputs: {policy: route_up_abl_switch}}
  route_up_abl_k: {<<: *route, name: "route_up_fresh_hard_k{k}", matrix: {k: [3, 9], seed: [1, 2, 3]}, method: hard, inputs: {},
                   env_id: MiniGrid-UnlockPickup-v0, t_max: 500}
  eval_up_abl_k: {<<: *eval, name: "eval_up_fresh_hard_k{k}", matrix: {k: [3, 9], seed: [1, 2, 3]}, inputs: {policy: route_up_abl_k}}
report:
  replication:
    section: "5.7"
    # the chapter's budget (1M env steps per run, Table 5.2); the file's own 30,720 is the reduced one
    budgets: ["route_*.total_timesteps=1000000"]
    claims:
      - {claim: "KeyCorridorS3R3, synthesis pool: hard routing's return as a share of soft MoE's", kind: ratio, paper: 94.3, paper_text: "94.3% (Conclusion; Table 5.8 over its envs)", rows: ["route:eval_kc_pool_hard", "route:eval_kc_pool_soft"]}
      - {claim: "KeyCorridorS3R3, K=6 fresh units: hard routing's return as a share of soft MoE's", kind: ratio, paper: 94.3, paper_text: "94.3% (Conclusion; Table 5.8 over its envs)", rows: ["route:eval_kc_fresh_hard", "route:eval_kc_fresh_soft"]}
      - {claim: "UnlockPickup, synthesis pool: hard routing's return as a share of soft MoE's", kind: ratio, paper: 94.3, paper_text: "94.3% (Conclusion; Table 5.8 over its envs)", rows: ["route:eval_up_pool_hard", "route:eval_up_pool_soft"]}
      - {claim: "UnlockPickup, K=6 fresh units: hard routing's return as a share of soft MoE's", kind: ratio, paper: 94.3, paper_text: "94.3% (Conclusion; Table 5.8 over its envs)", rows: ["route:eval_up_fresh_hard", "route:eval_up_fresh_soft"]}
      - {claim: "KeyCorridorS3R3, synthesis pool: lambda_ac=0 keeps this share of the default's return", kind: ratio, paper: 77.0, paper_text: "77% (degrades performance by 23%, Table 5.11)", rows: ["route:eval_kc_pool_hard_ac0p0", "route:eval_kc_pool_hard"]}
      - {claim: "KeyCorridorS3R3, synthesis pool: lambda_ac=0's usage entropy collapses", kind: level, paper: 0.34, paper_text: "0.34 ± 0.21 (Table 5.11)", rows: ["route:eval_kc_pool_hard_ac0p0:usage_entropy"]}
      - {claim: "UnlockPickup, synthesis pool: lambda_ac=0 keeps this share of the default's return", kind: ratio, paper: 77.0, paper_text: "77% (degrades performance by 23%, Table 5.11)", rows: ["route:eval_up_pool_hard_ac0p0", "route:eval_up_pool_hard"]}
      - {claim: "UnlockPickup, synthesis pool: lambda_ac=0's usage entropy collapses", kind: level, paper: 0.34, paper_text: "0.34 ± 0.21 (Table 5.11)", rows: ["route:eval_up_pool_hard_ac0p0:usage_entropy"]}
      - {claim: "KeyCorridorS3R3, fresh units: K=6 returns more than K=3", kind: direction, paper: 1, paper_text: "79.4 vs 74.2 (Table 5.11)", rows: ["route:eval_kc_fresh_hard", "route:eval_kc_fresh_hard_k3"]}
      - {claim: "KeyCorridorS3R3, fresh units: K=9 returns less than K=6 (diminishing returns)", kind: direction, paper: -1, paper_text: "76.8 vs 79.4 (Table 5.11)", rows: ["route:eval_kc_fresh_hard_k9", "route:eval_kc_fresh_hard"]}
      - {claim: "UnlockPickup, fresh units: K=6 returns more than K=3", kind: direction, paper: 1, paper_text: "79.4 vs 74.2 (Table 5.11)", rows: ["route:eval_up_fresh_hard", "route:eval_up_fresh_hard_k3"]}
      - {claim: "UnlockPickup, fresh units: K=9 returns less than K=6 (diminishing returns)", kind: direction, paper: -1, paper_text: "76.8 vs 79.4 (Table 5.11)", rows: ["route:eval_up_fresh_hard_k9", "route:eval_up_fresh_hard"]}
      - {claim: "KeyCorridorS3R3, synthesis pool: H=10 returns more than H=5", kind: direction, paper: 1, paper_text: "68.1 vs 65.3 (Table 5.11)", rows: ["route:eval_kc_pool_hard", "route:eval_kc_pool_hard_h5"]}
      - {claim: "KeyCorridorS3R3, synthesis pool: H=10 returns more than H=20", kind: direction, paper: 1, paper_text: "68.1 vs 63.7 (Table 5.11)", rows: ["route:eval_kc_pool_hard", "route:eval_kc_pool_hard_h20"]}
      - {claim: "UnlockPickup, synthesis pool: H=10 returns more than H=5", kind: direction, paper: 1, paper_text: "68.1 vs 65.3 (Table 5.11)", rows: ["route:eval_up_pool_hard", "route:eval_up_pool_hard_h5"]}
      - {claim: "UnlockPickup, synthesis pool: H=10 returns more than H=20", kind: direction, paper: 1, paper_text: "68.1 vs 63.7 (Table 5.11)", rows: ["route:eval_up_pool_hard", "route:eval_up_pool_hard_h20"]}
  notes:
    - >-
      Each synthesis pool keeps its K (the silhouette's pick), so its soft MoE forwards K experts per step; the
      fresh pools have K=6. Each pool under its own distilled router, before any routing training, is the
      row evaluate_kc_distilled or evaluate_up_distilled (200 episodes, sampled; the first is
      reports/keycorridor's evaluate_weak_distilled).
    - >-
      The KeyCorridorS3R3 synthesis pool has K=2 (the silhouette's pick for the weak teacher's regimes), so its soft
      top-2 mixes both units at every step: it is the soft MoE, and with the same seeds its rows equal the soft MoE's
      to the last digit.
