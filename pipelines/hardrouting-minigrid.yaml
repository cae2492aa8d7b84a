description: >-
  Section 5.7 on MiniGrid KeyCorridorS3R1 (Tables 5.8-5.11 analogues): hard routing (H=10, usage-threshold
  penalty) vs soft MoE vs soft top-2 over two pools, trained end to end with PPO at the chapter's
  hyperparameters (Adam 3e-4, 2048 steps per update, minibatch 32, 4 epochs), 3 seeds: (a) K=6 fresh units and
  (b) the synthesis route's pool, the K specialists of the quick chain's distilled graph (pipelines/quick.yaml,
  the same nodes and configs here, so the same keys), each under a fresh router. KeyCorridorS3R1 because, on 2
  shared cores, it is the MiniGrid task the quick chain synthesises a pool for and where learners are neither at
  0 nor at ceiling within the budget (KeyCorridorS3R3 / UnlockPickup were 0-2% for every method at 10k steps;
  Empty-5x5 is 100% for every method at 20k). REDUCED BUDGET (the machine's 2 cores ran at a load of 20-30
  while this ran): 10,240 env steps per run (5 updates; the chapter's 1M is one --set away, --set
  'route_*.total_timesteps=1000000'), a greedy curve evaluation at the end (3 episodes), final evaluation 50
  episodes per seed (30 for the ablations) with sampled actions and routing decisions (the teacher's reference
  mode; greedy MiniGrid policies loop at these budgets). Ablations (Table 5.11 layout) on the fresh pool, hard
  routing, 3 seeds: H 5/20, lambda_ac 0, K 3/9, switching penalty 0.05; top-k vs full is the soft rows. Soft-to-hard: each seed's fresh soft MoE distilled into a hard router (imitating its dominant
  unit on 4,096 of its states), then 6,144 steps of hard fine-tuning with commitment.
seed: 0
stages:
  # ---- the synthesis route (pipelines/quick.yaml's nodes, unchanged): teacher -> ... -> distilled graph ----
  teacher:
    env_id: MiniGrid-KeyCorridorS3R1-v0
    t_max: 200
    architecture: cnn
    curriculum:
      - {env_id: MiniGrid-KeyCorridorS3R1-v0, steps: 40000}
    n_steps: 512
    ent_coef: 0.01
    n_epochs: 4
    batch_size: 256
    validate_every: 10000
    validate_episodes: 20
    eval_episodes: 50
  rollouts: {frames: 5000}
  saliency: {norm: max}
  regimes: {ks: [2, 3, 4], silhouette_sample: 3000}
  distill: {specialist_steps: 800, router_steps: 800}
  # ---- Tables 5.8-5.10: three methods x two pools x 3 seeds ----
  route_fresh: &route
    stage: route
    name: "route_fresh_{method}"
    matrix: {method: [hard, soft, topk], seed: [1, 2, 3]}
    env_id: MiniGrid-KeyCorridorS3R1-v0
    t_max: 200
    total_timesteps: 10240
    eval_every: 10240
    checkpoint_every: 1
  eval_fresh: &eval
    stage: route_evaluate
    name: "eval_fresh_{method}"
    matrix: {method: [hard, soft, topk], seed: [1, 2, 3]}
    inputs: {policy: route_fresh}
    episodes: 50
    mode: sampled
  route_pool: {<<: *route, name: "route_pool_{method}", inputs: {pool: distill}}
  eval_pool: {<<: *eval, name: "eval_pool_{method}", inputs: {policy: route_pool}}
  # ---- Table 5.11 layout: hard-routing ablations on the fresh pool, 3 seeds ----
  route_abl_h: {<<: *route, name: "route_fresh_hard_h{horizon}", matrix: {horizon: [5, 20], seed: [1, 2, 3]}, method: hard}
  eval_abl_h: {<<: *eval, name: "eval_fresh_hard_h{horizon}", matrix: {horizon: [5, 20], seed: [1, 2, 3]}, inputs: {policy: route_abl_h}, episodes: 30}
  route_abl_k: {<<: *route, name: "route_fresh_hard_k{k}", matrix: {k: [3, 9], seed: [1, 2, 3]}, method: hard}
  eval_abl_k: {<<: *eval, name: "eval_fresh_hard_k{k}", matrix: {k: [3, 9], seed: [1, 2, 3]}, inputs: {policy: route_abl_k}, episodes: 30}
  route_abl_ac: {<<: *route, name: "route_fresh_hard_ac{usage_coef}", matrix: {usage_coef: [0.0], seed: [1, 2, 3]}, method: hard}
  eval_abl_ac: {<<: *eval, name: "eval_fresh_hard_ac{usage_coef}", matrix: {usage_coef: [0.0], seed: [1, 2, 3]}, inputs: {policy: route_abl_ac}, episodes: 30}
  route_abl_switch: {<<: *route, name: "route_fresh_hard_switch{switch_penalty}", matrix: {switch_penalty: [0.05], seed: [1, 2, 3]}, method: hard}
  eval_abl_switch: {<<: *eval, name: "eval_fresh_hard_switch{switch_penalty}", matrix: {switch_penalty: [0.05], seed: [1, 2, 3]}, inputs: {policy: route_abl_switch}, episodes: 30}
  # ---- soft MoE distilled into a hard router, then fine-tuned with commitment ----
  route_soft_for_distill: {<<: *route, name: "route_fresh_soft_src", matrix: {seed: [1, 2, 3]}, method: soft}
  distill_soft: {stage: route_distill, name: "distill_fresh_soft", matrix: {seed: [1, 2, 3]}, inputs: {soft: route_soft_for_distill}, imitation_steps: 4096}
  eval_soft2hard_distilled: {<<: *eval, name: "eval_fresh_soft2hard_distilled", matrix: {seed: [1, 2, 3]}, inputs: {policy: distill_soft}}
  route_soft2hard: {<<: *route, name: "route_fresh_soft2hard", matrix: {seed: [1, 2, 3]}, method: hard, inputs: {start: distill_soft},
                    total_timesteps: 6144, eval_every: 6144}
  eval_soft2hard: {<<: *eval, name: "eval_fresh_soft2hard", matrix: {seed: [1, 2, 3]}, inputs: {policy: route_soft2hard}}
report:
  notes:
    - >-
      These runs used the shared trainer before the trainer branch's fix of 1bc6fb6 (merged here only after
      this report): a forced return's s_return was a view of the rolling observation array, so each forced call
      bootstrapped the hard router's value from the env's latest state instead of the state it returned in.
      That touches the hard-routing router's targets (every call here is forced); soft MoE and top-k have no
      calls and are unaffected.
    - >-
      Rows missing from the tables below ("Not run yet" above) did not finish on 2 cores shared with four other
      engineers' runs at a load average of 25-35 during this session; the pipeline runs them as they are.
    - >-
      The synthesis pool is the quick chain's distilled graph (K=4 specialists, KeyCorridorS3R1, the same key
      as reports/quick's distill); its rows use the pool's K, so its soft MoE forwards 4 experts per step.
