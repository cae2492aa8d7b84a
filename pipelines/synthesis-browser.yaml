description: >-
  Route 1 (teacher-guided synthesis, Section 5.6) on BrowserEnv, beyond the chapter (which names it as an open
  challenge): form filling at level 1 (one text field, no autofocus, 2 tokens, cursor near the field, 40 steps), zoomed
  96x96 RGB frames in [0, 1], relative primitives. A neural teacher (behaviour cloning of the scripted agent into the
  chapter's pixel CNN, then PPO), rollouts with every state's labels read from BrowserEnv's info, action-conditioned
  saliency on the zoomed frames, regimes (saliency features, K by silhouette) with a random decomposition of the same K,
  regime descriptors and form-phase alignment from info, distillation (specialists + router, H=10) and a
  parameter-matched monolithic student, PPO fine-tuning, evaluation: a Table 5.4 analogue.
  REDUCED BUDGET for 2 shared CPU cores (a real Chromium steps at tens of steps a second at best, far fewer at this machine's load): 30 scripted demonstrations,
  1,024 PPO steps for the teacher (evaluated over 10 episodes per mode), 500 rollout frames, 512 fine-tuning steps per student (2 envs x 128 steps per
  update, 2 updates), 10 sampled evaluation episodes, one seed. The chapter's fine-tuning budget (1M steps, Table 5.2) is
  --set 'finetune*.total_timesteps=1000000' away; the teacher's --set teacher.ppo_timesteps=N.
seed: 0
stages:
  teacher:
    stage: browser_teacher
    env_id: synth/BrowserEnv-Form-L1-Frames-v0
    demo_episodes: 30
    bc_epochs: 30
    ppo_timesteps: 1024
    eval_episodes: 10
  rollouts:
    stage: browser_rollouts
    frames: 500
  saliency:
    stage: browser_saliency
    pool: 4
  regimes:
    feature: saliency
    ks: [2, 3, 4]
    random_segment_mean: 8.0
  regimes_random:
    stage: regimes
    feature: random
    match_k: true
    random_segment_mean: 8.0
    inputs: {reference: regimes}
  regime_labels:
    stage: browser_regime_labels
    inputs: {regimes: regimes}
  regime_labels_random:
    stage: browser_regime_labels
    inputs: {regimes: regimes_random}
  distill:
    specialist_steps: 150
    router_steps: 150
    batch_size: 64
  distill_random:
    stage: distill
    inputs: {regimes: regimes_random}
    specialist_steps: 150
    router_steps: 150
    batch_size: 64
  monolithic:
    inputs: {regimes: regimes}
    steps: 300
    batch_size: 64
  finetune: &ft
    inputs: {student: distill}
    total_timesteps: 512
    n_envs: 2
    n_steps: 128
    batch_size: 64
    imitation_coef: 0.0
    checkpoint_every: 1
  finetune_random: {<<: *ft, stage: finetune, inputs: {student: distill_random}}
  finetune_mono: {<<: *ft, stage: finetune, inputs: {student: monolithic}, student: monolithic}
  evaluate_graph: &ev
    stage: evaluate
    inputs: {student: finetune}
    episodes: 10
    mode: sampled
    strip_frames: 0
  evaluate_random: {<<: *ev, inputs: {student: finetune_random}}
  evaluate_monolithic: {<<: *ev, inputs: {student: finetune_mono}}
  evaluate_distilled: {<<: *ev, inputs: {student: distill}}
report:
  notes:
    - >-
      Read plainly: the teacher is not competent at this budget. Cloning the scripted agent reaches a high
      per-step accuracy on its own frames but the cloned policy does not finish episodes (compounding errors off
      the demonstrated states, and the token to type is shown in the instruction, outside the 96 x 96 fovea);
      the PPO steps after it leave it at about the random agent's level (hardrouting-browser's `agents_l1`).
      Everything downstream inherits that teacher, so the Table 5.4 rows compare students of a weak teacher at
      one seed and a few hundred fine-tuning steps; their differences are within what 10 sampled episodes can
      resolve.
    - >-
      Do the regimes line up with the form's phases? Only weakly: the saliency regimes carry more phase
      information than the same labels shuffled over the states and than the random decomposition, but no
      regime is one phase (purity stays near the largest phase's own share). The clearest regime is the one whose
      states all have the cursor over the submit button with the text field focused (its dominant actions are
      nudges and the click): a "submit" regime by what the cursor is over, split across the type and to-submit
      phases.
  labels:
    evaluate_graph: Saliency graph, fine-tuned
    evaluate_random: Random decomposition (same K), fine-tuned
    evaluate_monolithic: Monolithic (parameter-matched), fine-tuned
    evaluate_distilled: Saliency graph, distilled only
  tables:
    "BrowserEnv-Form-L1 (Table 5.4 analogue)":
      teacher: teacher
      rows: [evaluate_graph, evaluate_random, evaluate_monolithic, evaluate_distilled]
