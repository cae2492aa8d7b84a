description: >-
  Section 5.7 on ViZDoom (Table 5.7 preprocessing: 84x84 greyscale in [0,1], 4 stacked frames, 8 button
  combinations; the chapter's CNN for the router and every unit): hard routing (K=6, H=10, usage-threshold
  penalty) vs soft MoE vs soft top-2, PPO at the chapter's hyperparameters. TINY BUDGET for 2 shared CPU cores:
  2,048 env steps (one PPO update) per run, one seed, so only the compute and routing columns mean anything; the
  chapter's 1M steps and 3 seeds are --set 'route_*.total_timesteps=1000000' plus _s2/_s3 nodes (or a matrix
  once #12 lands). Evaluation: 5 greedy episodes per run (the chapter's protocol, max length 2000).
seed: 0
stages:
  route_basic_hard_s1:
    stage: route
    method: hard
    env_id: synth/VizdoomBasic-v0
    architecture: nature
    total_timesteps: 2048
    checkpoint_every: 1
    seed: 1
  eval_basic_hard_s1:
    stage: route_evaluate
    inputs: {policy: route_basic_hard_s1}
    episodes: 5
    mode: greedy
    seed: 1
  route_basic_soft_s1:
    stage: route
    method: soft
    env_id: synth/VizdoomBasic-v0
    architecture: nature
    total_timesteps: 2048
    checkpoint_every: 1
    seed: 1
  eval_basic_soft_s1:
    stage: route_evaluate
    inputs: {policy: route_basic_soft_s1}
    episodes: 5
    mode: greedy
    seed: 1
  route_basic_topk_s1:
    stage: route
    method: topk
    env_id: synth/VizdoomBasic-v0
    architecture: nature
    total_timesteps: 2048
    checkpoint_every: 1
    seed: 1
  eval_basic_topk_s1:
    stage: route_evaluate
    inputs: {policy: route_basic_topk_s1}
    episodes: 5
    mode: greedy
    seed: 1
  route_deadlycorridor_hard_s1:
    stage: route
    method: hard
    env_id: synth/VizdoomDeadlyCorridor-v0
    architecture: nature
    total_timesteps: 2048
    checkpoint_every: 1
    seed: 1
  eval_deadlycorridor_hard_s1:
    stage: route_evaluate
    inputs: {policy: route_deadlycorridor_hard_s1}
    episodes: 5
    mode: greedy
    seed: 1
  route_deadlycorridor_soft_s1:
    stage: route
    method: soft
    env_id: synth/VizdoomDeadlyCorridor-v0
    architecture: nature
    total_timesteps: 2048
    checkpoint_every: 1
    seed: 1
  eval_deadlycorridor_soft_s1:
    stage: route_evaluate
    inputs: {policy: route_deadlycorridor_soft_s1}
    episodes: 5
    mode: greedy
    seed: 1
  route_deadlycorridor_topk_s1:
    stage: route
    method: topk
    env_id: synth/VizdoomDeadlyCorridor-v0
    architecture: nature
    total_timesteps: 2048
    checkpoint_every: 1
    seed: 1
  eval_deadlycorridor_topk_s1:
    stage: route_evaluate
    inputs: {policy: route_deadlycorridor_topk_s1}
    episodes: 5
    mode: greedy
    seed: 1
  route_healthgathering_hard_s1:
    stage: route
    method: hard
    env_id: synth/VizdoomHealthGathering-v0
    architecture: nature
    total_timesteps: 2048
    checkpoint_every: 1
    seed: 1
  eval_healthgathering_hard_s1:
    stage: route_evaluate
    inputs: {policy: route_healthgathering_hard_s1}
    episodes: 5
    mode: greedy
    seed: 1
  route_healthgathering_soft_s1:
    stage: route
    method: soft
    env_id: synth/VizdoomHealthGathering-v0
    architecture: nature
    total_timesteps: 2048
    checkpoint_every: 1
    seed: 1
  eval_healthgathering_soft_s1:
    stage: route_evaluate
    inputs: {policy: route_healthgathering_soft_s1}
    episodes: 5
    mode: greedy
    seed: 1
  route_healthgathering_topk_s1:
    stage: route
    method: topk
    env_id: synth/VizdoomHealthGathering-v0
    architecture: nature
    total_timesteps: 2048
    checkpoint_every: 1
    seed: 1
  eval_healthgathering_topk_s1:
    stage: route_evaluate
    inputs: {policy: route_healthgathering_topk_s1}
    episodes: 5
    mode: greedy
    seed: 1
  route_defendthecenter_hard_s1:
    stage: route
    method: hard
    env_id: synth/VizdoomDefendTheCenter-v0
    architecture: nature
    total_timesteps: 2048
    checkpoint_every: 1
    seed: 1
  eval_defendthecenter_hard_s1:
    stage: route_evaluate
    inputs: {policy: route_defendthecenter_hard_s1}
    episodes: 5
    mode: greedy
    seed: 1
  route_defendthecenter_soft_s1:
    stage: route
    method: soft
    env_id: synth/VizdoomDefendTheCenter-v0
    architecture: nature
    total_timesteps: 2048
    checkpoint_every: 1
    seed: 1
  eval_defendthecenter_soft_s1:
    stage: route_evaluate
    inputs: {policy: route_defendthecenter_soft_s1}
    episodes: 5
    mode: greedy
    seed: 1
  route_defendthecenter_topk_s1:
    stage: route
    method: topk
    env_id: synth/VizdoomDefendTheCenter-v0
    architecture: nature
    total_timesteps: 2048
    checkpoint_every: 1
    seed: 1
  eval_defendthecenter_topk_s1:
    stage: route_evaluate
    inputs: {policy: route_defendthecenter_topk_s1}
    episodes: 5
    mode: greedy
    seed: 1
