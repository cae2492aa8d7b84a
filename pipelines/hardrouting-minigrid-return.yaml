description: >-
  Learned early returns under hard routing (k_min < k_max; Section 5.7's Table 5.10 forced returns and an
  H / k_min ablation) on MiniGrid KeyCorridorS3R1 over the synthesis route's pool (hardrouting-minigrid's: the
  quick chain's distilled graph, same nodes, same keys), the same PPO numbers and budget as hardrouting-minigrid
  (20,480 env steps per run, REDUCED: 2 shared cores; the chapter's 1M is --set 'route_*.total_timesteps=1000000'),
  3 seeds. Each unit's return head is the shared trainer's (GraphPPO, k_min): from k_min steps into a call it may
  return, at k_max = H the return is forced. Rows: H=10 with k_min 1 and 5, H=20 with k_min 5; the fixed-commitment
  reference (k_min = k_max = 10, every completed call forced) is hardrouting-minigrid's route_pool_hard /
  eval_pool_hard (the rows *_h10_fixed: the same configs, so the same runs). Evaluated
  by route_evaluate through the executor with each unit's return head (50 sampled episodes per seed, the
  reference mode, and 50 greedy: a return where its probability exceeds 0.5), so forced returns are counted in
  evaluation as well as in training. Issue 29's termination objective (rows route_xi_*, route_critic_*,
  route_centred_*, at the end; not run yet): a deliberation cost xi on the termination advantage, the units'
  critics bootstrapped from the router's value where a call returns, and the critics' mean gap centred.
seed: 0
stages:
  # ---- the synthesis route (pipelines/quick.yaml's nodes, unchanged): teacher -> ... -> distilled graph ----
  teacher:  # the quick chain's recipe (Unlock 60k, then S3R1 until a 20-episode validation reaches 95%)
    env_id: MiniGrid-KeyCorridorS3R1-v0
    t_max: 200
    architecture: cnn
    curriculum:
      - {env_id: MiniGrid-Unlock-v0, steps: 60000}
      - {env_id: MiniGrid-KeyCorridorS3R1-v0, steps: 740000}
    stop_at_success: 0.95
    n_steps: 512
    ent_coef: 0.01
    n_epochs: 4
    batch_size: 256
    validate_every: 20000
    validate_episodes: 20
    eval_episodes: 50
  rollouts: {frames: 5000}
  saliency: {norm: max}
  regimes: {ks: [2, 3, 4], silhouette_sample: 3000}
  distill: {specialist_steps: 800, router_steps: 800}
  route_return: &route
    stage: route
    name: "route_ret_h{horizon}_kmin{k_min}"
    matrix: {horizon: [10], k_min: [1, 5], seed: [1, 2, 3]}
    method: hard
    inputs: {pool: distill}
    env_id: MiniGrid-KeyCorridorS3R1-v0
    t_max: 200
    total_timesteps: 20480
    eval_every: 20480
    log_every: 1
  eval_return: &eval
    stage: route_evaluate
    name: "eval_ret_h{horizon}_kmin{k_min}"
    matrix: {horizon: [10], k_min: [1, 5], seed: [1, 2, 3]}
    inputs: {policy: route_return}
    episodes: 50
    mode: sampled
  route_return_h20: {<<: *route, matrix: {horizon: [20], k_min: [5], seed: [1, 2, 3]}}
  eval_return_h20: {<<: *eval, matrix: {horizon: [20], k_min: [5], seed: [1, 2, 3]}, inputs: {policy: route_return_h20}}
  eval_return_greedy: {<<: *eval, name: "eval_ret_h{horizon}_kmin{k_min}_greedy", mode: greedy}
  # fixed commitment (k_min = k_max = 10): hardrouting-minigrid's route_pool_hard / eval_pool_hard, same configs, same keys
  route_fixed: {<<: *route, name: "route_ret_h10_fixed", matrix: {seed: [1, 2, 3]}}
  eval_fixed: {<<: *eval, name: "eval_ret_h10_fixed", matrix: {seed: [1, 2, 3]}, inputs: {policy: route_fixed}}
  # ---- issue 29: the termination objective. Not run yet (2 shared cores); `synth run -p hardrouting-minigrid-return
  # 'route_xi_*' 'eval_xi_*' 'route_critic_*' 'eval_critic_*' 'route_centred_*' 'eval_centred_*'`. xi: the deliberation
  # cost, a margin on the termination advantage V_router - V_unit (the return rows' raw advantages; values here are
  # ~0.3-0.6, so 0.02 is small and 0.1 large); critic: a unit's segment bootstraps from the router's value where its
  # call returns (unit_bootstrap: router) so both critics fit the graph's discounted return; centred: the rollout's
  # mean gap over its decision states taken off. Each sampled (the reference) and greedy.
  route_xi: &route_xi
    <<: *route
    name: "route_xi_h{horizon}_kmin{k_min}_xi{deliberation_cost}"
    matrix: {horizon: [10], k_min: [1, 5], deliberation_cost: [0.02, 0.1], seed: [1, 2, 3]}
  eval_xi: &eval_xi
    <<: *eval
    name: "eval_xi_h{horizon}_kmin{k_min}_xi{deliberation_cost}"
    matrix: {horizon: [10], k_min: [1, 5], deliberation_cost: [0.02, 0.1], seed: [1, 2, 3]}
    inputs: {policy: route_xi}
  eval_xi_greedy: {<<: *eval_xi, name: "eval_xi_h{horizon}_kmin{k_min}_xi{deliberation_cost}_greedy", mode: greedy}
  route_critic:
    <<: *route_xi
    name: "route_critic_h{horizon}_kmin{k_min}_xi{deliberation_cost}"
    matrix: {horizon: [10], k_min: [1, 5], deliberation_cost: [0.0, 0.02, 0.1], seed: [1, 2, 3]}
    unit_bootstrap: router
  eval_critic: &eval_critic
    <<: *eval
    name: "eval_critic_h{horizon}_kmin{k_min}_xi{deliberation_cost}"
    matrix: {horizon: [10], k_min: [1, 5], deliberation_cost: [0.0, 0.02, 0.1], seed: [1, 2, 3]}
    inputs: {policy: route_critic}
  eval_critic_greedy: {<<: *eval_critic, name: "eval_critic_h{horizon}_kmin{k_min}_xi{deliberation_cost}_greedy", mode: greedy}
  route_centred:
    <<: *route_xi
    name: "route_centred_h{horizon}_kmin{k_min}_xi{deliberation_cost}"
    matrix: {horizon: [10], k_min: [5], deliberation_cost: [0.0, 0.02], seed: [1, 2, 3]}
    centre_return_gap: true
  eval_centred: &eval_centred
    <<: *eval
    name: "eval_centred_h{horizon}_kmin{k_min}_xi{deliberation_cost}"
    matrix: {horizon: [10], k_min: [5], deliberation_cost: [0.0, 0.02], seed: [1, 2, 3]}
    inputs: {policy: route_centred}
  eval_centred_greedy: {<<: *eval_centred, name: "eval_centred_h{horizon}_kmin{k_min}_xi{deliberation_cost}_greedy", mode: greedy}
