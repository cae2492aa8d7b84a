description: The whole synthesis chain on KeyCorridorS3R1 at small budgets (a few minutes on 2 cores) - teacher, rollouts, saliency, masking, regimes, distillation, fine-tuning, evaluation.
seed: 0
stages:
  teacher:
    env_id: MiniGrid-KeyCorridorS3R1-v0
    t_max: 200
    architecture: cnn
    curriculum:
      - {env_id: MiniGrid-KeyCorridorS3R1-v0, steps: 40000}
    n_steps: 512
    ent_coef: 0.01
    n_epochs: 4
    batch_size: 256
    validate_every: 10000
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
    inputs: {student: distill}
    total_timesteps: 16384
    n_envs: 8
    n_steps: 128
    checkpoint_every: 2
  finetune_mono:
    stage: finetune
    inputs: {student: monolithic}
    student: monolithic
    total_timesteps: 16384
    n_envs: 8
    n_steps: 128
    checkpoint_every: 2
  evaluate_graph:
    stage: evaluate
    inputs: {student: finetune}
    episodes: 50
  evaluate_distilled:
    stage: evaluate
    inputs: {student: distill}
    episodes: 50
  evaluate_monolithic:
    stage: evaluate
    inputs: {student: finetune_mono}
    episodes: 50
report:
  labels:
    evaluate_graph: Saliency graph, fine-tuned
    evaluate_distilled: Saliency graph, distilled only
    evaluate_monolithic: Monolithic (parameter-matched), fine-tuned
