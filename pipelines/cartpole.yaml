description: The whole synthesis chain on CartPole-v1, a vector observation (issue 26's "bring your own env") - teacher (SB3 PPO, MLP), rollouts, saliency, masking, regimes, distillation, fine-tuning (3 seeds), evaluation; 2m52s from scratch at -j 1 on a shared 2-core machine at load 2-3.
# CartPole-v1 comes through the `gymnasium` env family (synth/envs/families.py): gym.make with
# max_episode_steps = t_max (500, the id's own limit), an MLP teacher (architecture mlp: fc64 / fc64,
# linear heads), generic regime descriptors (dominant actions, the regime mean of each of the 4
# state variables in standard deviations, the episode phase). Success is Gymnasium's own criterion for the id: an episode's return
# reaches its registered reward_threshold, 475 (a +1 reward per step: 475 of the 500 steps balanced).
# Teacher: rl-zoo's CartPole-v1 PPO settings (8 envs x 32 steps, 20 epochs, gamma 0.98, lambda 0.8,
# no entropy bonus) at a constant learning rate of 1e-3, at most 100k steps, stopped at the first
# validation of 20 episodes with >= 95% success. Masking writes 0 into the masked state variables
# (MiniGrid's `unseen` codes mean nothing here).
seed: 0
stages:
  teacher:
    env_id: CartPole-v1
    t_max: 500
    architecture: mlp
    curriculum:
      - {env_id: CartPole-v1, steps: 100000}
    stop_at_success: 0.95
    n_envs: 8
    n_steps: 32
    batch_size: 256
    n_epochs: 20
    gamma: 0.98
    gae_lambda: 0.8
    ent_coef: 0.0
    learning_rate: 0.001
    validate_every: 10000
    validate_episodes: 20
    eval_episodes: 50
  rollouts:
    frames: 5000
  saliency:
    norm: max
  masking:
    fraction: 0.25
    episodes: 20
    mask_value: 0
  regimes:
    ks: [2, 3, 4]
    silhouette_sample: 3000
  distill:
    specialist_steps: 800
    router_steps: 800
  monolithic:
    steps: 1600
  finetune:
    stage: finetune
    matrix: {seed: [0, 1, 2]}
    name: finetune
    inputs: {student: distill}
    total_timesteps: 16384
    n_envs: 8
    n_steps: 128
    checkpoint_every: 2
  finetune_mono:
    stage: finetune
    matrix: {seed: [0, 1, 2]}
    name: finetune_mono
    inputs: {student: monolithic}
    student: monolithic
    total_timesteps: 16384
    n_envs: 8
    n_steps: 128
    checkpoint_every: 2
  evaluate_graph:
    stage: evaluate
    matrix: {seed: [0, 1, 2]}
    name: evaluate_graph
    inputs: {student: finetune}
    episodes: 50
  evaluate_distilled:
    stage: evaluate
    inputs: {student: distill}
    episodes: 50
  evaluate_monolithic:
    stage: evaluate
    matrix: {seed: [0, 1, 2]}
    name: evaluate_monolithic
    inputs: {student: finetune_mono}
    episodes: 50
report:
  labels:
    evaluate_graph: Saliency graph, fine-tuned
    evaluate_distilled: Saliency graph, distilled only
    evaluate_monolithic: Monolithic (parameter-matched), fine-tuned
