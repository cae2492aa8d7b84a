description: The whole synthesis chain on KeyCorridorS3R1 at small budgets (a few minutes on 2 cores) - teacher, rollouts, saliency, masking, regimes, distillation, fine-tuning (3 seeds), evaluation.
# Budgets: the teacher warms up on Unlock (take the key, open the door: 60k steps), then trains on
# KeyCorridorS3R1 and stops at the first validation of 20 episodes with >= 95% success (at most 800k
# steps in all). Every teacher seed tried (0, 1, 2) under both the avx2 and the baseline numerics
# profiles reaches it (96-100% sampled over 50 episodes), at 143k-491k steps; seed 0, the main job's,
# at 205k (avx2) and 246k (baseline). KeyCorridor's reward is sparse: at most 400k steps one seed of
# the six (baseline, seed 2) had not found the ball, nor did one of six under other recipes tried
# (reports/quick-teacher-seeds/TABLE.md). The old 40k-step S3R1 teacher gave 8-44% depending on the
# CPU's code paths. Under the vendor-neutral avx2 profile (MKL COMPATIBLE,STRICT, fused Adam: 2026-12-24)
# teacher seed 0 never found the ball in 800k steps (2% sampled) while seeds 1-3 stopped at the rule
# (reports/quick-teacher-seeds/TABLE-vendor-neutral.md), so the main job's teacher takes seed 1, the
# lowest seed that reaches it; the rest of the chain keeps seed 0. Under the profile's MKL AVX2 branch with
# the vendor shim (2026-12-24, eighth session) seed 1 stops at the rule after 163,840 steps (98% sampled). The fine-tuned rows run 3
# fine-tuning seeds (_s0.._s2) on one teacher, distillation and router.
seed: 0
stages:
  teacher:
    seed: 1
    env_id: MiniGrid-KeyCorridorS3R1-v0
    t_max: 200
    architecture: cnn
    curriculum:
      - {env_id: MiniGrid-Unlock-v0, steps: 60000}
      - {env_id: MiniGrid-KeyCorridorS3R1-v0, steps: 740000}
    stop_at_success: 0.95
    n_steps: 512
    ent_coef: 0.01
    n_epochs: 4
    batch_size: 256
    validate_every: 20000
    validate_episodes: 20
    eval_episodes: 50
  rollouts:
    frames: 5000
  saliency:
    norm: max
  masking:
    fraction: 0.2
    episodes: 50
  regimes:
    ks: [2, 3, 4]
    silhouette_sample: 3000
  distill:
    specialist_steps: 800
    router_steps: 800
  monolithic:
    steps: 1600
  finetune:
    stage: finetune
    matrix: {seed: [0, 1, 2]}
    name: finetune
    inputs: {student: distill}
    total_timesteps: 16384
    n_envs: 8
    n_steps: 128
    checkpoint_every: 2
  finetune_mono:
    stage: finetune
    matrix: {seed: [0, 1, 2]}
    name: finetune_mono
    inputs: {student: monolithic}
    student: monolithic
    total_timesteps: 16384
    n_envs: 8
    n_steps: 128
    checkpoint_every: 2
  evaluate_graph:
    stage: evaluate
    matrix: {seed: [0, 1, 2]}
    name: evaluate_graph
    inputs: {student: finetune}
    episodes: 50
  evaluate_distilled:
    stage: evaluate
    inputs: {student: distill}
    episodes: 50
  evaluate_monolithic:
    stage: evaluate
    matrix: {seed: [0, 1, 2]}
    name: evaluate_monolithic
    inputs: {student: finetune_mono}
    episodes: 50
report:
  labels:
    evaluate_graph: Saliency graph, fine-tuned
    evaluate_distilled: Saliency graph, distilled only
    evaluate_monolithic: Monolithic (parameter-matched), fine-tuned
