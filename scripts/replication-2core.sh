#!/usr/bin/env bash
# The reduced-budget rows of pipelines/replication.yaml that fit 2 shared cores (issue 16), and their report.
#   scripts/replication-2core.sh run [NODE...]   run the default targets below (or the NODEs given)
#   scripts/replication-2core.sh report          synth report with the same overrides (reports/replication-2core/;
#                                                reports/replication/ is the chapter's budgets': scripts/campaign.sh)
# The pipeline file holds the chapter's budgets; these --set globs shrink them (the report prints them and
# costs every row not run at the pipeline's own budgets). Seed 0 of each KeyCorridor condition loads the
# committed zoo teacher instead of training one (zoo/*/manifest.json: the teacher stage at 3M steps, and
# the same recipe stopped after 32,768 S3R3 steps for the paper-strength condition).
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=${SYNTH_RUNS:-/work/runs-repl}
SETS=(
  --set teacher_p_s0.load=zoo/keycorridor-s3r3-weak-seed0/teacher.zip
  --set teacher_x_s0.load=zoo/keycorridor-s3r3-seed0/teacher.zip
  --set 'teacher*.eval_episodes=100'
  --set 'rollouts_*.frames=20000'
  --set 'masking_p_*.episodes=50' --set 'masking_x_*.episodes=50'
  --set 'distill_*.specialist_steps=1000' --set 'distill_*.router_steps=1000'
  --set 'monolithic_*.steps=2000'
  --set 'finetune_*.total_timesteps=50000'
  --set 'evaluate_*.episodes=100' --set 'validate_*.episodes=100'
)
TARGETS=(
  masking_fr_munseen masking_fr_m0 masking_up_munseen masking_up_m0 masking_mem_munseen masking_mem_m0
  masking_p_munseen_s0 masking_p_m0_s0 masking_x_munseen_s0 masking_x_m0_s0
  evaluate_p_graph_distilled_s0 evaluate_p_mono_distilled_s0 evaluate_p_mono_pr_distilled_s0
  evaluate_p_random_distilled_s0 evaluate_p_raw_distilled_s0 evaluate_p_hidden_distilled_s0 evaluate_p_nosmooth_distilled_s0
  evaluate_p_bal0p1_s0 evaluate_p_mono_pr_s0 validate_p_bal0p1_s0
  validate_p_bal0p0_s0 validate_p_bal0p01_s0 evaluate_p_bal0p0_s0 evaluate_p_bal0p01_s0
)
case "${1:-}" in
  run) shift; exec .venv/bin/synth run "${@:-${TARGETS[@]}}" -p replication --root "$ROOT" "${SETS[@]}" --quiet ;;
  report) exec .venv/bin/synth report -p replication --root "$ROOT" "${SETS[@]}" --out reports --name replication-2core ;;
  *) echo "usage: $0 run [NODE...] | report" >&2; exit 2 ;;
esac
