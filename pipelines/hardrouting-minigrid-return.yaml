description: >-
  Learned early returns under hard routing (issue 29; Section 5.7's Table 5.10 forced returns) on two synthesis
  pools: MiniGrid KeyCorridorS3R1's (the quick chain's distilled graph: pipelines/quick.yaml's nodes, same keys)
  and UnlockPickup's (pipelines/hardrouting-keycorridor-unlockpickup.yaml's chain over the committed
  zoo/unlockpickup-seed0 teacher, same keys), each unit under a fresh router, the chapter's PPO numbers (Adam 3e-4,
  2048 steps per update, minibatch 32, 4 epochs), 3 seeds. Each unit's return head is the shared trainer's
  (GraphPPO, k_min): from k_min steps into a call it may return, at k_max = H the return is forced. BUDGET: where
  fixed H=10 has reached its plateau (issue 29's bar), not the chapter's 1M (one --set away: --set
  'route_*.total_timesteps=1000000'): KeyCorridorS3R1 102,400 steps (fixed H=10 trains at 99-100% success from
  its first updates on this pool; 102,400 is also where hardrouting-minigrid's budget row reached 99%, and where
  the return heads' rates had settled in a seed-1 trial), UnlockPickup 61,440 (twice the 30,720 at which fixed
  H=10 read 91% in reports/hardrouting-keycorridor-unlockpickup). Rows: fixed commitment (k_min = k_max = 10);
  learned returns with k_min 1 and 5 at H=10 and k_min 5 at H=20 (option-critic's advantage V_router - V_unit,
  no cost); a deliberation cost xi on that advantage (values here are ~0.3-0.9, so 0.02 is small, 0.1 large);
  comparable critics (unit_bootstrap: router: a unit's segment bootstraps from the router's value where its call
  returns, so both critics fit the graph's discounted return), with and without xi; the critics' mean gap centred.
  Evaluated by route_evaluate through the executor with each unit's return head, 50 sampled episodes per seed
  (the reference mode) and 50 greedy (a return where its probability exceeds 0.5). Each pool's units alone
  (evaluate.unit: the unit without its router, 50 episodes, sampled and greedy) say what a return can gain.
seed: 0
stages:
  # ---- the synthesis route (pipelines/quick.yaml's nodes, unchanged): teacher -> ... -> distilled graph ----
  teacher:  # the quick chain's recipe (Unlock 60k, then S3R1 until a 20-episode validation reaches 95%)
    seed: 1  # as quick's: under the vendor-neutral profile seed 0 never finds the ball (pipelines/quick.yaml)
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
  # ---- UnlockPickup: hardrouting-keycorridor-unlockpickup's chain, unchanged (the committed teacher, loaded) ----
  teacher_up:
    stage: teacher
    env_id: MiniGrid-UnlockPickup-v0
    t_max: 500
    architecture: cnn
    curriculum:
      - {env_id: MiniGrid-Unlock-v0, steps: 500000}
      - {env_id: MiniGrid-UnlockPickup-v0, steps: 2500000}
    ent_coef: 0.01
    n_epochs: 4
    batch_size: 256
    load: zoo/unlockpickup-seed0/teacher.zip
  rollouts_up: {stage: rollouts, frames: 76000, inputs: {teacher: teacher_up}}
  saliency_up: {stage: saliency, norm: max, inputs: {teacher: teacher_up, rollouts: rollouts_up}}
  regimes_up: {stage: regimes, feature: saliency, inputs: {rollouts: rollouts_up, saliency: saliency_up}}
  distill_up: {stage: distill, inputs: {teacher: teacher_up, rollouts: rollouts_up, regimes: regimes_up}}
  # ---- each pool's units alone (no router): how much of the task one unit solves by itself ----
  units_alone: &alone
    stage: evaluate
    name: "units_alone_u{unit}"
    matrix: {unit: [0, 1, 2, 3]}
    inputs: {student: distill, teacher: teacher}
    episodes: 50
    mode: sampled
    strip_frames: 0
  units_alone_up: {<<: *alone, name: "units_alone_up_u{unit}", inputs: {student: distill_up, teacher: teacher_up}}
  # ---- KeyCorridorS3R1's pool, 102,400 steps ----
  route_return: &route
    stage: route
    name: "route_ret_h{horizon}_kmin{k_min}"
    matrix: {horizon: [10], k_min: [1, 5], seed: [1, 2, 3]}
    method: hard
    inputs: {pool: distill}
    env_id: MiniGrid-KeyCorridorS3R1-v0
    t_max: 200
    total_timesteps: 102400
    eval_every: 102400
    log_every: 1
  eval_return: &eval
    stage: route_evaluate
    name: "eval_ret_h{horizon}_kmin{k_min}"
    matrix: {horizon: [10], k_min: [1, 5], seed: [1, 2, 3]}
    inputs: {policy: route_return}
    episodes: 50
    mode: sampled
  eval_return_greedy: {<<: *eval, name: "eval_ret_h{horizon}_kmin{k_min}_greedy", mode: greedy}
  route_return_h20: {<<: *route, matrix: {horizon: [20], k_min: [5], seed: [1, 2, 3]}}
  eval_return_h20: {<<: *eval, matrix: {horizon: [20], k_min: [5], seed: [1, 2, 3]}, inputs: {policy: route_return_h20}}
  route_fixed: {<<: *route, name: "route_ret_h10_fixed", matrix: {seed: [1, 2, 3]}}
  eval_fixed: {<<: *eval, name: "eval_ret_h10_fixed", matrix: {seed: [1, 2, 3]}, inputs: {policy: route_fixed}}
  eval_fixed_greedy: {<<: *eval, name: "eval_ret_h10_fixed_greedy", matrix: {seed: [1, 2, 3]}, inputs: {policy: route_fixed}, mode: greedy}
  route_xi: &route_xi
    <<: *route
    name: "route_xi_h{horizon}_kmin{k_min}_xi{deliberation_cost}"
    matrix: {horizon: [10], k_min: [5], deliberation_cost: [0.02, 0.1], seed: [1, 2, 3]}
  eval_xi: &eval_xi
    <<: *eval
    name: "eval_xi_h{horizon}_kmin{k_min}_xi{deliberation_cost}"
    matrix: {horizon: [10], k_min: [5], deliberation_cost: [0.02, 0.1], seed: [1, 2, 3]}
    inputs: {policy: route_xi}
  eval_xi_greedy: {<<: *eval_xi, name: "eval_xi_h{horizon}_kmin{k_min}_xi{deliberation_cost}_greedy", mode: greedy}
  route_critic: &route_critic
    <<: *route_xi
    name: "route_critic_h{horizon}_kmin{k_min}_xi{deliberation_cost}"
    matrix: {horizon: [10], k_min: [1, 5], deliberation_cost: [0.0], seed: [1, 2, 3]}
    unit_bootstrap: router
  eval_critic: &eval_critic
    <<: *eval
    name: "eval_critic_h{horizon}_kmin{k_min}_xi{deliberation_cost}"
    matrix: {horizon: [10], k_min: [1, 5], deliberation_cost: [0.0], seed: [1, 2, 3]}
    inputs: {policy: route_critic}
  eval_critic_greedy: {<<: *eval_critic, name: "eval_critic_h{horizon}_kmin{k_min}_xi{deliberation_cost}_greedy", mode: greedy}
  route_critic_xi: {<<: *route_critic, matrix: {horizon: [10], k_min: [5], deliberation_cost: [0.02], seed: [1, 2, 3]}}
  eval_critic_xi: &eval_critic_xi {<<: *eval_critic, matrix: {horizon: [10], k_min: [5], deliberation_cost: [0.02], seed: [1, 2, 3]},
                                   inputs: {policy: route_critic_xi}}
  eval_critic_xi_greedy: {<<: *eval_critic_xi, name: "eval_critic_h{horizon}_kmin{k_min}_xi{deliberation_cost}_greedy", mode: greedy}
  route_centred:
    <<: *route_xi
    name: "route_centred_h{horizon}_kmin{k_min}_xi{deliberation_cost}"
    matrix: {horizon: [10], k_min: [5], deliberation_cost: [0.0], seed: [1, 2, 3]}
    centre_return_gap: true
  eval_centred: &eval_centred
    <<: *eval
    name: "eval_centred_h{horizon}_kmin{k_min}_xi{deliberation_cost}"
    matrix: {horizon: [10], k_min: [5], deliberation_cost: [0.0], seed: [1, 2, 3]}
    inputs: {policy: route_centred}
  eval_centred_greedy: {<<: *eval_centred, name: "eval_centred_h{horizon}_kmin{k_min}_xi{deliberation_cost}_greedy", mode: greedy}
  # ---- UnlockPickup's pool, 61,440 steps (t_max 500) ----
  route_up_fixed: &route_up {<<: *route, name: "route_up_h10_fixed", matrix: {seed: [1, 2, 3]}, inputs: {pool: distill_up},
                             env_id: MiniGrid-UnlockPickup-v0, t_max: 500, total_timesteps: 61440, eval_every: 61440}
  eval_up_fixed: &eval_up {<<: *eval, name: "eval_up_h10_fixed", matrix: {seed: [1, 2, 3]}, inputs: {policy: route_up_fixed}}
  eval_up_fixed_greedy: {<<: *eval_up, name: "eval_up_h10_fixed_greedy", mode: greedy}
  route_up_return: {<<: *route_up, name: "route_up_ret_h{horizon}_kmin{k_min}", matrix: {horizon: [10], k_min: [5], seed: [1, 2, 3]}}
  eval_up_return: &eval_up_return {<<: *eval, name: "eval_up_ret_h{horizon}_kmin{k_min}", matrix: {horizon: [10], k_min: [5], seed: [1, 2, 3]},
                                   inputs: {policy: route_up_return}}
  eval_up_return_greedy: {<<: *eval_up_return, name: "eval_up_ret_h{horizon}_kmin{k_min}_greedy", mode: greedy}
  route_up_xi: {<<: *route_up, name: "route_up_xi_h{horizon}_kmin{k_min}_xi{deliberation_cost}",
                matrix: {horizon: [10], k_min: [5], deliberation_cost: [0.1], seed: [1, 2, 3]}}
  eval_up_xi: &eval_up_xi {<<: *eval, name: "eval_up_xi_h{horizon}_kmin{k_min}_xi{deliberation_cost}",
                           matrix: {horizon: [10], k_min: [5], deliberation_cost: [0.1], seed: [1, 2, 3]}, inputs: {policy: route_up_xi}}
  eval_up_xi_greedy: {<<: *eval_up_xi, name: "eval_up_xi_h{horizon}_kmin{k_min}_xi{deliberation_cost}_greedy", mode: greedy}
  route_up_critic: {<<: *route_up, name: "route_up_critic_h{horizon}_kmin{k_min}_xi{deliberation_cost}", unit_bootstrap: router,
                    matrix: {horizon: [10], k_min: [5], deliberation_cost: [0.0, 0.02], seed: [1, 2, 3]}}
  eval_up_critic: &eval_up_critic {<<: *eval, name: "eval_up_critic_h{horizon}_kmin{k_min}_xi{deliberation_cost}",
                                   matrix: {horizon: [10], k_min: [5], deliberation_cost: [0.0, 0.02], seed: [1, 2, 3]},
                                   inputs: {policy: route_up_critic}}
  eval_up_critic_greedy: {<<: *eval_up_critic, name: "eval_up_critic_h{horizon}_kmin{k_min}_xi{deliberation_cost}_greedy", mode: greedy}
report:
  notes:
    - >-
      How to read the learned-returns tables against issue 29's bar (success at least fixed H's, forced returns at
      most 10% of the finished calls, a mean call between k_min and k_max). Fixed commitment is at the pools'
      ceiling here, and every learned variant is level with it; the bar falls on forced returns, and the tables
      say why. The units-alone lines: most units of each pool solve the task by themselves, so a call that goes on
      loses nothing, and there is no state where returning to the router is worth more than continuing. The
      termination advantage V_router(s) - V_unit(s) - xi then carries no signal but the critics' disagreement.
      With each unit's own critic (bootstrap own) the two critics disagree systematically, and the sign of their
      disagreement differs between the pools (the two gap columns): on KeyCorridorS3R1 the router's value sits
      above the unit's where heads return, so they keep returning, a share that moves with the seed; on
      UnlockPickup it sits below at both kinds of state, so the heads stop returning and calls run to k_max. The
      heads follow the critics' disagreement, not a value of returning. With comparable critics (bootstrap router) the
      gap falls to about zero at both kinds of state: returning gains nothing, a deliberation cost tips the heads
      to go on (their return probability falls towards 0), and almost every call ends at k_max, which is
      fixed commitment again. Neither reaches the bar's share of chosen returns, and on these pools no
      objective should: returning early only earns its place where the units differ in what they can do, which
      a pool distilled from one competent teacher does not give (the chapter's units would need to be
      specialists that fail outside their regime). The switch rate stays under 1/k_min in every row and sits
      above 1/H wherever heads return early, so the chapter's 1/H bound holds for fixed commitment only.
    - >-
      Greedy evaluation is no longer 0% (the earlier report's teacher under its stated 80% had looped greedily):
      over this pool's competent units the greedy graph mostly succeeds, below sampled on UnlockPickup; greedy
      returns (a head's probability above 0.5) are rare, so greedy calls run to k_max.
