description: >-
  Section 5.7 on Procgen heist and coinrun (Table 5.7: 64x64 RGB x 4 frames in [0,1], Procgen's default
  distribution, its 15 actions; the chapter's CNN): hard routing (K=6, H=10, usage-threshold penalty) vs soft MoE
  vs soft top-2. Procgen comes from procgen2 installed without its stale pins (make procgen). TINY BUDGET for 2
  shared CPU cores: 2,048 env steps per run, one seed (compute and routing columns only); the chapter's 1M steps
  are --set 'route_*.total_timesteps=1000000'. Evaluation: 5 greedy episodes per run, max length 2000.
seed: 0
stages:
  route_heist_hard_s1:
    stage: route
    method: hard
    env_id: synth/ProcgenHeist-v0
    architecture: nature
    total_timesteps: 2048
    checkpoint_every: 1
    seed: 1
  eval_heist_hard_s1:
    stage: route_evaluate
    inputs: {policy: route_heist_hard_s1}
    episodes: 5
    mode: greedy
    seed: 1
  route_heist_soft_s1:
    stage: route
    method: soft
    env_id: synth/ProcgenHeist-v0
    architecture: nature
    total_timesteps: 2048
    checkpoint_every: 1
    seed: 1
  eval_heist_soft_s1:
    stage: route_evaluate
    inputs: {policy: route_heist_soft_s1}
    episodes: 5
    mode: greedy
    seed: 1
  route_heist_topk_s1:
    stage: route
    method: topk
    env_id: synth/ProcgenHeist-v0
    architecture: nature
    total_timesteps: 2048
    checkpoint_every: 1
    seed: 1
  eval_heist_topk_s1:
    stage: route_evaluate
    inputs: {policy: route_heist_topk_s1}
    episodes: 5
    mode: greedy
    seed: 1
  route_coinrun_hard_s1:
    stage: route
    method: hard
    env_id: synth/ProcgenCoinrun-v0
    architecture: nature
    total_timesteps: 2048
    checkpoint_every: 1
    seed: 1
  eval_coinrun_hard_s1:
    stage: route_evaluate
    inputs: {policy: route_coinrun_hard_s1}
    episodes: 5
    mode: greedy
    seed: 1
  route_coinrun_soft_s1:
    stage: route
    method: soft
    env_id: synth/ProcgenCoinrun-v0
    architecture: nature
    total_timesteps: 2048
    checkpoint_every: 1
    seed: 1
  eval_coinrun_soft_s1:
    stage: route_evaluate
    inputs: {policy: route_coinrun_soft_s1}
    episodes: 5
    mode: greedy
    seed: 1
  route_coinrun_topk_s1:
    stage: route
    method: topk
    env_id: synth/ProcgenCoinrun-v0
    architecture: nature
    total_timesteps: 2048
    checkpoint_every: 1
    seed: 1
  eval_coinrun_topk_s1:
    stage: route_evaluate
    inputs: {policy: route_coinrun_topk_s1}
    episodes: 5
    mode: greedy
    seed: 1
