description: >-
  Section 5.7 on MiniGrid KeyCorridorS3R1 (Tables 5.8-5.11 analogues): hard routing (H=10, usage-threshold
  penalty) vs soft MoE vs soft top-2, trained end to end with PPO at the chapter's hyperparameters (Adam 3e-4,
  2048 steps per update, minibatch 32, 4 epochs), over the synthesis route's pool: the K specialists of the quick
  chain's distilled graph (pipelines/quick.yaml's nodes and configs, so the same keys), each under a fresh router;
  3 seeds. KeyCorridorS3R1 because, on 2 shared cores, it is the MiniGrid task the quick chain synthesises a pool
  for and where learners are neither at 0 nor at ceiling within the budget. REDUCED BUDGET: 20,480 env steps per
  run (10 updates; at 10,240 the previous session's pool rows read soft 79%, hard 38%, seeds spread 13-29 points:
  twice that lets every method move while 9 main rows, 15 ablation runs and the distillation fit one shared core
  in about an hour); the chapter's 1M is one --set away (--set 'route_*.total_timesteps=1000000'), a greedy curve
  evaluation at the end (3 episodes), final evaluation 50 episodes per seed (30 for the ablations) with sampled
  actions and routing decisions (the teacher's reference mode; greedy MiniGrid policies loop at these budgets).
  Ablations (Table 5.11 layout), hard routing on the synthesis pool, 3 seeds: H 5/20, lambda_ac 0, switching
  penalty 0.05, K 3/6/9 (the synthesis route at a forced K: regimes.k, then the same distillation; the default
  row's K=4 is the silhouette's pick); top-k vs full is the soft rows. Soft-to-hard: each seed's soft MoE over the
  pool distilled into a hard router (imitating its dominant unit on 4,096 of its states), then 10,240 steps of
  hard fine-tuning with commitment. Budget: hard routing alone at 51,200 and 102,400 steps, 3 seeds (the soft MoE
  is at 100% by 20,480). The fresh-pool rows (K=6 fresh units, nothing learned at 10,240 steps last
  session) stay one `synth run route_fresh eval_fresh -p hardrouting-minigrid` away (a matrix entry runs by its name).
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
  # ---- Tables 5.8-5.10: three methods over the synthesis pool x 3 seeds ----
  route_pool: &route
    stage: route
    name: "route_pool_{method}"
    matrix: {method: [hard, soft, topk], seed: [1, 2, 3]}
    inputs: {pool: distill}
    env_id: MiniGrid-KeyCorridorS3R1-v0
    t_max: 200
    total_timesteps: 20480
    eval_every: 20480
    log_every: 1
  eval_pool: &eval
    stage: route_evaluate
    name: "eval_pool_{method}"
    matrix: {method: [hard, soft, topk], seed: [1, 2, 3]}
    inputs: {policy: route_pool}
    episodes: 50
    mode: sampled
  # ---- the same over K=6 fresh units (not run by default on 2 cores: `synth run route_fresh eval_fresh`) ----
  route_fresh: {<<: *route, name: "route_fresh_{method}", inputs: {}}
  eval_fresh: {<<: *eval, name: "eval_fresh_{method}", inputs: {policy: route_fresh}}
  # ---- Table 5.11 layout: hard-routing ablations on the synthesis pool, 3 seeds ----
  route_abl_h: {<<: *route, name: "route_pool_hard_h{horizon}", matrix: {horizon: [5, 20], seed: [1, 2, 3]}, method: hard}
  eval_abl_h: {<<: *eval, name: "eval_pool_hard_h{horizon}", matrix: {horizon: [5, 20], seed: [1, 2, 3]}, inputs: {policy: route_abl_h}, episodes: 30}
  route_abl_ac: {<<: *route, name: "route_pool_hard_ac{usage_coef}", matrix: {usage_coef: [0.0], seed: [1, 2, 3]}, method: hard}
  eval_abl_ac: {<<: *eval, name: "eval_pool_hard_ac{usage_coef}", matrix: {usage_coef: [0.0], seed: [1, 2, 3]}, inputs: {policy: route_abl_ac}, episodes: 30}
  route_abl_switch: {<<: *route, name: "route_pool_hard_switch{switch_penalty}", matrix: {switch_penalty: [0.05], seed: [1, 2, 3]}, method: hard}
  eval_abl_switch: {<<: *eval, name: "eval_pool_hard_switch{switch_penalty}", matrix: {switch_penalty: [0.05], seed: [1, 2, 3]}, inputs: {policy: route_abl_switch}, episodes: 30}
  # budget: hard routing alone at 2.5x and 5x the main rows' steps (how far behind the soft MoE it is)
  route_abl_budget: {stage: route, name: "route_pool_hard_{total_timesteps}steps", matrix: {total_timesteps: [51200, 102400], seed: [1, 2, 3]},
                     method: hard, inputs: {pool: distill}, env_id: MiniGrid-KeyCorridorS3R1-v0, t_max: 200, eval_every: 102400, log_every: 1}
  eval_abl_budget: {<<: *eval, name: "eval_pool_hard_{total_timesteps}steps", matrix: {total_timesteps: [51200, 102400], seed: [1, 2, 3]}, inputs: {policy: route_abl_budget}}
  # K: the synthesis route with K forced (regimes.k; the sweep is still recorded), distilled as above
  regimes_k3: {stage: regimes, ks: [2, 3, 4], silhouette_sample: 3000, k: 3}
  regimes_k6: {stage: regimes, ks: [2, 3, 4], silhouette_sample: 3000, k: 6}
  regimes_k9: {stage: regimes, ks: [2, 3, 4], silhouette_sample: 3000, k: 9}
  distill_k3: {stage: distill, specialist_steps: 800, router_steps: 800, inputs: {regimes: regimes_k3}}
  distill_k6: {stage: distill, specialist_steps: 800, router_steps: 800, inputs: {regimes: regimes_k6}}
  distill_k9: {stage: distill, specialist_steps: 800, router_steps: 800, inputs: {regimes: regimes_k9}}
  route_abl_k3: {<<: *route, name: "route_pool_hard_k3", matrix: {seed: [1, 2, 3]}, method: hard, inputs: {pool: distill_k3}}
  eval_abl_k3: {<<: *eval, name: "eval_pool_hard_k3", matrix: {seed: [1, 2, 3]}, inputs: {policy: route_abl_k3}, episodes: 30}
  route_abl_k6: {<<: *route, name: "route_pool_hard_k6", matrix: {seed: [1, 2, 3]}, method: hard, inputs: {pool: distill_k6}}
  eval_abl_k6: {<<: *eval, name: "eval_pool_hard_k6", matrix: {seed: [1, 2, 3]}, inputs: {policy: route_abl_k6}, episodes: 30}
  route_abl_k9: {<<: *route, name: "route_pool_hard_k9", matrix: {seed: [1, 2, 3]}, method: hard, inputs: {pool: distill_k9}}
  eval_abl_k9: {<<: *eval, name: "eval_pool_hard_k9", matrix: {seed: [1, 2, 3]}, inputs: {policy: route_abl_k9}, episodes: 30}
  # ---- the pool's soft MoE distilled into a hard router, then fine-tuned with commitment ----
  route_soft_src: {<<: *route, name: "route_pool_soft_src", matrix: {seed: [1, 2, 3]}, method: soft}
  distill_soft: {stage: route_distill, name: "distill_pool_soft", matrix: {seed: [1, 2, 3]}, inputs: {soft: route_soft_src}, imitation_steps: 4096}
  eval_soft2hard_distilled: {<<: *eval, name: "eval_pool_soft2hard_distilled", matrix: {seed: [1, 2, 3]}, inputs: {policy: distill_soft}}
  route_soft2hard: {<<: *route, name: "route_pool_soft2hard", matrix: {seed: [1, 2, 3]}, method: hard, inputs: {start: distill_soft},
                    total_timesteps: 10240, eval_every: 10240}
  eval_soft2hard: {<<: *eval, name: "eval_pool_soft2hard", matrix: {seed: [1, 2, 3]}, inputs: {policy: route_soft2hard}}
report:
  notes:
    - >-
      The synthesis pool is the quick chain's distilled graph (KeyCorridorS3R1, the same key as reports/quick's
      distill); its rows use the pool's K (the silhouette's pick), so its soft MoE forwards K experts per step.
      The K-ablation pools are the same chain with regimes.k forced to 3, 6 or 9.
