description: >-
  Section 5.7's BrowserEnv transfer evaluation ("BrowserEnv Transfer Evaluation"): form filling, zoomed 96x96 RGB in
  [0, 1], 1 frame, discrete relative primitives; hard routing (K=6 fresh units, H=10, usage-threshold penalty) vs soft
  MoE vs soft top-2 (compute-matched: the two highest-weighted units per step), and hard routing with learned early
  returns (k_min=1 < k_max=H=10: each unit's return head may end its call), trained end to end with PPO (Adam 3e-4,
  minibatch 32, 4 epochs, the chapter's CNN). The level is BrowserEnv-Form-L1 with the hint (one text field, no
  autofocus, 2 tokens, cursor near the field, 40 steps; the field shows its target token as a centred placeholder,
  so the 96 x 96 fovea sees what to type once the cursor is at the field: without it a pixel policy can at best guess
  one of the two tokens). Measured by the `agents_*` nodes: random success is above 0 at level 1 and the scripted
  agent's is 100%, so a learner can be at neither end; L0 hands the agent a focused field (random succeeds most often
  there) and at L2 random is at 0. REDUCED BUDGET for 2 shared CPU cores (a real Chromium steps at tens of steps a
  second at best): 1,024 env steps per run (2 envs x 128 steps per update, 4 updates, a checkpoint every 2, a curve row every update), 3 seeds,
  10 sampled evaluation episodes; the chapter runs 200k-500k steps per seed with 8 x 256 steps per update, which is
  --set 'route_form*.total_timesteps=200000' --set 'route_form*.n_envs=8' --set 'route_form*.n_steps=256' away.
  `labels_form_*`: per-specialist activation shares on labelled states (text field focused, cursor over submit, page 2
  of a two-page form) and the failure analysis (field -> submit sequences interrupted by a forced return, or by a
  unit returning early), on the hard runs.
seed: 0
stages:
  agents_l0: {stage: browser_agents, env_id: synth/BrowserEnv-Form-L0-Frames-v0, random_episodes: 15, scripted_episodes: 5}
  agents_l1: {stage: browser_agents, env_id: synth/BrowserEnv-Form-L1-Hint-Frames-v0, random_episodes: 15, scripted_episodes: 5}
  agents_l2: {stage: browser_agents, env_id: synth/BrowserEnv-Form-L2-Frames-v0, random_episodes: 15, scripted_episodes: 5}
  route_form: &route
    stage: route
    name: "route_form_{method}"
    matrix: {method: [hard, soft, topk], seed: [1, 2, 3]}
    env_id: synth/BrowserEnv-Form-L1-Hint-Frames-v0
    architecture: nature
    total_timesteps: 1024
    n_envs: 2
    n_steps: 128
    eval_episodes: 0
    checkpoint_every: 2
    log_every: 1
  route_form_ret:
    <<: *route
    name: "route_form_hardret"
    matrix: {seed: [1, 2, 3]}
    method: hard
    k_min: 1
  eval_form: &eval
    stage: route_evaluate
    name: "eval_form_{method}"
    matrix: {method: [hard, soft, topk], seed: [1, 2, 3]}
    inputs: {policy: route_form}
    episodes: 10
    mode: sampled
  eval_form_ret:
    <<: *eval
    name: "eval_form_hardret"
    matrix: {seed: [1, 2, 3]}
    inputs: {policy: route_form_ret}
  labels_form: &labels
    stage: route_labels
    name: "labels_form_{method}"
    matrix: {method: [hard], seed: [1, 2, 3]}
    inputs: {policy: route_form}
    episodes: 10
    mode: sampled
    probe_episodes: 2
  labels_form_ret:
    <<: *labels
    name: "labels_form_hardret"
    matrix: {seed: [1, 2, 3]}
    inputs: {policy: route_form_ret}
report:
  notes:
    - >-
      Read plainly: at this budget nothing is learned beyond the random agent's level (the reference-agents
      table); the success rows differ by less than 10 sampled episodes per seed can resolve. What this report
      measures is the compute of each method (forward passes per step, in evaluation and training), the routing
      behaviour and the failure counts.
    - >-
      Learned early returns (`eval_form_hardret`, `labels_form_hardret`: k_min=1 < k_max=H=10). The units' return
      heads, trained only as long as the rest, end most calls early (the failure table's last two columns), so
      calls are about half as long, the router is asked more often, and a unit that returns hands the same state to
      the next unit (expert forward passes per step above 1). For `eval_form_hardret` forced returns are a share of the
      finished calls below 100%; the per-environment and compute tables hold the fixed-commitment rows only, the
      learned-return rows have their own table.
    - >-
      Failure analysis. Field -> submit sequences (a typed token, then the submission) are rare in the policies'
      own episodes at this budget; under fixed commitment every one that was interrupted was cut by a forced
      return; with k_min < k_max the interrupting boundaries split between forced returns and units returning early.
      The counts are too small for a rate; the chapter gives none either.
    - >-
      Activation shares. On text-field-focused states the most active unit's share exceeds its base rate in every
      run, a weak specialisation, below the chapter's share. The policies' own episodes never put the cursor over
      the submit button and never reach a second page (one-page form): their successes submit with Enter in the
      focused field, a shortcut the expert does not take. The submit and page-2 rows exist only in the probe.
    - >-
      The probe rows ask the router of a policy trained on level 1 (one text field) about the states of the
      scripted agent on level 4 (two pages, text, checkbox and select fields): off-policy, and on a level the
      policy never trained on; they show which unit the router would call, not what a policy does there.
