description: >-
  Section 5.7's BrowserEnv transfer evaluation ("BrowserEnv Transfer Evaluation"): form filling, zoomed 96x96 RGB in
  [0, 1], 1 frame, discrete relative primitives; hard routing (K=6 fresh units, H=10, usage-threshold penalty) vs soft
  MoE (soft top-2: see the notes) trained end to end with PPO (Adam 3e-4, minibatch 32, 4 epochs, the chapter's CNN). The level is
  BrowserEnv-Form-L1 (one text field, no autofocus, 2 tokens, cursor near the field, 40 steps): measured by the
  `agents_*` nodes, random success is above 0 there and the scripted agent's is 100%, so a learner can be at neither
  end; L0 hands the agent a focused field (random succeeds most often there) and at L2 random is at 0.
  REDUCED BUDGET for 2 shared CPU cores (a real Chromium steps at tens of steps a second at best, far fewer at this machine's load): 2,048 env steps per run
  (2 envs x 128 steps per update, 8 updates), 2 seeds, 10 sampled evaluation episodes; the chapter runs 200k-500k
  steps per seed with 8 x 256 steps per update and 3 seeds, which is --set 'route_form_*.total_timesteps=200000'
  --set 'route_form_*.n_envs=8' --set 'route_form_*.n_steps=256' away (plus a third seed in the matrix).
  `labels_form_*`: per-specialist activation shares on labelled states (text field focused, cursor over submit,
  page 2 of a two-page form) and the forced-return failure analysis, on the hard runs.
seed: 0
stages:
  agents_l0: {stage: browser_agents, env_id: synth/BrowserEnv-Form-L0-Frames-v0, random_episodes: 15, scripted_episodes: 5}
  agents_l1: {stage: browser_agents, env_id: synth/BrowserEnv-Form-L1-Frames-v0, random_episodes: 15, scripted_episodes: 5}
  agents_l2: {stage: browser_agents, env_id: synth/BrowserEnv-Form-L2-Frames-v0, random_episodes: 15, scripted_episodes: 5}
  route_form:
    stage: route
    name: "route_form_{method}"
    matrix: {method: [hard, soft], seed: [1, 2]}
    env_id: synth/BrowserEnv-Form-L1-Frames-v0
    architecture: nature
    total_timesteps: 2048
    n_envs: 2
    n_steps: 128
    eval_episodes: 0
    checkpoint_every: 1
  eval_form:
    stage: route_evaluate
    name: "eval_form_{method}"
    matrix: {method: [hard, soft], seed: [1, 2]}
    inputs: {policy: route_form}
    episodes: 10
    mode: sampled
  labels_form:
    stage: route_labels
    name: "labels_form_{method}"
    matrix: {method: [hard], seed: [1, 2]}
    inputs: {policy: route_form}
    episodes: 10
    mode: sampled
    probe_episodes: 2
report:
  notes:
    - >-
      Not in this report: soft top-2. Its run was started and stopped after one update: at the machine's load
      (2 cores shared by five engineers and their runs) it could not finish before the deadline. It is one
      node away (`stage: route, method: topk` with the same settings and a `route_evaluate` on it).
    - >-
      Not in this report: the same hard-routing run with k_min < k_max (units returning early). Learned early
      returns landed on branch `trainer` (commit d834879, "RETURN-HEAD READY") after these runs had started;
      merging it changes the shared trainer's code, which re-keys every route run here (code-aware keys), and
      RouteConfig does not pass k_min to the trainer yet. With k_min = k_max every call boundary inside a
      field -> submit sequence is a forced return, which is what the failure table counts.
    - >-
      The probe rows ask the router of a policy trained on level 1 (one text field) about the states of the
      scripted agent on level 4 (two pages, text, checkbox and select fields): off-policy, and on a level the
      policy never trained on; they show which unit the router would call, not what a policy does there.
