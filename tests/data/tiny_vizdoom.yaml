description: The synthesis chain on ViZDoom basic at the smallest budgets, for tests (seconds per stage).
seed: 0
stages:
  teacher:
    env_id: synth/VizdoomBasic-v0
    t_max: 40
    architecture: nature
    curriculum:
      - {env_id: synth/VizdoomBasic-v0, steps: 256}
    n_envs: 2
    n_steps: 64
    batch_size: 64
    n_epochs: 1
    validate_every: 128
    validate_episodes: 2
    eval_episodes: 2
  rollouts: {frames: 60, n_parallel: 2}
  saliency: {}
  masking: {episodes: 2, mask_value: 0, n_parallel: 2}
  regimes: {ks: [2], silhouette_sample: 100}
  distill: {specialist_steps: 5, router_steps: 5, batch_size: 16, horizon: 5}
  finetune:
    inputs: {student: distill}
    total_timesteps: 128
    n_envs: 2
    n_steps: 32
    checkpoint_every: 1
  evaluate:
    inputs: {student: finetune}
    episodes: 2
    strip_frames: 4
