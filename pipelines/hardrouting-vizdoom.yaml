description: >-
  Section 5.7 on ViZDoom, all four scenarios (Table 5.7 preprocessing: 84x84 greyscale in [0,1], 4 stacked
  frames, 8 button combinations; the chapter's CNN for the router and every unit): hard routing (K=6, H=10,
  usage-threshold penalty) vs soft MoE vs soft top-2, PPO at the chapter's hyperparameters except the rollout,
  3 seeds. TINY BUDGET for 2 shared CPU cores: one PPO update of 512 env steps per run (8 envs x 64 steps, not
  the chapter's 2048; the train steps/s column gives what the chapter's 1M steps would cost here), so no method learns and the return and success columns are those of barely
  trained policies: only the compute and routing columns carry information. Training rewards scaled by 0.01
  (reward_scale; evaluation returns are in the scenario's own units): at 1.0 the value loss of the soft MoE
  (V = sum_i w_i V_i) drives its router to one-hot weights within that one update (the row
  eval_basic_soft_rs1 keeps the unscaled setting to show it). The chapter's budget is --set
  'route_*.total_timesteps=1000000' --set 'route_*.n_steps=256'. Evaluation: 3 greedy episodes per run (the
  chapter's protocol, max length 2000). One longer row: basic, hard routing only, 40,960 steps (20 updates of the
  chapter's 2048 steps), 1 seed, 10 greedy episodes (the soft MoE trains at a fifth of hard routing's steps/s here,
  so its 40,960 steps did not fit the session; the other methods are two more values of the node's matrix).
seed: 0
stages:
  route_basic: &route
    stage: route
    name: "route_basic_{method}"
    matrix: {method: [hard, soft, topk], seed: [1, 2, 3]}
    env_id: synth/VizdoomBasic-v0
    architecture: nature
    total_timesteps: 512
    n_steps: 64
    reward_scale: 0.01
    log_every: 1
    eval_episodes: 0
  eval_basic: &eval
    stage: route_evaluate
    name: "eval_basic_{method}"
    matrix: {method: [hard, soft, topk], seed: [1, 2, 3]}
    inputs: {policy: route_basic}
    episodes: 3
    mode: greedy
  route_deadlycorridor: {<<: *route, name: "route_deadlycorridor_{method}", env_id: synth/VizdoomDeadlyCorridor-v0}
  eval_deadlycorridor: {<<: *eval, name: "eval_deadlycorridor_{method}", inputs: {policy: route_deadlycorridor}}
  route_healthgathering: {<<: *route, name: "route_healthgathering_{method}", env_id: synth/VizdoomHealthGathering-v0}
  eval_healthgathering: {<<: *eval, name: "eval_healthgathering_{method}", inputs: {policy: route_healthgathering}}
  route_defendthecenter: {<<: *route, name: "route_defendthecenter_{method}", env_id: synth/VizdoomDefendTheCenter-v0}
  eval_defendthecenter: {<<: *eval, name: "eval_defendthecenter_{method}", inputs: {policy: route_defendthecenter}}
  # ---- the router saturation of unscaled rewards: soft MoE on basic at reward_scale 1.0 ----
  route_basic_soft_rs1: {<<: *route, name: "route_basic_soft_rs1", matrix: {seed: [1]}, method: soft, reward_scale: 1.0}
  eval_basic_soft_rs1: {<<: *eval, name: "eval_basic_soft_rs1", matrix: {seed: [1]}, inputs: {policy: route_basic_soft_rs1}}
  # ---- one scenario at a budget where PPO starts to learn: basic, hard routing, 40,960 steps (20 updates of 8 x 256), 1 seed ----
  route_basic_long: {<<: *route, name: "route_basic_long_{method}", matrix: {method: [hard], seed: [1]}, total_timesteps: 40960, n_steps: 256,
                     checkpoint_every: 2}
  eval_basic_long: {<<: *eval, name: "eval_basic_long_{method}", matrix: {method: [hard], seed: [1]}, inputs: {policy: route_basic_long},
                    episodes: 10}
report:
  notes:
    - >-
      All rows were rerun with the current shared trainer (after the forced-return fix) and the executor's return
      heads (synth/graph/returning.py); none of these rows learns returns (k_min = k_max = H).
