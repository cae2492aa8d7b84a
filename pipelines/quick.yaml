description: A few-minute smoke run of the synthesis front end on KeyCorridorS3R1 - teacher (tiny budget), rollouts, saliency, masking.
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
