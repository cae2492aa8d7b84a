description: The smallest whole synthesis chain, for tests (seconds per stage).
seed: 0
stages:
  teacher:
    env_id: MiniGrid-KeyCorridorS3R1-v0
    t_max: 60
    curriculum:
      - {env_id: MiniGrid-KeyCorridorS3R1-v0, steps: 2048}
    n_envs: 4
    n_steps: 256
    batch_size: 256
    validate_every: 1024
    validate_episodes: 2
    eval_episodes: 4
  rollouts: {frames: 600}
  saliency: {}
  regimes: {ks: [2, 3], silhouette_sample: 500}
  distill: {specialist_steps: 30, router_steps: 30, batch_size: 64, horizon: 5}
  monolithic: {steps: 30, batch_size: 64}
  finetune:
    inputs: {student: distill}
    total_timesteps: 1024
    n_envs: 2
    n_steps: 64
    checkpoint_every: 1
  evaluate:
    inputs: {student: finetune}
    episodes: 4
    strip_frames: 4
  evaluate_mono:
    stage: evaluate
    inputs: {student: monolithic}
    episodes: 4
  distill_shared: {stage: distill, specialist_steps: 30, router_steps: 30, batch_size: 64, horizon: 5, router_encoder: shared}
  monolithic_pr: {stage: monolithic, steps: 30, batch_size: 64, match: pool_router, router_encoder: shared}
  validate_shared: {stage: evaluate, inputs: {student: distill_shared}, episodes: 4, split: validation, strip_frames: 0}
