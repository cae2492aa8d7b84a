description: The whole synthesis chain on ViZDoom basic, a pixel env (issue 26's second "bring your own env" report) - teacher (SB3 PPO with the chapter's pixel CNN), rollouts, saliency, masking, regimes, distillation, fine-tuning, evaluation; small budgets, 1 seed.
# synth/VizdoomBasic-v0 comes through the `vizdoom` env family (synth/envs/families.py): 4 stacked 84x84
# greyscale frames in [0, 1], channel first, 8 button combinations, rewards scaled by 0.01 everywhere
# (the kill +1.01, -0.01 a tic, -0.05 a missed shot; 4 tics a step); the scenario's own 300-tic timeout
# (75 steps) ends an episode before t_max. Success: the kill (the episode terminates on a positive reward);
# a random policy kills in about half its episodes. The teacher (architecture nature: conv 32 8x8 s4 / 64 4x4
# s2 / 64 3x3 s1 / fc 256, linear heads) trains at most 102,400 steps and stops at the first validation of
# 20 episodes with >= 95% success. REDUCED BUDGETS: the teacher trains at about 160 steps/s on the shared
# 2-core machine, so the students distil briefly and fine-tune 8,192 steps, one seed each.
seed: 0
stages:
  teacher:
    env_id: synth/VizdoomBasic-v0
    t_max: 100
    architecture: nature
    curriculum:
      - {env_id: synth/VizdoomBasic-v0, steps: 102400}
    stop_at_success: 0.95
    n_envs: 8
    n_steps: 128
    batch_size: 256
    n_epochs: 4
    learning_rate: 0.00025
    ent_coef: 0.01
    validate_every: 10240
    validate_episodes: 20
    eval_episodes: 50
  rollouts:
    frames: 2000
  saliency:
    norm: max
    batch_size: 256
  masking:
    fraction: 0.2
    episodes: 20
    mask_value: 0
  regimes:
    ks: [2, 3, 4]
    silhouette_sample: 2000
  distill:
    specialist_steps: 300
    router_steps: 300
    batch_size: 128
  monolithic:
    steps: 600
    batch_size: 128
  finetune:
    inputs: {student: distill}
    total_timesteps: 8192
    n_envs: 8
    n_steps: 128
    checkpoint_every: 2
  finetune_mono:
    stage: finetune
    inputs: {student: monolithic}
    student: monolithic
    total_timesteps: 8192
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
