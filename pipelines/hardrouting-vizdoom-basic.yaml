description: >-
  Section 5.7 on ViZDoom basic at a budget where PPO starts to learn: hard routing (K=6, H=10, usage-threshold
  penalty) vs soft MoE vs soft top-2, each 40,960 env steps (20 updates of the chapter's 8 x 256 = 2048 steps),
  the chapter's CNN for the router and every unit, Table 5.7 preprocessing (84x84 greyscale in [0,1], 4 stacked
  frames, 8 button combinations), training rewards scaled by 0.01 (as in pipelines/hardrouting-vizdoom.yaml).
  REDUCED BUDGET, 1 SEED: on 2 shared cores the soft MoE trains at about 20-35 steps/s (it forwards and
  back-propagates all six CNNs on every step), so one seed of the three methods is what fits a session; more
  seeds are more values of the matrix's seed axis below; the chapter's budget is --set 'route_*.total_timesteps=1000000'. Evaluation: 10 greedy
  episodes per run (the chapter's protocol: greedy, max length 2000). The four-scenario, 3-seed table at one
  512-step update is reports/hardrouting-vizdoom.
seed: 0
stages:
  route_basic_long:
    stage: route
    name: "route_basic_long_{method}"
    matrix: {method: [hard, soft, topk], seed: [1]}
    env_id: synth/VizdoomBasic-v0
    architecture: nature
    total_timesteps: 40960
    n_steps: 256
    reward_scale: 0.01
    checkpoint_every: 2
    eval_episodes: 0
  eval_basic_long:
    stage: route_evaluate
    name: "eval_basic_long_{method}"
    matrix: {method: [hard, soft, topk], seed: [1]}
    inputs: {policy: route_basic_long}
    episodes: 10
    mode: greedy
