description: >-
  Replication study of the synthesis route (Section 5.6, issue 16) at the chapter's budgets. KeyCorridorS3R3
  with full-pipeline seeds 0-2 (teacher, rollouts, saliency, regimes, distillation, fine-tuning all seeded
  per seed) in two conditions: a teacher of the paper's strength (the recipe stopped by a written rule at
  the chapter's 21.5%) and the strong teacher (the whole 3M recipe); Table 5.4 rows fine-tuned 1M and
  distilled only, greedy and sampled; load-balancing rows chosen on validation episodes; Table 5.5 at 1M on
  the silhouette-selected and a forced K=5 graph, HMM at K=2 and K=5; the teacher "as the chapter words
  it" (3M on S3R3, no curriculum, SB3 defaults, one setting changed at a time); FourRooms, UnlockPickup
  (+ HMM) and MemoryS13 chains (Table 5.2 budgets); masking with "unseen" codes and with 0 on all four
  envs. Every router is the shared-encoder router; monolithic students are matched to the pool and to
  pool + router. `synth report -p replication` writes the verdict table (REPLICATION.md).
# Conventions: `_p` nodes are the paper-strength condition, `_x` the strong teacher, `_w*` the wording
# ablation, `_fr` / `_up` / `_mem` the auxiliary envs. `matrix: {seed: [0, 1, 2]}` seeds a whole chain:
# each node reads its inputs at the same seed. The KeyCorridorS3R3 chains run full-pipeline seeds 0, 1 and 3:
# teacher seed 2 of the chapter's recipe never found a reward (validation and training return 0 through all 3M
# steps, 0.5% over 200 episodes at the end: campaign-replication-1), so it cannot stand for a teacher of the
# paper's strength, and the rule "a seed whose teacher never reaches the reference is replaced by the next seed"
# took seed 3; teacher_p_s2 stays, the evidence of the recipe's failure rate. Reduced budgets for 2 cores are `--set` globs over these
# nodes (the report prints them and costs every row not run at the budgets written here).
seed: 0
stages:
  # ================= KeyCorridorS3R3, teacher of the paper's strength (condition p) =================
  teacher_p: &recipe
    stage: teacher
    matrix: {seed: [0, 1, 2, 3]}
    env_id: MiniGrid-KeyCorridorS3R3-v0
    t_max: 200
    architecture: cnn
    curriculum:
      - {env_id: MiniGrid-KeyCorridorS3R1-v0, steps: 400000}
      - {env_id: MiniGrid-KeyCorridorS3R2-v0, steps: 600000}
      - {env_id: MiniGrid-KeyCorridorS3R3-v0, steps: 2000000}
    ent_coef: 0.01
    n_epochs: 4
    batch_size: 256
    # the stopping rule: the first validation on S3R3 (40 sampled episodes, every 16,384 steps = one PPO
    # update) whose success reaches the chapter's teacher reference, 21.5%, freezes that checkpoint
    stop_at_success: 0.215
    validate_every: 16384
  rollouts_p: {stage: rollouts, matrix: {seed: [0, 1, 3]}, frames: 76000, inputs: {teacher: teacher_p}}
  saliency_p: {stage: saliency, matrix: {seed: [0, 1, 3]}, norm: max, inputs: {teacher: teacher_p, rollouts: rollouts_p}}
  masking_p: {stage: masking, matrix: {mask_value: [unseen, 0], seed: [0, 1, 3]}, fraction: 0.2, episodes: 200,
              inputs: {teacher: teacher_p, saliency: saliency_p}}
  regimes_p: {stage: regimes, matrix: {seed: [0, 1, 3]}, feature: saliency, inputs: &p_data {rollouts: rollouts_p, saliency: saliency_p}}
  regimes_p_features: {stage: regimes, name: "regimes_p_{feature}", matrix: {feature: [random, raw, hidden], seed: [0, 1, 3]},
                       match_k: true, inputs: {<<: *p_data, reference: regimes_p}}
  regimes_p_nosmooth: {stage: regimes, matrix: {seed: [0, 1, 3]}, feature: saliency, smoothing: false, match_k: true,
                       inputs: {<<: *p_data, reference: regimes_p}}
  regimes_p_hmm: {stage: regimes, name: "regimes_p_hmm_k{k}", matrix: {k: [2, 5], seed: [0, 1, 3]}, feature: raw, method: hmm, inputs: *p_data}
  regimes_p_ks: {stage: regimes, name: "regimes_p_k{k}", matrix: {k: [2, 3, 4, 5, 6], seed: [0, 1, 3]}, feature: saliency, inputs: *p_data}
  # ---- students: every router is the shared-encoder router (a 2-layer MLP on the teacher's frozen encoder) ----
  distill_p: &distill {stage: distill, matrix: {seed: [0, 1, 3]}, router_encoder: shared,
                       inputs: &p_chain {teacher: teacher_p, rollouts: rollouts_p, regimes: regimes_p}}
  distill_p_own: {<<: *distill, router_encoder: own}   # the router with its own conv encoder (the earlier students)
  distill_p_features: {<<: *distill, name: "distill_p_{feature}", matrix: {feature: [random, raw, hidden], seed: [0, 1, 3]},
                       inputs: {<<: *p_chain, regimes: regimes_p_features}}
  distill_p_nosmooth: {<<: *distill, inputs: {<<: *p_chain, regimes: regimes_p_nosmooth}}
  distill_p_hmm: {<<: *distill, name: "distill_p_hmm_k{k}", matrix: {k: [2, 5], seed: [0, 1, 3]}, inputs: {<<: *p_chain, regimes: regimes_p_hmm}}
  distill_p_ks: {<<: *distill, name: "distill_p_k{k}", matrix: {k: [2, 3, 4, 5, 6], seed: [0, 1, 3]}, inputs: {<<: *p_chain, regimes: regimes_p_ks}}
  monolithic_p: {stage: monolithic, matrix: {seed: [0, 1, 3]}, match: pool, inputs: *p_chain}
  monolithic_p_pr: {stage: monolithic, matrix: {seed: [0, 1, 3]}, match: pool_router, router_encoder: shared, inputs: *p_chain}
  # ---- fine-tuning at the chapter's 1M steps; the graph's load-balancing coefficient over {0, 0.01, 0.1} ----
  finetune_p_bal: &ft {stage: finetune, name: "finetune_p_bal{balance_coef}", matrix: {balance_coef: [0.0, 0.01, 0.1], seed: [0, 1, 3]},
                       total_timesteps: 1000000, inputs: &p_graph {student: distill_p, teacher: teacher_p}}
  finetune_p_own: {<<: *ft, name: null, matrix: {seed: [0, 1, 3]}, inputs: {student: distill_p_own, teacher: teacher_p}}
  finetune_p_features: {<<: *ft, name: "finetune_p_{feature}", matrix: {feature: [random, raw, hidden], seed: [0, 1, 3]},
                        inputs: {student: distill_p_features, teacher: teacher_p}}
  finetune_p_nosmooth: {<<: *ft, name: null, matrix: {seed: [0, 1, 3]}, inputs: {student: distill_p_nosmooth, teacher: teacher_p}}
  finetune_p_mono: &mono {<<: *ft, name: null, matrix: {seed: [0, 1, 3]}, student: monolithic, inputs: {student: monolithic_p, teacher: teacher_p}}
  finetune_p_mono_pr: {<<: *mono, inputs: {student: monolithic_p_pr, teacher: teacher_p}}
  finetune_p_mono_teacher:   # the teacher's PPO settings (lr 3e-4, 2048 steps per env, batch 256, 4 epochs, ent 0.01)
    {<<: *mono, inputs: {student: monolithic_p_pr, teacher: teacher_p}, learning_rate: 0.0003, n_steps: 2048, batch_size: 256,
     n_epochs: 4, ent_coef: 0.01, imitation_coef: 0.0, balance_coef: 0.0}
  finetune_p_hs: {<<: *ft, name: "finetune_p_h{horizon}", matrix: {horizon: [1, 5, 10, 20, 50], seed: [0, 1, 3]}, inputs: *p_graph}
  finetune_p_k5_hs: {<<: *ft, name: "finetune_p_k5_h{horizon}", matrix: {k: [5], horizon: [1, 5, 10, 20, 50], seed: [0, 1, 3]},
                     inputs: {student: distill_p_ks, teacher: teacher_p}}
  finetune_p_ks: {<<: *ft, name: "finetune_p_k{k}", matrix: {k: [2, 3, 4, 5, 6], seed: [0, 1, 3]}, inputs: {student: distill_p_ks, teacher: teacher_p}}
  finetune_p_hmm: {<<: *ft, name: "finetune_p_hmm_k{k}", matrix: {k: [2, 5], seed: [0, 1, 3]}, inputs: {student: distill_p_hmm, teacher: teacher_p}}
  # ---- evaluation: 200 test episodes per seed, sampled and greedy; validation episodes only to choose ----
  evaluate_p_bal: &ev {stage: evaluate, name: "evaluate_p_bal{balance_coef}", matrix: {balance_coef: [0.0, 0.01, 0.1], seed: [0, 1, 3]},
                       episodes: 200, inputs: {student: finetune_p_bal, teacher: teacher_p}}
  validate_p_bal: {<<: *ev, name: "validate_p_bal{balance_coef}", split: validation, strip_frames: 0}
  evaluate_p_own: {<<: *ev, name: null, matrix: {seed: [0, 1, 3]}, inputs: {student: finetune_p_own, teacher: teacher_p}}
  evaluate_p_features: {<<: *ev, name: "evaluate_p_{feature}", matrix: {feature: [random, raw, hidden], seed: [0, 1, 3]},
                        inputs: {student: finetune_p_features, teacher: teacher_p}}
  evaluate_p_nosmooth: {<<: *ev, name: null, matrix: {seed: [0, 1, 3]}, inputs: {student: finetune_p_nosmooth, teacher: teacher_p}}
  evaluate_p_mono: {<<: *ev, name: null, matrix: {seed: [0, 1, 3]}, inputs: {student: finetune_p_mono, teacher: teacher_p}}
  evaluate_p_mono_pr: {<<: *ev, name: null, matrix: {seed: [0, 1, 3]}, inputs: {student: finetune_p_mono_pr, teacher: teacher_p}}
  evaluate_p_mono_teacher: {<<: *ev, name: null, matrix: {seed: [0, 1, 3]}, inputs: {student: finetune_p_mono_teacher, teacher: teacher_p}}
  evaluate_p_hs: {<<: *ev, name: "evaluate_p_h{horizon}", matrix: {horizon: [1, 5, 10, 20, 50], seed: [0, 1, 3]}, inputs: {student: finetune_p_hs, teacher: teacher_p}}
  evaluate_p_k5_hs: {<<: *ev, name: "evaluate_p_k5_h{horizon}", matrix: {k: [5], horizon: [1, 5, 10, 20, 50], seed: [0, 1, 3]},
                     inputs: {student: finetune_p_k5_hs, teacher: teacher_p}}
  evaluate_p_ks: {<<: *ev, name: "evaluate_p_k{k}", matrix: {k: [2, 3, 4, 5, 6], seed: [0, 1, 3]}, inputs: {student: finetune_p_ks, teacher: teacher_p}}
  evaluate_p_hmm: {<<: *ev, name: "evaluate_p_hmm_k{k}", matrix: {k: [2, 5], seed: [0, 1, 3]}, inputs: {student: finetune_p_hmm, teacher: teacher_p}}
  # distilled only (no fine-tuning): every Table 5.4 row
  evaluate_p_graph_distilled: {<<: *ev, name: null, matrix: {seed: [0, 1, 3]}, inputs: {student: distill_p, teacher: teacher_p}}
  evaluate_p_features_distilled: {<<: *ev, name: "evaluate_p_{feature}_distilled", matrix: {feature: [random, raw, hidden], seed: [0, 1, 3]},
                                  inputs: {student: distill_p_features, teacher: teacher_p}}
  evaluate_p_nosmooth_distilled: {<<: *ev, name: null, matrix: {seed: [0, 1, 3]}, inputs: {student: distill_p_nosmooth, teacher: teacher_p}}
  evaluate_p_mono_distilled: {<<: *ev, name: null, matrix: {seed: [0, 1, 3]}, inputs: {student: monolithic_p, teacher: teacher_p}}
  evaluate_p_mono_pr_distilled: {<<: *ev, name: null, matrix: {seed: [0, 1, 3]}, inputs: {student: monolithic_p_pr, teacher: teacher_p}}

  # ================= KeyCorridorS3R3, strong teacher (condition x): the whole 3M recipe =================
  teacher_x: {<<: *recipe, matrix: {seed: [0, 1, 3]}, stop_at_success: null, validate_every: 100000}
  rollouts_x: {stage: rollouts, matrix: {seed: [0, 1, 3]}, frames: 76000, inputs: {teacher: teacher_x}}
  saliency_x: {stage: saliency, matrix: {seed: [0, 1, 3]}, norm: max, inputs: {teacher: teacher_x, rollouts: rollouts_x}}
  masking_x: {stage: masking, matrix: {mask_value: [unseen, 0], seed: [0, 1, 3]}, fraction: 0.2, episodes: 200,
              inputs: {teacher: teacher_x, saliency: saliency_x}}
  regimes_x: {stage: regimes, matrix: {seed: [0, 1, 3]}, feature: saliency, inputs: &x_data {rollouts: rollouts_x, saliency: saliency_x}}
  regimes_x_features: {stage: regimes, name: "regimes_x_{feature}", matrix: {feature: [random, raw, hidden], seed: [0, 1, 3]},
                       match_k: true, inputs: {<<: *x_data, reference: regimes_x}}
  regimes_x_nosmooth: {stage: regimes, matrix: {seed: [0, 1, 3]}, feature: saliency, smoothing: false, match_k: true,
                       inputs: {<<: *x_data, reference: regimes_x}}
  distill_x: {<<: *distill, inputs: &x_chain {teacher: teacher_x, rollouts: rollouts_x, regimes: regimes_x}}
  distill_x_features: {<<: *distill, name: "distill_x_{feature}", matrix: {feature: [random, raw, hidden], seed: [0, 1, 3]},
                       inputs: {<<: *x_chain, regimes: regimes_x_features}}
  distill_x_nosmooth: {<<: *distill, inputs: {<<: *x_chain, regimes: regimes_x_nosmooth}}
  monolithic_x_pr: {stage: monolithic, matrix: {seed: [0, 1, 3]}, match: pool_router, router_encoder: shared, inputs: *x_chain}
  finetune_x: {<<: *ft, name: null, matrix: {seed: [0, 1, 3]}, inputs: {student: distill_x, teacher: teacher_x}}
  finetune_x_features: {<<: *ft, name: "finetune_x_{feature}", matrix: {feature: [random, raw, hidden], seed: [0, 1, 3]},
                        inputs: {student: distill_x_features, teacher: teacher_x}}
  finetune_x_nosmooth: {<<: *ft, name: null, matrix: {seed: [0, 1, 3]}, inputs: {student: distill_x_nosmooth, teacher: teacher_x}}
  finetune_x_mono_pr: {<<: *mono, inputs: {student: monolithic_x_pr, teacher: teacher_x}}
  evaluate_x: {<<: *ev, name: null, matrix: {seed: [0, 1, 3]}, inputs: {student: finetune_x, teacher: teacher_x}}
  evaluate_x_features: {<<: *ev, name: "evaluate_x_{feature}", matrix: {feature: [random, raw, hidden], seed: [0, 1, 3]},
                        inputs: {student: finetune_x_features, teacher: teacher_x}}
  evaluate_x_nosmooth: {<<: *ev, name: null, matrix: {seed: [0, 1, 3]}, inputs: {student: finetune_x_nosmooth, teacher: teacher_x}}
  evaluate_x_mono_pr: {<<: *ev, name: null, matrix: {seed: [0, 1, 3]}, inputs: {student: finetune_x_mono_pr, teacher: teacher_x}}
  evaluate_x_graph_distilled: {<<: *ev, name: null, matrix: {seed: [0, 1, 3]}, inputs: {student: distill_x, teacher: teacher_x}}
  evaluate_x_mono_pr_distilled: {<<: *ev, name: null, matrix: {seed: [0, 1, 3]}, inputs: {student: monolithic_x_pr, teacher: teacher_x}}

  # ================= the teacher "as the chapter words it": 3M on S3R3, no curriculum, SB3 defaults =================
  # SB3's PPO defaults with the paper's CNN (lr 3e-4, 2048 steps per env, batch 64, 10 epochs, ent 0), 8 envs;
  # each ablation changes one setting. Validation success and the 200-episode references are the evidence.
  teacher_w_defaults: &wording {<<: *recipe, matrix: {seed: [0]}, stop_at_success: null, validate_every: 100000,
                                curriculum: [{env_id: MiniGrid-KeyCorridorS3R3-v0, steps: 3000000}], ent_coef: 0.0, n_epochs: 10, batch_size: 64}
  teacher_w_ent: {<<: *wording, ent_coef: 0.01}
  teacher_w_epochs: {<<: *wording, n_epochs: 4}
  teacher_w_batch: {<<: *wording, batch_size: 256}
  teacher_w_curriculum: {<<: *wording, curriculum: [{env_id: MiniGrid-KeyCorridorS3R1-v0, steps: 400000},
    {env_id: MiniGrid-KeyCorridorS3R2-v0, steps: 600000}, {env_id: MiniGrid-KeyCorridorS3R3-v0, steps: 2000000}]}

  # ================= auxiliary environments (Table 5.2): zoo teachers at the chapter's budgets =================
  # each zoo teacher is a committed `teacher` run at Table 5.2's budget (zoo/*/manifest.json)
  teacher_fr: {stage: teacher, env_id: MiniGrid-FourRooms-v0, t_max: 300, load: zoo/fourrooms-seed0/teacher.zip}
  teacher_up: {stage: teacher, env_id: MiniGrid-UnlockPickup-v0, t_max: 500, load: zoo/unlockpickup-seed0/teacher.zip}
  teacher_mem: {stage: teacher, env_id: MiniGrid-MemoryS13-v0, t_max: 200, architecture: mlp, load: zoo/memory-s13-seed0/teacher.zip}
  rollouts_fr: {stage: rollouts, frames: 76000, inputs: {teacher: teacher_fr}}
  rollouts_up: {stage: rollouts, frames: 76000, inputs: {teacher: teacher_up}}
  rollouts_mem: {stage: rollouts, frames: 76000, inputs: {teacher: teacher_mem}}
  saliency_fr: {stage: saliency, norm: max, inputs: {teacher: teacher_fr, rollouts: rollouts_fr}}
  saliency_up: {stage: saliency, norm: max, inputs: {teacher: teacher_up, rollouts: rollouts_up}}
  saliency_mem: {stage: saliency, norm: max, inputs: {teacher: teacher_mem, rollouts: rollouts_mem}}
  masking_fr: {stage: masking, matrix: {mask_value: [unseen, 0]}, fraction: 0.2, episodes: 200, inputs: {teacher: teacher_fr, saliency: saliency_fr}}
  masking_up: {stage: masking, matrix: {mask_value: [unseen, 0]}, fraction: 0.2, episodes: 200, inputs: {teacher: teacher_up, saliency: saliency_up}}
  masking_mem: {stage: masking, matrix: {mask_value: [unseen, 0]}, fraction: 0.2, episodes: 200, inputs: {teacher: teacher_mem, saliency: saliency_mem}}
  regimes_fr: {stage: regimes, feature: saliency, k: 2, inputs: {rollouts: rollouts_fr, saliency: saliency_fr}}
  regimes_fr_features: {stage: regimes, name: "regimes_fr_{feature}", matrix: {feature: [raw, hidden]}, k: 2, inputs: {rollouts: rollouts_fr, saliency: saliency_fr}}
  regimes_up: {stage: regimes, feature: saliency, k: 2, inputs: {rollouts: rollouts_up, saliency: saliency_up}}
  regimes_up_hmm: {stage: regimes, feature: raw, method: hmm, k: 2, inputs: {rollouts: rollouts_up, saliency: saliency_up}}
  regimes_mem: {stage: regimes, feature: saliency, k: 2, inputs: {rollouts: rollouts_mem, saliency: saliency_mem}}
  distill_fr: {<<: *distill, matrix: {seed: [0, 1, 2]}, inputs: {teacher: teacher_fr, rollouts: rollouts_fr, regimes: regimes_fr}}
  distill_fr_features: {<<: *distill, name: "distill_fr_{feature}", matrix: {feature: [raw, hidden], seed: [0, 1, 2]},
                        inputs: {teacher: teacher_fr, rollouts: rollouts_fr, regimes: regimes_fr_features}}
  distill_up: {<<: *distill, matrix: {seed: [0, 1, 2]}, inputs: {teacher: teacher_up, rollouts: rollouts_up, regimes: regimes_up}}
  distill_up_hmm: {<<: *distill, matrix: {seed: [0, 1, 2]}, inputs: {teacher: teacher_up, rollouts: rollouts_up, regimes: regimes_up_hmm}}
  distill_mem: {<<: *distill, matrix: {seed: [0, 1, 2]}, inputs: {teacher: teacher_mem, rollouts: rollouts_mem, regimes: regimes_mem}}
  finetune_fr: {<<: *ft, name: null, matrix: {seed: [0, 1, 2]}, total_timesteps: 500000, inputs: {student: distill_fr, teacher: teacher_fr}}
  finetune_fr_features: {<<: *ft, name: "finetune_fr_{feature}", matrix: {feature: [raw, hidden], seed: [0, 1, 2]}, total_timesteps: 500000,
                         inputs: {student: distill_fr_features, teacher: teacher_fr}}
  finetune_up: {<<: *ft, name: null, matrix: {seed: [0, 1, 2]}, inputs: {student: distill_up, teacher: teacher_up}}
  finetune_up_hmm: {<<: *ft, name: null, matrix: {seed: [0, 1, 2]}, inputs: {student: distill_up_hmm, teacher: teacher_up}}
  finetune_mem: {<<: *ft, name: null, matrix: {seed: [0, 1, 2]}, inputs: {student: distill_mem, teacher: teacher_mem}}
  evaluate_fr: {<<: *ev, name: null, matrix: {seed: [0, 1, 2]}, inputs: {student: finetune_fr, teacher: teacher_fr}}
  evaluate_fr_features: {<<: *ev, name: "evaluate_fr_{feature}", matrix: {feature: [raw, hidden], seed: [0, 1, 2]},
                         inputs: {student: finetune_fr_features, teacher: teacher_fr}}
  evaluate_up: {<<: *ev, name: null, matrix: {seed: [0, 1, 2]}, inputs: {student: finetune_up, teacher: teacher_up}}
  evaluate_up_hmm: {<<: *ev, name: null, matrix: {seed: [0, 1, 2]}, inputs: {student: finetune_up_hmm, teacher: teacher_up}}
  evaluate_mem: {<<: *ev, name: null, matrix: {seed: [0, 1, 2]}, inputs: {student: finetune_mem, teacher: teacher_mem}}
report:
  notes:
    - >-
      Shared-encoder router: the chapter's "lightweight two-layer MLP operating on a shared convolutional
      encoder" is read as the router's MLP (and value head) on a frozen copy of the teacher's conv encoder, the
      one encoder every part of the pipeline has in common (specialists "reuse the same backbone but are
      independently parameterised"). Its trainable parameters are the MLP's; the frozen encoder's are stated
      beside them on every row. Monolithic students are matched to the pool (K specialists) or to the pool plus
      every parameter of that router (`match: pool_router`); both counts are on every row.
    - >-
      Masking writes "unseen" codes by default (object 0, MiniGrid's unseen; colour 6 and state 3, one past
      their vocabularies), not 0, which is a real colour (red) and a real door state (open); each env runs both.
    - >-
      Stopping rule of the paper-strength teacher: the recipe's curriculum, validated every 16,384 steps (one
      PPO update of 8 x 2048) on S3R3 with 40 sampled episodes; the first validation at or above 21.5% freezes
      that checkpoint, which is then re-evaluated over 200 episodes. A 40-episode validation is noisy,
      so the frozen teacher's 200-episode success scatters around the threshold.
    - >-
      Load balancing: the graph's coefficient is chosen among 0, 0.01 and 0.1 by mean success on validation
      episodes (seeds 6,000,000 + i, disjoint from the 5,000,000 + i test episodes); the baselines keep 0.1.
    - >-
      Costs of rows not run are the measured seconds per unit (step, frame, episode) of this root's runs times
      each missing stage run's budget at this file's settings (the chapter's), summed over the stage runs a row
      still needs; every stage runs on one core (torch threads 1, one env process), so seconds are CPU seconds.
      The rates were measured on the shared 2-core machine while other jobs ran, so an idle core is faster.
      Teacher training's rate comes from the zoo teachers' manifests (trained at Table 5.2's budgets here).
  replication:
    # a setting chosen on validation episodes (split: validation) that no table reports
    selections:
      graph_p: {setting: balance_coef, values: ["0p0", "0p01", "0p1"], validate: "validate_p_bal{v}", report: "evaluate_p_bal{v}"}
    claims:
      - {claim: "Teacher reference, paper strength (KeyCorridorS3R3, 200 episodes)", kind: level, paper: 21.5, paper_text: "21.5%",
         rows: ["teacher:teacher_p:reached"], evidence: ["stopping rule: first S3R3 validation >= 21.5% freezes the checkpoint (teacher_p); a seed whose rule never fires is left out of this row and its chain replaced by the next seed"]}
      - {claim: "Teacher as worded (3M on S3R3, no curriculum, SB3 defaults) reaches the reference", kind: level, paper: 21.5,
         paper_text: "21.5%", rows: ["teacher:teacher_w_defaults"],
         evidence: ["committed: reports/teacher at 1a2a3aa, keycorridor.teacher_sb3_defaults 0.0% greedy and sampled after 3M (seed 0)"]}
      - {claim: "Teacher as worded + ent 0.01 (one setting changed)", kind: level, paper: 21.5, paper_text: "21.5%", rows: ["teacher:teacher_w_ent"]}
      - {claim: "Teacher as worded + 4 epochs (one setting changed)", kind: level, paper: 21.5, paper_text: "21.5%", rows: ["teacher:teacher_w_epochs"]}
      - {claim: "Teacher as worded + batch 256 (one setting changed)", kind: level, paper: 21.5, paper_text: "21.5%", rows: ["teacher:teacher_w_batch"]}
      - {claim: "Teacher as worded + the S3R1 -> S3R2 -> S3R3 curriculum (one setting changed)", kind: level, paper: 21.5, paper_text: "21.5%",
         rows: ["teacher:teacher_w_curriculum"]}
      - {claim: "Saliency graph (silhouette K, shared-encoder router) level", kind: level, paper: 28.5, paper_text: "28.5 ± 7.4%", rows: ["select:graph_p"]}
      - {claim: "Graph vs teacher: the graph modestly above the teacher", kind: compare, paper: 7.0, paper_text: "28.5 vs 21.5 (+7.0)",
         rows: ["select:graph_p", "teacher:teacher_p:reached"]}
      - {claim: "Graph vs random decomposition", kind: compare, paper: 10.0, paper_text: "28.5 vs 18.5 (+10.0)", rows: ["select:graph_p", "evaluate_p_random"]}
      - {claim: "Graph vs raw-observation clustering", kind: compare, paper: 11.5, paper_text: "28.5 vs 17.0 (+11.5)", rows: ["select:graph_p", "evaluate_p_raw"]}
      - {claim: "Graph vs hidden-state clustering", kind: compare, paper: 11.7, paper_text: "28.5 vs 16.8 (+11.7)", rows: ["select:graph_p", "evaluate_p_hidden"]}
      - {claim: "No temporal smoothing is particularly harmful", kind: compare, paper: 21.5, paper_text: "28.5 vs 7.0 (+21.5)",
         rows: ["select:graph_p", "evaluate_p_nosmooth"]}
      - {claim: "Monolithic (std HP, matched to pool + router) fails completely", kind: level, paper: 0.0, paper_text: "0.0%", rows: ["evaluate_p_mono_pr"],
         evidence: ["committed: reports/keycorridor-trainer2 at de3023a, monolithic std-HP 94.5 ± 1.1% (1M, 3 seeds, pool-matched, own-encoder router era)"]}
      - {claim: "Monolithic (std HP, matched to the pool only) fails completely", kind: level, paper: 0.0, paper_text: "0.0%", rows: ["evaluate_p_mono"]}
      - {claim: "Monolithic (teacher HP) fails completely", kind: level, paper: 0.0, paper_text: "0.0%", rows: ["evaluate_p_mono_teacher"]}
      - {claim: "Graph vs parameter-matched monolithic (pool + router)", kind: compare, paper: 28.5, paper_text: "28.5 vs 0.0 (+28.5)",
         rows: ["select:graph_p", "evaluate_p_mono_pr"]}
      - {claim: "Strong teacher: graph vs monolithic (pool + router)", kind: compare, paper: 28.5, paper_text: "28.5 vs 0.0 (+28.5), paper-strength teacher",
         rows: ["evaluate_x", "evaluate_x_mono_pr"]}
      - {claim: "Distilled only: saliency graph", kind: measure, paper_text: "— (not reported)", rows: ["evaluate_p_graph_distilled"]}
      - {claim: "Distilled only: random decomposition", kind: measure, paper_text: "—", rows: ["evaluate_p_random_distilled"]}
      - {claim: "Distilled only: raw-observation clustering", kind: measure, paper_text: "—", rows: ["evaluate_p_raw_distilled"]}
      - {claim: "Distilled only: hidden-state clustering", kind: measure, paper_text: "—", rows: ["evaluate_p_hidden_distilled"]}
      - {claim: "Distilled only: no temporal smoothing", kind: measure, paper_text: "—", rows: ["evaluate_p_nosmooth_distilled"]}
      - {claim: "Distilled only: monolithic (pool)", kind: measure, paper_text: "—", rows: ["evaluate_p_mono_distilled"]}
      - {claim: "Distilled only: monolithic (pool + router)", kind: measure, paper_text: "—", rows: ["evaluate_p_mono_pr_distilled"]}
      - {claim: "Distilled only: graph vs monolithic (pool + router)", kind: direction, paper: 1, paper_text: "— (the chapter's claim is after fine-tuning)",
         rows: ["evaluate_p_graph_distilled", "evaluate_p_mono_pr_distilled"]}
      - {claim: "Load balancing 0 (test episodes)", kind: measure, paper_text: "— (\"a small penalty\")", rows: ["evaluate_p_bal0p0"]}
      - {claim: "Load balancing 0.01 (test episodes)", kind: measure, paper_text: "—", rows: ["evaluate_p_bal0p01"]}
      - {claim: "Load balancing 0.1 (test episodes)", kind: measure, paper_text: "—", rows: ["evaluate_p_bal0p1"]}
      - {claim: "Router with its own conv encoder (the earlier students)", kind: measure, paper_text: "— (the chapter: shared encoder)", rows: ["evaluate_p_own"]}
      - {claim: "Silhouette selects K=5", kind: select, paper: 5, paper_text: "K=5", rows: ["regimes:regimes_p"]}
      - {claim: "K sweep: control peaks at K=2, above the silhouette's K=5", kind: compare, paper: 25.7, paper_text: "54.2 vs 28.5 (+25.7)",
         rows: ["evaluate_p_k2", "evaluate_p_k5"]}
      - {claim: "H sweep (forced K=5): H=10 above no commitment H=1", kind: compare, paper: 7.0, paper_text: "31.0 vs 24.0 (+7.0)",
         rows: ["evaluate_p_k5_h10", "evaluate_p_k5_h1"]}
      - {claim: "H sweep (silhouette K): H=10 above H=1", kind: compare, paper: 7.0, paper_text: "31.0 vs 24.0 (+7.0), on K=5",
         rows: ["evaluate_p_h10", "evaluate_p_h1"]}
      - {claim: "H sweep: H=5 to H=50 alike", kind: compare, paper: 0.0, paper_text: "31.5 vs 31.5 (H=5 vs H=50)", rows: ["evaluate_p_k5_h5", "evaluate_p_k5_h50"]}
      - {claim: "HMM segmentation (K=2) level", kind: level, paper: 45.7, paper_text: "45.7 ± 4.3%", rows: ["evaluate_p_hmm_k2"]}
      - {claim: "HMM (K=2) below the saliency graph at K=2", kind: compare, paper: 8.5, paper_text: "54.2 vs 45.7 (+8.5)", rows: ["evaluate_p_k2", "evaluate_p_hmm_k2"]}
      - {claim: "HMM at K=5 vs the saliency graph at K=5", kind: direction, paper: 1, paper_text: "— (not reported; the chapter's HMM is K=2)",
         rows: ["evaluate_p_k5", "evaluate_p_hmm_k5"]}
      - {claim: "Masking FourRooms ('unseen' codes): top collapses, random does not", kind: compare, paper: -35.0, paper_text: "top 4 vs random ~39 (-35)",
         rows: ["masking:masking_fr_munseen:top", "masking:masking_fr_munseen:random"]}
      - {claim: "Masking FourRooms (0 written, as before)", kind: compare, paper: -35.0, paper_text: "top 4 vs random ~39 (-35)",
         rows: ["masking:masking_fr_m0:top", "masking:masking_fr_m0:random"]}
      - {claim: "Masking MemoryS13 ('unseen'): top 0%, random ~53%", kind: compare, paper: -53.0, paper_text: "top 0 vs random ~53 (-53)",
         rows: ["masking:masking_mem_munseen:top", "masking:masking_mem_munseen:random"]}
      - {claim: "Masking MemoryS13 (0 written)", kind: compare, paper: -53.0, paper_text: "top 0 vs random ~53 (-53)",
         rows: ["masking:masking_mem_m0:top", "masking:masking_mem_m0:random"]}
      - {claim: "Masking KeyCorridorS3R3, paper-strength teacher ('unseen'): both highly destructive", kind: destructive, paper_text: "both highly destructive",
         rows: ["masking:masking_p_munseen:unmasked", "masking:masking_p_munseen:top", "masking:masking_p_munseen:random"]}
      - {claim: "Masking KeyCorridorS3R3, paper-strength teacher (0 written)", kind: destructive, paper_text: "both highly destructive",
         rows: ["masking:masking_p_m0:unmasked", "masking:masking_p_m0:top", "masking:masking_p_m0:random"]}
      - {claim: "Masking KeyCorridorS3R3, strong teacher ('unseen')", kind: destructive, paper_text: "both highly destructive",
         rows: ["masking:masking_x_munseen:unmasked", "masking:masking_x_munseen:top", "masking:masking_x_munseen:random"]}
      - {claim: "Masking KeyCorridorS3R3, strong teacher (0 written)", kind: destructive, paper_text: "both highly destructive",
         rows: ["masking:masking_x_m0:unmasked", "masking:masking_x_m0:top", "masking:masking_x_m0:random"]}
      - {claim: "Masking UnlockPickup ('unseen')", kind: destructive, paper_text: "both highly destructive",
         rows: ["masking:masking_up_munseen:unmasked", "masking:masking_up_munseen:top", "masking:masking_up_munseen:random"]}
      - {claim: "Masking UnlockPickup (0 written)", kind: destructive, paper_text: "both highly destructive",
         rows: ["masking:masking_up_m0:unmasked", "masking:masking_up_m0:top", "masking:masking_up_m0:random"]}
      - {claim: "FourRooms: the saliency graph slightly exceeds the teacher", kind: direction, paper: 1, paper_text: "slightly above the teacher",
         rows: ["evaluate_fr", "teacher:teacher_fr"]}
      - {claim: "FourRooms: raw-observation clustering already close to the graph", kind: compare, paper: 0.0, paper_text: "close",
         rows: ["evaluate_fr", "evaluate_fr_raw"]}
      - {claim: "FourRooms: hidden-state clustering already close to the graph", kind: compare, paper: 0.0, paper_text: "close",
         rows: ["evaluate_fr", "evaluate_fr_hidden"]}
      - {claim: "UnlockPickup: the saliency graph (K=2, 1M)", kind: level, paper: 94.7, paper_text: "94.7 ± 1.0%", rows: ["evaluate_up"]}
      - {claim: "UnlockPickup: the HMM baseline almost identical", kind: compare, paper: 0.0, paper_text: "almost identical", rows: ["evaluate_up", "evaluate_up_hmm"]}
      - {claim: "MemoryS13: the graph (K=2, 1M) of a teacher near chance", kind: measure, paper_text: "— (saliency diagnostic only)", rows: ["evaluate_mem"]}
