description: >-
  Section 5.7 on MiniGrid (Tables 5.8-5.11 analogues): hard routing over K=6 fresh units (H=10, usage-threshold
  penalty) vs soft MoE vs soft top-2, trained end to end with PPO at the chapter's hyperparameters (Adam 3e-4,
  2048 steps per update, minibatch 32, 4 epochs), 2 seeds. REDUCED BUDGET for 2 shared CPU cores: 20,480 env
  steps per run on MiniGrid-Empty-5x5 (a small env where something learns within it) and 10,240 with one seed on
  KeyCorridorS3R3 and UnlockPickup (far too few to learn them; there only compute and routing behaviour are
  meaningful), ablations (H 5/20, lambda_ac 0, K 3/9, switching penalty 0.05) on Empty-5x5 with one seed. The
  chapter's budget is one --set away, --set 'route_*.total_timesteps=1000000'. Evaluation: 50 episodes per
  run, sampled actions and routing decisions (greedy MiniGrid policies loop at these budgets; the learning
  curves carry the chapter's 3 greedy episodes every eval_every steps). Soft-to-hard: the seed-1 soft MoE on Empty-5x5
  distilled into a hard router (imitating its dominant unit on 4,096 of its states), then 6,144 steps of hard
  fine-tuning with commitment.
seed: 0
stages:
  route_empty_hard_s1:
    stage: route
    method: hard
    env_id: Empty-5x5
    total_timesteps: 20480
    eval_every: 10240
    checkpoint_every: 1
    seed: 1
  eval_empty_hard_s1:
    stage: route_evaluate
    inputs: {policy: route_empty_hard_s1}
    episodes: 50
    mode: sampled
    seed: 1
  route_empty_hard_s2:
    stage: route
    method: hard
    env_id: Empty-5x5
    total_timesteps: 20480
    eval_every: 10240
    checkpoint_every: 1
    seed: 2
  eval_empty_hard_s2:
    stage: route_evaluate
    inputs: {policy: route_empty_hard_s2}
    episodes: 50
    mode: sampled
    seed: 2
  route_empty_soft_s1:
    stage: route
    method: soft
    env_id: Empty-5x5
    total_timesteps: 20480
    eval_every: 10240
    checkpoint_every: 1
    seed: 1
  eval_empty_soft_s1:
    stage: route_evaluate
    inputs: {policy: route_empty_soft_s1}
    episodes: 50
    mode: sampled
    seed: 1
  route_empty_soft_s2:
    stage: route
    method: soft
    env_id: Empty-5x5
    total_timesteps: 20480
    eval_every: 10240
    checkpoint_every: 1
    seed: 2
  eval_empty_soft_s2:
    stage: route_evaluate
    inputs: {policy: route_empty_soft_s2}
    episodes: 50
    mode: sampled
    seed: 2
  route_empty_topk_s1:
    stage: route
    method: topk
    env_id: Empty-5x5
    total_timesteps: 20480
    eval_every: 10240
    checkpoint_every: 1
    seed: 1
  eval_empty_topk_s1:
    stage: route_evaluate
    inputs: {policy: route_empty_topk_s1}
    episodes: 50
    mode: sampled
    seed: 1
  route_empty_topk_s2:
    stage: route
    method: topk
    env_id: Empty-5x5
    total_timesteps: 20480
    eval_every: 10240
    checkpoint_every: 1
    seed: 2
  eval_empty_topk_s2:
    stage: route_evaluate
    inputs: {policy: route_empty_topk_s2}
    episodes: 50
    mode: sampled
    seed: 2
  route_keycorridor_hard_s1:
    stage: route
    method: hard
    env_id: KeyCorridorS3R3
    total_timesteps: 10240
    eval_every: 10240
    checkpoint_every: 1
    seed: 1
  eval_keycorridor_hard_s1:
    stage: route_evaluate
    inputs: {policy: route_keycorridor_hard_s1}
    episodes: 50
    mode: sampled
    seed: 1
  route_keycorridor_soft_s1:
    stage: route
    method: soft
    env_id: KeyCorridorS3R3
    total_timesteps: 10240
    eval_every: 10240
    checkpoint_every: 1
    seed: 1
  eval_keycorridor_soft_s1:
    stage: route_evaluate
    inputs: {policy: route_keycorridor_soft_s1}
    episodes: 50
    mode: sampled
    seed: 1
  route_keycorridor_topk_s1:
    stage: route
    method: topk
    env_id: KeyCorridorS3R3
    total_timesteps: 10240
    eval_every: 10240
    checkpoint_every: 1
    seed: 1
  eval_keycorridor_topk_s1:
    stage: route_evaluate
    inputs: {policy: route_keycorridor_topk_s1}
    episodes: 50
    mode: sampled
    seed: 1
  route_unlockpickup_hard_s1:
    stage: route
    method: hard
    env_id: UnlockPickup
    total_timesteps: 10240
    eval_every: 10240
    checkpoint_every: 1
    seed: 1
  eval_unlockpickup_hard_s1:
    stage: route_evaluate
    inputs: {policy: route_unlockpickup_hard_s1}
    episodes: 50
    mode: sampled
    seed: 1
  route_unlockpickup_soft_s1:
    stage: route
    method: soft
    env_id: UnlockPickup
    total_timesteps: 10240
    eval_every: 10240
    checkpoint_every: 1
    seed: 1
  eval_unlockpickup_soft_s1:
    stage: route_evaluate
    inputs: {policy: route_unlockpickup_soft_s1}
    episodes: 50
    mode: sampled
    seed: 1
  route_unlockpickup_topk_s1:
    stage: route
    method: topk
    env_id: UnlockPickup
    total_timesteps: 10240
    eval_every: 10240
    checkpoint_every: 1
    seed: 1
  eval_unlockpickup_topk_s1:
    stage: route_evaluate
    inputs: {policy: route_unlockpickup_topk_s1}
    episodes: 50
    mode: sampled
    seed: 1
  route_empty_hard_h5_s1:
    stage: route
    method: hard
    env_id: Empty-5x5
    total_timesteps: 20480
    eval_every: 10240
    checkpoint_every: 1
    seed: 1
    horizon: 5
  eval_empty_hard_h5_s1:
    stage: route_evaluate
    inputs: {policy: route_empty_hard_h5_s1}
    episodes: 50
    mode: sampled
    seed: 1
  route_empty_hard_h20_s1:
    stage: route
    method: hard
    env_id: Empty-5x5
    total_timesteps: 20480
    eval_every: 10240
    checkpoint_every: 1
    seed: 1
    horizon: 20
  eval_empty_hard_h20_s1:
    stage: route_evaluate
    inputs: {policy: route_empty_hard_h20_s1}
    episodes: 50
    mode: sampled
    seed: 1
  route_empty_hard_ac0_s1:
    stage: route
    method: hard
    env_id: Empty-5x5
    total_timesteps: 20480
    eval_every: 10240
    checkpoint_every: 1
    seed: 1
    usage_coef: 0.0
  eval_empty_hard_ac0_s1:
    stage: route_evaluate
    inputs: {policy: route_empty_hard_ac0_s1}
    episodes: 50
    mode: sampled
    seed: 1
  route_empty_hard_k3_s1:
    stage: route
    method: hard
    env_id: Empty-5x5
    total_timesteps: 20480
    eval_every: 10240
    checkpoint_every: 1
    seed: 1
    k: 3
  eval_empty_hard_k3_s1:
    stage: route_evaluate
    inputs: {policy: route_empty_hard_k3_s1}
    episodes: 50
    mode: sampled
    seed: 1
  route_empty_hard_k9_s1:
    stage: route
    method: hard
    env_id: Empty-5x5
    total_timesteps: 20480
    eval_every: 10240
    checkpoint_every: 1
    seed: 1
    k: 9
  eval_empty_hard_k9_s1:
    stage: route_evaluate
    inputs: {policy: route_empty_hard_k9_s1}
    episodes: 50
    mode: sampled
    seed: 1
  route_empty_hard_switch_s1:
    stage: route
    method: hard
    env_id: Empty-5x5
    total_timesteps: 20480
    eval_every: 10240
    checkpoint_every: 1
    seed: 1
    switch_penalty: 0.05
  eval_empty_hard_switch_s1:
    stage: route_evaluate
    inputs: {policy: route_empty_hard_switch_s1}
    episodes: 50
    mode: sampled
    seed: 1
  route_distill_empty_s1:
    stage: route_distill
    inputs: {soft: route_empty_soft_s1}
    imitation_steps: 4096
    seed: 1
  eval_empty_soft2hard_distilled_s1:
    stage: route_evaluate
    inputs: {policy: route_distill_empty_s1}
    episodes: 50
    mode: sampled
    seed: 1
  route_empty_soft2hard_s1:
    stage: route
    method: hard
    env_id: Empty-5x5
    inputs: {start: route_distill_empty_s1}
    total_timesteps: 6144
    eval_every: 6144
    checkpoint_every: 1
    seed: 1
  eval_empty_soft2hard_s1:
    stage: route_evaluate
    inputs: {policy: route_empty_soft2hard_s1}
    episodes: 50
    mode: sampled
    seed: 1
