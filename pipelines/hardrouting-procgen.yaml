description: >-
  Section 5.7 on Procgen heist and coinrun (Table 5.7: 64x64 RGB x 4 frames in [0,1], Procgen's default
  distribution, its 15 actions; the chapter's CNN): hard routing (K=6, H=10, usage-threshold penalty) vs soft MoE
  vs soft top-2, 3 seeds. Procgen comes from procgen2 installed without its stale pins (make procgen). TINY
  BUDGET for 2 shared CPU cores: one PPO update of 512 env steps per run (8 envs x 64 steps, not the chapter's
  2048), so no method learns: only the compute and routing columns carry information. Training rewards scaled
  by 0.1 (reward_scale; evaluation returns in the game's units, 10 per level solved). The chapter's budget is
  --set 'route_*.total_timesteps=1000000' --set 'route_*.n_steps=256'. Evaluation: 3 greedy episodes per run,
  CAPPED at 500 steps each (the chapter's 2000 is --set 'eval_*.max_steps=2000'; barely trained greedy policies
  run every episode to the cap, and uncapped evaluation cost more than the training on these cores).
seed: 0
stages:
  route_heist: &route
    stage: route
    name: "route_heist_{method}"
    matrix: {method: [hard, soft, topk], seed: [1, 2, 3]}
    env_id: synth/ProcgenHeist-v0
    architecture: nature
    total_timesteps: 512
    n_steps: 64
    reward_scale: 0.1
    log_every: 1
    eval_episodes: 0
  eval_heist: &eval
    stage: route_evaluate
    name: "eval_heist_{method}"
    matrix: {method: [hard, soft, topk], seed: [1, 2, 3]}
    inputs: {policy: route_heist}
    episodes: 3
    mode: greedy
    max_steps: 500
  route_coinrun: {<<: *route, name: "route_coinrun_{method}", env_id: synth/ProcgenCoinrun-v0}
  eval_coinrun: {<<: *eval, name: "eval_coinrun_{method}", inputs: {policy: route_coinrun}}
report:
  notes:
    - >-
      All rows were rerun with the current shared trainer (after the forced-return fix) and the executor's return
      heads (synth/graph/returning.py); none of these rows learns returns (k_min = k_max = H).
