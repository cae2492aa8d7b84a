description: KeyCorridorS3R3 (Section 5.6) - teacher 3M steps (curriculum), T_max 200, rollouts, saliency, masking, regimes and baselines, distillation, fine-tuning (Table 5.4 rows at 1M steps, Table 5.5 sweeps at 50k), evaluation over 200 episodes.
# Sweeps are `matrix:` nodes (synth/pipeline/matrix.py): `name:` templates keep the row names of the
# chapter's tables; the weak teacher's graph and monolithic rows run 6 fine-tuning seeds (_s0.._s5).
seed: 0
stages:
  teacher: &recipe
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
  rollouts: {frames: 76000}
  saliency: {norm: max}
  masking: {fraction: 0.2, mask_value: 0, episodes: 200}
  # ---- regime discovery: the saliency run selects K; the baselines reuse its K (match_k) ----
  regimes: {feature: saliency}
  regimes_features: {stage: regimes, name: "regimes_{feature}", matrix: {feature: [random, raw, hidden]}, match_k: true, inputs: {reference: regimes}}
  regimes_nosmooth: {stage: regimes, feature: saliency, smoothing: false, match_k: true, inputs: {reference: regimes}}
  regimes_hmm: {stage: regimes, feature: raw, method: hmm, k: 2}
  regimes_ks: {stage: regimes, name: "regimes_k{k}", matrix: {k: [2, 3, 4, 5, 6]}, feature: saliency}
  # ---- distillation (one specialist per regime + router; H = 10) ----
  distill: {inputs: {regimes: regimes}}
  distill_features: {stage: distill, name: "distill_{feature}", matrix: {feature: [random, raw, hidden]}, inputs: {regimes: regimes_features}}
  distill_nosmooth: {stage: distill, inputs: {regimes: regimes_nosmooth}}
  distill_hmm: {stage: distill, inputs: {regimes: regimes_hmm}}
  distill_ks: {stage: distill, name: "distill_k{k}", matrix: {k: [2, 3, 4, 5, 6]}, inputs: {regimes: regimes_ks}}
  monolithic: {}
  # ---- fine-tuning: Table 5.4 rows at the paper's 1M steps (Table 5.2) ----
  finetune: {inputs: {student: distill}, total_timesteps: 1000000}
  finetune_features: {stage: finetune, name: "finetune_{feature}", matrix: {feature: [random, raw, hidden]}, inputs: {student: distill_features}, total_timesteps: 1000000}
  finetune_nosmooth: {stage: finetune, inputs: {student: distill_nosmooth}, total_timesteps: 1000000}
  finetune_mono_std: &mono_std {stage: finetune, inputs: {student: monolithic}, student: monolithic, total_timesteps: 1000000}
  finetune_mono_teacher: &mono_teacher   # the teacher's PPO settings (lr 3e-4, 2048 steps per env, batch 256, 4 epochs, ent 0.01)
    {<<: *mono_std, learning_rate: 0.0003, n_steps: 2048, batch_size: 256, n_epochs: 4, ent_coef: 0.01, imitation_coef: 0.0, balance_coef: 0.0}
  # ---- Table 5.5 sweeps, at a reduced fine-tuning budget (stated in the report) ----
  finetune_hs: {stage: finetune, name: "finetune_h{horizon}", matrix: {horizon: [1, 5, 10, 20, 50]}, inputs: {student: distill}, total_timesteps: 50000}
  finetune_ks: {stage: finetune, name: "finetune_k{k}", matrix: {k: [2, 3, 4, 5, 6]}, inputs: {student: distill_ks}, total_timesteps: 50000}
  finetune_hmm: {stage: finetune, inputs: {student: distill_hmm}, total_timesteps: 50000}
  # ---- evaluation: 200 episodes in the teacher's reference mode ----
  evaluate: {inputs: {student: finetune}}
  evaluate_features: {stage: evaluate, name: "evaluate_{feature}", matrix: {feature: [random, raw, hidden]}, inputs: {student: finetune_features}}
  evaluate_nosmooth: {stage: evaluate, inputs: {student: finetune_nosmooth}}
  evaluate_mono_std: {stage: evaluate, inputs: {student: finetune_mono_std}}
  evaluate_mono_teacher: {stage: evaluate, inputs: {student: finetune_mono_teacher}}
  evaluate_hs: {stage: evaluate, name: "evaluate_h{horizon}", matrix: {horizon: [1, 5, 10, 20, 50]}, inputs: {student: finetune_hs}}
  evaluate_ks: {stage: evaluate, name: "evaluate_k{k}", matrix: {k: [2, 3, 4, 5, 6]}, inputs: {student: finetune_ks}}
  evaluate_hmm: {stage: evaluate, inputs: {student: finetune_hmm}}
  evaluate_distilled: {stage: evaluate, inputs: {student: distill}}
  # ---- SB3's default PPO settings with the same CNN, S3R3 only, 3M steps: the baseline curve of the teacher report ----
  teacher_sb3_defaults: {<<: *recipe, stage: teacher, curriculum: [{env_id: MiniGrid-KeyCorridorS3R3-v0, steps: 3000000}], ent_coef: 0.0, n_epochs: 10, batch_size: 64}
  # ---- the same recipe with 16 envs x 1024 steps per update (faster PPO, bench_teacher.py): time to the same validation success ----
  teacher_16envs: {<<: *recipe, stage: teacher, n_envs: 16, n_steps: 1024}
  # ---- a teacher of the paper's strength (paper: 21.5%): the same recipe stopped early on S3R3 ----
  teacher_weak: {<<: *recipe, stage: teacher, curriculum: [{env_id: MiniGrid-KeyCorridorS3R1-v0, steps: 400000},
    {env_id: MiniGrid-KeyCorridorS3R2-v0, steps: 600000}, {env_id: MiniGrid-KeyCorridorS3R3-v0, steps: 32768}]}
  rollouts_weak: {stage: rollouts, frames: 76000, inputs: {teacher: teacher_weak}}
  saliency_weak: {stage: saliency, norm: max, inputs: {teacher: teacher_weak, rollouts: rollouts_weak}}
  regimes_weak: {stage: regimes, feature: saliency, inputs: &weak_data {rollouts: rollouts_weak, saliency: saliency_weak}}
  regimes_weak_features: {stage: regimes, name: "regimes_weak_{feature}", matrix: {feature: [random, raw, hidden]}, match_k: true, inputs: {<<: *weak_data, reference: regimes_weak}}
  regimes_weak_nosmooth: {stage: regimes, feature: saliency, smoothing: false, match_k: true, inputs: {<<: *weak_data, reference: regimes_weak}}
  distill_weak: {stage: distill, inputs: &weak_chain {teacher: teacher_weak, rollouts: rollouts_weak, regimes: regimes_weak}}
  distill_weak_features: {stage: distill, name: "distill_weak_{feature}", matrix: {feature: [random, raw, hidden]}, inputs: {<<: *weak_chain, regimes: regimes_weak_features}}
  distill_weak_nosmooth: {stage: distill, inputs: {<<: *weak_chain, regimes: regimes_weak_nosmooth}}
  monolithic_weak: {stage: monolithic, inputs: *weak_chain}
  finetune_weak: {stage: finetune, matrix: {seed: [0, 1, 2, 3, 4, 5]}, inputs: &weak_graph {student: distill_weak, teacher: teacher_weak}, total_timesteps: 1000000}
  finetune_weak_features: {stage: finetune, name: "finetune_weak_{feature}", matrix: {feature: [random, raw, hidden]}, inputs: {student: distill_weak_features, teacher: teacher_weak}, total_timesteps: 1000000}
  finetune_weak_nosmooth: {stage: finetune, inputs: {student: distill_weak_nosmooth, teacher: teacher_weak}, total_timesteps: 1000000}
  finetune_weak_mono_std: {<<: *mono_std, matrix: {seed: [0, 1, 2, 3, 4, 5]}, inputs: &weak_mono {student: monolithic_weak, teacher: teacher_weak}}
  finetune_weak_mono_teacher: {<<: *mono_teacher, inputs: *weak_mono}
  evaluate_weak: {stage: evaluate, matrix: {seed: [0, 1, 2, 3, 4, 5]}, inputs: {student: finetune_weak, teacher: teacher_weak}}
  evaluate_weak_features: {stage: evaluate, name: "evaluate_weak_{feature}", matrix: {feature: [random, raw, hidden]}, inputs: {student: finetune_weak_features, teacher: teacher_weak}}
  evaluate_weak_nosmooth: {stage: evaluate, inputs: {student: finetune_weak_nosmooth, teacher: teacher_weak}}
  evaluate_weak_mono_std: {stage: evaluate, matrix: {seed: [0, 1, 2, 3, 4, 5]}, inputs: {student: finetune_weak_mono_std, teacher: teacher_weak}}
  evaluate_weak_mono_teacher: {stage: evaluate, inputs: {student: finetune_weak_mono_teacher, teacher: teacher_weak}}
  evaluate_weak_distilled: {stage: evaluate, inputs: {student: distill_weak, teacher: teacher_weak}}
report:
  labels: {evaluate: Saliency graph (ours), evaluate_random: Random decomposition, evaluate_raw: Raw observation clustering,
    evaluate_hidden: Hidden-state clustering, evaluate_nosmooth: No temporal smoothing, evaluate_mono_std: Monolithic (std. HP),
    evaluate_mono_teacher: Monolithic (teacher HP), evaluate_distilled: Saliency graph before fine-tuning,
    evaluate_h1: H=1, evaluate_h5: H=5, evaluate_h10: H=10, evaluate_h20: H=20, evaluate_h50: H=50,
    evaluate_k2: K=2, evaluate_k3: K=3, evaluate_k4: K=4, evaluate_k5: K=5, evaluate_k6: K=6,
    evaluate_hmm: "HMM segmentation (K=2, H=10)", evaluate_weak: Saliency graph (ours), evaluate_weak_random: Random decomposition,
    evaluate_weak_raw: Raw observation clustering, evaluate_weak_hidden: Hidden-state clustering,
    evaluate_weak_nosmooth: No temporal smoothing, evaluate_weak_mono_std: Monolithic (std. HP),
    evaluate_weak_mono_teacher: Monolithic (teacher HP), evaluate_weak_distilled: Saliency graph before fine-tuning}
  tables:
    "Table 5.4 analogue: KeyCorridorS3R3, best teacher": {teacher: teacher, paper: "5.4", rows: [evaluate, evaluate_random,
      evaluate_raw, evaluate_hidden, evaluate_nosmooth, evaluate_mono_std, evaluate_mono_teacher, evaluate_distilled]}
    "Table 5.4 analogue: KeyCorridorS3R3, teacher of the paper's strength": {teacher: teacher_weak, paper: "5.4", rows: [evaluate_weak,
      evaluate_weak_random, evaluate_weak_raw, evaluate_weak_hidden, evaluate_weak_nosmooth, evaluate_weak_mono_std,
      evaluate_weak_mono_teacher, evaluate_weak_distilled]}
    "Table 5.5 analogue: commitment horizon H (selected K)": {paper: "5.5", rows: [evaluate_h1, evaluate_h5, evaluate_h10, evaluate_h20, evaluate_h50]}
    "Table 5.5 analogue: number of specialists K (H=10) (Fig. 5.13 analogue)": {paper: "5.5", rows: [evaluate_k2, evaluate_k3, evaluate_k4, evaluate_k5, evaluate_k6]}
    "Table 5.5 analogue: DDO-style latent-variable baseline": {paper: "5.5", rows: [evaluate_hmm]}
  notes:
    - >-
      The SB3-default-settings baseline is the node `teacher_sb3_defaults`: KeyCorridorS3R3 only (no
      curriculum), SB3's PPO defaults (ent_coef 0, 10 epochs, batch 64, lr 3e-4, 2048 steps per env) with
      the same CNN, 8 envs, seed 0, 3M steps; its curve is in the teacher report
      (`synth report -p keycorridor -p fourrooms -p unlockpickup -p memory --name teacher`).
    - >-
      The weak teacher `teacher_weak` is the same recipe stopped after 32,768 KeyCorridorS3R3 steps: a
      teacher of the paper's strength, used by the second Table 5.4 analogue.
