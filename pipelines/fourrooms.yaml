description: FourRooms (Section 5.6, two-phase navigation) - teacher 1M steps, T_max 300 (Table 5.2), rollouts, saliency, masking.
seed: 0
stages:
  teacher:
    env_id: MiniGrid-FourRooms-v0
    t_max: 300
    architecture: cnn
    curriculum:
      - {env_id: MiniGrid-FourRooms-v0, steps: 1000000}
    ent_coef: 0.01
    n_epochs: 4
    batch_size: 256
    n_envs: 16
    n_steps: 1024
  rollouts:
    frames: 76000
  saliency:
    norm: max
  masking:
    fraction: 0.2
    mask_value: 0
    episodes: 200
