description: The synthesis chain on CartPole-v1 at the smallest budgets, for tests (seconds per stage).
seed: 0
stages:
  teacher:
    env_id: CartPole-v1
    t_max: 100
    architecture: mlp
    curriculum:
      - {env_id: CartPole-v1, steps: 512}
    n_envs: 2
    n_steps: 128
    batch_size: 128
    validate_every: 256
    validate_episodes: 2
    eval_episodes: 4
  rollouts: {frames: 300}
  saliency: {}
  masking: {episodes: 4, mask_value: 0}
  regimes: {ks: [2, 3], silhouette_sample: 300}
  distill: {specialist_steps: 30, router_steps: 30, batch_size: 64, horizon: 5}
  monolithic: {steps: 30, batch_size: 64}
  finetune:
    inputs: {student: distill}
    total_timesteps: 256
    n_envs: 2
    n_steps: 64
    checkpoint_every: 1
  finetune_mono:
    stage: finetune
    inputs: {student: monolithic}
    student: monolithic
    total_timesteps: 256
    n_envs: 2
    n_steps: 64
  evaluate:
    inputs: {student: finetune}
    episodes: 4
    strip_frames: 4
  evaluate_mono:
    stage: evaluate
    inputs: {student: finetune_mono}
    episodes: 4
