description: >-
  Section 5.7 on ViZDoom basic at a budget where PPO starts to learn: hard routing (K=6, H=10, usage-threshold
  penalty) vs soft MoE vs soft top-2, each 40,960 env steps (20 updates of the chapter's 8 x 256 = 2048 steps),
  3 seeds, the chapter's CNN for the router and every unit, Table 5.7 preprocessing (84x84 greyscale in [0,1], 4
  stacked frames, 8 button combinations), training rewards scaled by 0.01 (as in pipelines/hardrouting-vizdoom.yaml).
  REDUCED BUDGET: on 2 shared cores the soft MoE trains at about 20-35 steps/s (it forwards and back-propagates
  all six CNNs on every step), so one seed of the three methods (about an hour) is what fits beside other work;
  the committed reports/hardrouting-vizdoom-basic ran seed 1 only (`synth run eval_basic_long_hard_s1
  eval_basic_long_soft_s1 eval_basic_long_topk_s1`). The routing campaign's ViZDoom item (docs/CAMPAIGNS.md) runs
  the 3 seeds at 102,400 steps (hard routing was still rising at 40,960); the chapter's budget is --set
  'route_*.total_timesteps=1000000'. Evaluation: 10 greedy episodes per run (the chapter's protocol: greedy, max
  length 2000). The four-scenario, 3-seed table at one 512-step update is reports/hardrouting-vizdoom.
seed: 0
stages:
  route_basic_long:
    stage: route
    name: "route_basic_long_{method}"
    matrix: {method: [hard, soft, topk], seed: [1, 2, 3]}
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
    matrix: {method: [hard, soft, topk], seed: [1, 2, 3]}
    inputs: {policy: route_basic_long}
    episodes: 10
    mode: greedy
report:
  replication:
    section: "5.7"
    # the chapter's budget (1M env steps per run, Table 5.2); 40,960 (the file's) and 102,400 (the campaign's) are reduced
    budgets: ["route_*.total_timesteps=1000000"]
    # Table 5.8's ViZDoom numbers are read as success rates in % (a return of 98.2 cannot be told from one here, but
    # Deadly Corridor's 72.3 and Health Gathering's 84.6 are far below those scenarios' returns): success_pct
    claims:
      - {claim: "ViZDoom basic: soft MoE's success", kind: level, paper: 98.2, paper_text: "98.2 ± 1.4% (Table 5.8)", rows: ["route:eval_basic_long_soft:success_pct"]}
      - {claim: "ViZDoom basic: soft top-2's success", kind: level, paper: 97.8, paper_text: "97.8 ± 1.1% (Table 5.8)", rows: ["route:eval_basic_long_topk:success_pct"]}
      - {claim: "ViZDoom basic: hard routing's success", kind: level, paper: 96.5, paper_text: "96.5 ± 0.8% (Table 5.8)", rows: ["route:eval_basic_long_hard:success_pct"]}
      - {claim: "ViZDoom basic: hard routing's success as a share of soft MoE's", kind: ratio, paper: 98.3, paper_text: "98.3% (96.5 of 98.2, Table 5.8)", rows: ["route:eval_basic_long_hard:success_pct", "route:eval_basic_long_soft:success_pct"]}
      - {claim: "ViZDoom basic: hard routing's usage entropy", kind: level, paper: 0.72, paper_text: "0.72 ± 0.09 (Table 5.10)", rows: ["route:eval_basic_long_hard:usage_entropy"]}
      - {claim: "ViZDoom basic: hard routing's switch rate", kind: level, paper: 0.096, paper_text: "0.096 (Table 5.10)", rows: ["route:eval_basic_long_hard:switch_rate"]}
