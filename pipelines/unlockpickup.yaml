description: UnlockPickup (Section 5.6, longer dependency chain) - teacher 3M steps (curriculum from Unlock), T_max 500 (Table 5.2), rollouts, saliency, masking.
seed: 0
stages:
  teacher:
    env_id: MiniGrid-UnlockPickup-v0
    t_max: 500
    architecture: cnn
    curriculum:
      - {env_id: MiniGrid-Unlock-v0, steps: 500000}
      - {env_id: MiniGrid-UnlockPickup-v0, steps: 2500000}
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
