description: >-
  Learned early returns under hard routing (k_min < k_max; Section 5.7's Table 5.10 forced returns and an
  H / k_min ablation) on MiniGrid KeyCorridorS3R1 with K=6 fresh units, the same PPO numbers and budget as
  hardrouting-minigrid (10,240 env steps per run, REDUCED: the 2 shared cores ran at a load of 25-35; the
  chapter's 1M is --set 'route_*.total_timesteps=1000000'), ONE seed (time ran out for more). Each unit's return
  head is the shared trainer's (GraphPPO, k_min): from k_min steps into a call it may return, at k_max = H the
  return is forced. Rows: H=10 with k_min 1, 5 and 10 (10: fixed commitment, every completed call forced), H=20
  with k_min 5. Training-time forced returns only: route_evaluate refuses these policies (the executor's units have
  no return head yet).
seed: 0
stages:
  route_return: &route
    stage: route
    name: "route_ret_h{horizon}_kmin{k_min}"
    matrix: {horizon: [10], k_min: [1, 5, 10], seed: [1]}
    method: hard
    env_id: MiniGrid-KeyCorridorS3R1-v0
    t_max: 200
    total_timesteps: 10240
    eval_every: 10240
    checkpoint_every: 1
  route_return_h20: {<<: *route, matrix: {horizon: [20], k_min: [5], seed: [1]}}
