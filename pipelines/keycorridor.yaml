description: KeyCorridorS3R3 (Section 5.6's main benchmark) - teacher 3M steps (curriculum), T_max 200, rollouts, saliency, masking.
seed: 0
stages:
  teacher:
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
  rollouts:
    frames: 76000
  saliency:
    norm: max
  masking:
    fraction: 0.2
    mask_value: 0
    episodes: 200
