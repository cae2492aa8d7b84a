#!/usr/bin/env bash
# Long campaigns at the chapter's budgets (issue 28, docs/CAMPAIGNS.md): one pipeline, from a worktree of the
# campaign's tag, in phases (decisive rows first), in time boxes, with committed receipts.
#   scripts/campaign.sh NAME run HH:MM [-j N]   go on until HH:MM (the commit's worktree; resumes what is there)
#   scripts/campaign.sh NAME export             receipts of every finished run -> receipts/NAME/
#   scripts/campaign.sh NAME report             the report from the runs root and receipts -> reports/replication/
#                                               (the replication campaign) or reports/NAME-campaign/
#   scripts/campaign.sh NAME status             what is done, cached, a receipt, or to run
# NAME: replication (pipelines/replication.yaml as written), routing (Section 5.7 on MiniGrid:
# pipelines/hardrouting-keycorridor-unlockpickup.yaml at the chapter's 1M steps per run) or vizdoom (Section 5.7
# on ViZDoom basic: pipelines/hardrouting-vizdoom-basic.yaml at 102,400 steps per run).
# Keys follow the code: a later commit that touches a stage's code or config re-keys its runs, so a campaign
# runs on one commit ($CAMPAIGN_COMMIT overrides the default) and its report is made by that commit's code. The
# commit is named by its hash, and main reaches it (a campaign branch is merged into main with -s ours): a fresh
# clone of main has no tags and no other branches. $CAMPAIGN_PHASES (e.g. "3 5") runs only those phases. The runs
# root ($SYNTH_RUNS, default /work/runs-NAME) survives only on the same machine; on a fresh one the receipts
# stand for the finished runs and the cheap upstream a node needs is recomputed under the same keys.
set -euo pipefail
MAIN=$(cd "$(dirname "$0")/.." && pwd)
NAME=${1:?usage: $0 replication|routing|vizdoom run HH:MM [-j N] | export | report | status}; shift
SETS=()   # --set overrides that define the campaign (the same on every command: they enter the keys)
WHOLE=()  # stages whose receipts carry their weights (the costly upstream)
case "$NAME" in
  replication)
    COMMIT=${CAMPAIGN_COMMIT:-9c129e1}; PIPELINE=replication;  # campaign-replication-1.7
    REPORT=replication  # the chapter's budgets' report is reports/replication/ (the 1/20 one: replication-2core)
    WHOLE=(--whole teacher)
    # its commit's avx2 profile asks MKL for its AVX2 branch, which MKL grants on Intel CPUs only: elsewhere
    # MKL is told it runs on one (mkl_shim), and computes the Intel machine's bytes (docs/CAMPAIGNS.md)
    VENDOR_BOUND=1
    # decisive first (Table 5.4's paper-strength rows, 3 full-pipeline seeds), then the sweeps, the strong
    # teacher, the wording ablation and the auxiliary chains
    PHASES=(
      "evaluate_p_bal validate_p_bal evaluate_p_mono_pr evaluate_p_mono evaluate_p_graph_distilled evaluate_p_mono_pr_distilled
       evaluate_p_mono_distilled evaluate_p_features evaluate_p_features_distilled evaluate_p_nosmooth evaluate_p_nosmooth_distilled
       evaluate_p_hmm evaluate_p_mono_teacher"
      "evaluate_p_hs evaluate_p_k5_hs evaluate_p_ks evaluate_p_own masking_p"
      "evaluate_x evaluate_x_features evaluate_x_nosmooth evaluate_x_mono_pr evaluate_x_graph_distilled
       evaluate_x_mono_pr_distilled masking_x"
      "teacher_w_defaults teacher_w_ent teacher_w_epochs teacher_w_batch teacher_w_curriculum"
      "evaluate_fr evaluate_fr_features evaluate_up evaluate_up_hmm evaluate_mem masking_fr masking_up masking_mem"
    ) ;;
  routing)
    # Tables 5.8-5.10 on MiniGrid: hard routing, soft MoE and soft top-2, 3 seeds, 1M env steps per run (the
    # chapter's budget; the pipeline as written runs 30,720), over the synthesis pools first, then fresh units,
    # then Table 5.11's hard-routing ablations (H, lambda_ac, switching penalty over each pool; K over fresh units)
    # campaign-routing-4: the vendor-neutral numerics (b8759b3), so every machine computes the same bytes; the
    # 18 receipts of campaign-routing-3 (40435a1, Intel only) are in receipts/archive/routing-40435a1;
    # campaign-routing-5 (b4267e9): -4 and the report's zero-denominator fix (df0b8b9), no key changed;
    # campaign-routing-6 (1331325): -5 and the report's hours spent (5680c0c, 26ac0b2 cherry-picked), no key changed
    # campaign-routing-7 (675fba8): -6 and the summary's weak-teacher caveat on its rows only (e3722c3), no key changed
    COMMIT=${CAMPAIGN_COMMIT:-675fba8}; PIPELINE=hardrouting-keycorridor-unlockpickup
    REPORT=routing-campaign  # reports/hardrouting-keycorridor-unlockpickup/ holds the pipeline's own budgets
    SETS=(--set 'route_*.total_timesteps=1000000')
    PHASES=("evaluate_kc_distilled evaluate_up_distilled eval_kc_pool eval_up_pool" "eval_kc_fresh eval_up_fresh"
            "eval_kc_abl_h eval_kc_abl_ac eval_kc_abl_switch eval_up_abl_h eval_up_abl_ac eval_up_abl_switch
             eval_kc_abl_k eval_up_abl_k") ;;
  vizdoom)
    # Section 5.7 on ViZDoom basic (issue 28, item 4): the three methods, 3 seeds, at 102,400 env steps per run,
    # the budget read off reports/hardrouting-vizdoom-basic's learning curves (hard routing still rising at
    # 40,960; docs/CAMPAIGNS.md); the chapter's 1M is about 71 CPU h here. One seed of the three methods per phase.
    # 5575973: main when the campaign first started (46bef8d was named until then, no run made by it), so its
    # report has main's report code (the replication verdicts as one pipeline-level section, the hours spent);
    # c679fa9: 5575973 and the scheduler's deepest-first order (an evaluation before the next training), no key changed
    COMMIT=${CAMPAIGN_COMMIT:-c679fa9}; PIPELINE=hardrouting-vizdoom-basic
    REPORT=vizdoom-campaign
    SETS=(--set 'route_*.total_timesteps=102400')
    PHASES=("eval_basic_long_hard_s1 eval_basic_long_soft_s1 eval_basic_long_topk_s1"
            "eval_basic_long_hard_s2 eval_basic_long_soft_s2 eval_basic_long_topk_s2"
            "eval_basic_long_hard_s3 eval_basic_long_soft_s3 eval_basic_long_topk_s3") ;;
  *) echo "unknown campaign $NAME: expected replication, routing or vizdoom" >&2; exit 2 ;;
esac
TREE=${CAMPAIGN_TREE:-$(dirname "$MAIN")/campaign-$NAME}
ROOT=${SYNTH_RUNS:-/work/runs-$NAME}
RECEIPTS=$MAIN/receipts/$NAME
SYNTH=("$MAIN/.venv/bin/synth")

mkl_shim() {  # a vendor-bound campaign on a CPU that is not Intel's: main's MKL vendor shim (synth/mkl_intel_shim.c,
  # built by main's synth.numerics) preloaded into synth and every process it starts, as main's default profile
  # loads it ($CAMPAIGN_MKL_SHIM=0: not, for a run begun without it, to finish as it began)
  [ -n "${VENDOR_BOUND:-}" ] && [ "${CAMPAIGN_MKL_SHIM:-1}" != 0 ] || return 0
  local shim  # main's synth decides (nothing on an Intel CPU), not the worktree's: python -c puts the working
  # directory first on its path
  shim=$(cd "$MAIN" && PYTHONPATH=$MAIN .venv/bin/python -c 'from synth import numerics; print(numerics.load_mkl_shim() or "")') \
    || exit 2
  [ -n "$shim" ] || return 0
  export LD_PRELOAD=$shim${LD_PRELOAD:+:$LD_PRELOAD}
  echo "campaign $NAME: not an Intel CPU; MKL is told it is one (LD_PRELOAD=$shim), as the campaign's profile needs" >&2
}

tree() {  # the commit's worktree (made once, moved to the commit when it is elsewhere); the receipts, once there are any
  git -C "$MAIN" cat-file -e "$COMMIT^{commit}" 2>/dev/null \
    || { echo "campaign $NAME: commit $COMMIT is not in this clone (main must reach it: docs/CAMPAIGNS.md)" >&2; exit 2; }
  [ -d "$TREE" ] || git -C "$MAIN" worktree add --detach "$TREE" "$COMMIT" >/dev/null
  cd "$TREE"
  if [ "$(git rev-parse HEAD)" != "$(git rev-parse "$COMMIT^{commit}")" ]; then
    git diff --quiet HEAD || { echo "$TREE has uncommitted changes; not moving it to $COMMIT" >&2; exit 2; }
    git checkout -q --detach "$COMMIT"
  fi
  export PYTHONPATH=$TREE  # the tag's synth, not the main checkout's (editable install)
  FROM=()
  if [ -d "$RECEIPTS" ]; then FROM=(--receipts "$RECEIPTS"); fi
}

main() {  # one function, parsed whole before it runs, and the call and exit on one line after it: bash reads
  # nothing of this file once a campaign runs, so editing it under a running campaign is safe
case "${1:-}" in
  run)
    until=${2:?usage: $0 $NAME run HH:MM [-j N]}; shift 2
    tree; mkl_shim
    local picked=() i
    for i in ${CAMPAIGN_PHASES:-$(seq ${#PHASES[@]})}; do
      [[ $i =~ ^[0-9]+$ && $i -ge 1 && $i -le ${#PHASES[@]} ]] \
        || { echo "CAMPAIGN_PHASES: no phase $i (1-${#PHASES[@]})" >&2; exit 2; }
      picked+=("${PHASES[$((i - 1))]}")
    done
    for phase in "${picked[@]}"; do  # a phase starts once the one before it has nothing left to run
      # shellcheck disable=SC2086
      nice -n 5 "${SYNTH[@]}" -q run -p "$PIPELINE" --root "$ROOT" "${FROM[@]}" "${SETS[@]}" --until "$until" \
        "${@:--j 2}" $phase || exit $?
    done ;;
  export)  # the receipts stand for their runs, so a fresh machine's export keeps the earlier sessions' nodes (synth
    # does so by itself since b94933a; the campaigns' commits may predate it, so they are passed here)
    tree; exec "${SYNTH[@]}" receipts export -p "$PIPELINE" --root "$ROOT" "${FROM[@]}" "${SETS[@]}" --out "$RECEIPTS" \
      "${WHOLE[@]}" ;;
  report)
    tree
    # straight into main's reports/ (outside the runs root: no tb links), under the campaign's report name
    "${SYNTH[@]}" report -p "$PIPELINE" --root "$ROOT" "${FROM[@]}" "${SETS[@]}" --out "$MAIN/reports" --name "$REPORT"
    local dest=$MAIN/reports/$REPORT
    # which code made it, from what: the report is the campaign commit's, not main's
    "$MAIN/.venv/bin/python" - "$RECEIPTS/index.json" "$NAME" "$COMMIT" > "$dest/CAMPAIGN.md" <<'PY'
import json, sys
from pathlib import Path
index, name, commit = Path(sys.argv[1]), sys.argv[2], sys.argv[3]
meta = json.loads(index.read_text()) if index.exists() else {}
got = f"{len(meta['nodes'])} receipts exported {meta['exported']} by commit {meta['commit'][:7]}" if meta else "no receipts"
print(f"# Campaign `{name}`\n\nMade by `scripts/campaign.sh {name} report` with the code of the campaign's commit "
      f"{commit} (not main's), from its runs root and `receipts/{name}/` ({got}). docs/CAMPAIGNS.md says how to "
      "resume or regenerate it.")
PY
    ;;
  status) tree; exec "${SYNTH[@]}" status -p "$PIPELINE" --root "$ROOT" "${FROM[@]}" "${SETS[@]}" ;;
  *) echo "usage: $0 $NAME run HH:MM [-j N] | export | report | status" >&2; exit 2 ;;
esac
}
main "$@"; exit $?  # one line: bash has read it whole before main runs, so it never reads on after main returns
