description: >-
  Route 1 (teacher-guided synthesis, Section 5.6) on BrowserEnv, beyond the chapter (which names it as an open
  challenge): form filling at level 1 with the hint (one text field, no autofocus, 2 tokens, cursor near the field,
  40 steps; the field shows its target token as a centred placeholder, so the 96 x 96 fovea sees what to type once
  the cursor is at the field: without it the token is only in the instruction above the form, outside the crop, and a
  pixel policy can at best guess one of the two tokens), zoomed 96x96 RGB frames in [0, 1], relative primitives. A
  neural teacher: behaviour cloning of the form expert (privileged, acts from any state) into the chapter's pixel CNN,
  then DAgger (Ross et al. 2011: in iteration i the expert's action is taken with probability 0.5^i, else the
  learner's greedy one; the expert labels every state visited; cloning goes on over the aggregated frames; the teacher
  acts greedily, its reference mode, as the students are evaluated),
  rollouts with every state's labels read from BrowserEnv's info, action-conditioned saliency on the zoomed frames,
  regimes (saliency features, K by silhouette) with a random decomposition of the same K, regime descriptors and
  form-phase alignment from info, distillation (specialists + router, H=10) and a parameter-matched monolithic
  student, PPO fine-tuning, evaluation over 50 episodes: a Table 5.4 analogue.
  REDUCED BUDGET for 2 shared CPU cores: 30 expert demonstrations, 6 DAgger iterations of 20 episodes, no PPO
  for the teacher, 500 rollout frames, 512 fine-tuning steps per student (2 envs x 128 steps per update, 2 updates),
  one seed. The chapter's fine-tuning budget (1M steps, Table 5.2) is --set 'finetune*.total_timesteps=1000000'
  away; PPO for the teacher --set teacher.total_timesteps=N.
seed: 0
stages:
  teacher:
    stage: browser_teacher
    env_id: synth/BrowserEnv-Form-L1-Hint-Frames-v0
    demo_episodes: 30
    bc_epochs: 30
    dagger_iterations: 6
    dagger_episodes: 20
    dagger_epochs: 15
    dagger_beta: 0.5
    dagger_mode: greedy
    total_timesteps: 0
    eval_episodes: 50
    reference_mode: greedy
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
    episodes: 50
    mode: greedy
    strip_frames: 0
  evaluate_random: {<<: *ev, inputs: {student: finetune_random}}
  evaluate_monolithic: {<<: *ev, inputs: {student: finetune_mono}}
  evaluate_distilled: {<<: *ev, inputs: {student: distill}}
report:
  notes:
    - >-
      The teacher. The cloned policy of the earlier session failed from compounding errors off the demonstrated
      states, and it could not see the token to type (it is written only in the instruction, outside the 96 x 96
      fovea once the cursor is at the field). Both are addressed here: the level with the hint shows the token in the
      field, and DAgger trains the policy on the states it visits itself, labelled by an expert that acts from any
      state (FormExpert). The DAgger table shows the collecting mixture's success and the learner's agreement with
      the expert per iteration; the teacher row gives its greedy (reference) and sampled success over 50 episodes,
      and the "after BC + DAgger" column the same policy on a second set of 50 held-out seeds (the gap between the
      two is seed-to-seed spread at 50 episodes). The teacher is far better than the earlier session's but not at the
      expert's ceiling: the form-phase shares of its rollouts (below) show where its steps go: most of them after
      the first token is typed, and the dominant actions of those regimes are Backspace and nudges. The reason is
      in the hint's design: it is the field's placeholder, which disappears once the field holds text, so after
      typing the frame no longer shows the target and a wrong token cannot be told from the right one; the
      expert's labels there (Backspace for a wrong token, on to the submit button for the right one) depend on
      state the frame does not show, and the submit button lies outside the fovea from the field. A hint that
      stays (a label at the field) is the next fix; it is not made here.
    - >-
      The students. Distillation is behaviour cloning of the teacher's rollouts, so the students meet the same
      compounding errors that DAgger cured for the teacher: on few hundred frames, with a few hundred PPO steps
      of fine-tuning, none of them reaches the teacher (see the table). A DAgger-style distillation (the teacher
      labelling the student's own states) would be the analogue of the teacher's cure; it is not built.
    - >-
      Do the regimes line up with the form's phases? No. The saliency regimes carry a little more phase
      information than the same labels shuffled and than the random decomposition (normalised mutual information
      in the descriptor tables), but the size-weighted purity equals the largest phase's own share for both the
      saliency and the random regimes: no regime is purer than the phase mix of the whole data set, which is
      dominated by the to-submit phase.
  labels:
    evaluate_graph: Saliency graph, fine-tuned
    evaluate_random: Random decomposition (same K), fine-tuned
    evaluate_monolithic: Monolithic (parameter-matched), fine-tuned
    evaluate_distilled: Saliency graph, distilled only
  tables:
    "BrowserEnv-Form-L1-Hint (Table 5.4 analogue)":
      teacher: teacher
      rows: [evaluate_graph, evaluate_random, evaluate_monolithic, evaluate_distilled]
