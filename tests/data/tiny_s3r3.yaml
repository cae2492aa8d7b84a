description: The tiny chain's first stages on KeyCorridorS3R3, the chapter's env, for report tests (seconds per stage).
seed: 0
stages:
  teacher:
    env_id: MiniGrid-KeyCorridorS3R3-v0
    t_max: 60
    curriculum:
      - {env_id: MiniGrid-KeyCorridorS3R3-v0, steps: 2048}
    n_envs: 4
    n_steps: 256
    batch_size: 256
    validate_every: 1024
    validate_episodes: 2
    eval_episodes: 4
  teacher_long:  # killed while it trains by the report test across pipelines
    stage: teacher
    env_id: MiniGrid-KeyCorridorS3R3-v0
    t_max: 60
    curriculum:
      - {env_id: MiniGrid-KeyCorridorS3R3-v0, steps: 200000}
    n_envs: 4
    n_steps: 256
    batch_size: 256
    validate_every: 1024
    validate_episodes: 2
    eval_episodes: 4
  rollouts: {frames: 600, n_parallel: 4}
  saliency: {}
  masking: {episodes: 4, n_parallel: 4}
  regimes: {ks: [2, 3], silhouette_sample: 500}
  distill: {specialist_steps: 30, router_steps: 30, batch_size: 64, horizon: 5}
  finetune:
    inputs: {student: distill}
    total_timesteps: 1024
    n_envs: 2
    n_steps: 64
  evaluate:
    inputs: {student: finetune}
    episodes: 4
report:
  tables:
    "Table 5.4 analogue":
      teacher: teacher
      paper: "5.4"
      rows: [evaluate]
