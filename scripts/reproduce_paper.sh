#!/usr/bin/env bash
# The paper's protocol from nothing (DifNav, Table 1 and the DAgger ablation): the paper dataset
# from its seed, then per scene category one model: BC on clean expert demonstrations, 5 DAgger
# rounds at alpha 0.10, the final fine-tune on the aggregate, and the alpha ablation (0.25, 0.50,
# 0.75) on narrow_space. Writes OUT/results.md, OUT/results.csv and OUT/sr_per_round.png.
#
#   scripts/reproduce_paper.sh [OUT]          (default runs/paper)
#
# Resumable: run it again after an interruption and it goes on where it stopped. Each category's
# main chain (BC, the alpha 0.10 rounds, the final fine-tune, their measurements) runs as one
# process, side by side (CATEGORIES="open_area" runs one); once narrow_space's BC is measured, each
# ablation alpha (0.25, 0.50, 0.75) runs as a process of its own beside them (ABLATION=0 leaves
# the ablation out).
# Extra flags for `python -m difnav_policy.cli.paper run` go in PAPER_FLAGS (e.g. "--bc-steps 1200").
# At the end every finished category's final model is bundled (float16 weights) as
# ros2_ws/src/difnav_policy/checkpoints/paper/<category>.pt; BUNDLE=0 skips that.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
set +u; . ./env.sh; set -u
OUT="${1:-runs/paper}"
CATEGORIES="${CATEGORIES:-open_area narrow_space stairs}"
mkdir -p "$OUT"
# The dataset first, once, so that the processes below do not make it side by side.
python -m difnav_policy.cli.paper run --out "$OUT" --categories open_area --prepare-only ${PAPER_FLAGS:-}
pids=()
for category in $CATEGORIES; do
  python -m difnav_policy.cli.paper run --out "$OUT" --categories "$category" --main-only \
    ${PAPER_FLAGS:-} > "$OUT/run_$category.log" 2>&1 &
  pids+=($!)
  echo "[paper] $category: progress in $OUT/run_$category.log, step logs in $OUT/logs/"
done
if [ "${ABLATION:-1}" = 1 ] && [[ " $CATEGORIES " == *" narrow_space "* ]]; then
  for alpha in 0.25 0.50 0.75; do
    # after the main chain has trained and measured BC, which the ablation starts from
    (while [ ! -f "$OUT/narrow_space/eval/bc_val_seen/summary.json" ]; do sleep 30; done
     python -m difnav_policy.cli.paper run --out "$OUT" --categories narrow_space --only-alphas "$alpha" \
       ${PAPER_FLAGS:-} > "$OUT/run_narrow_space_alpha_$alpha.log" 2>&1) &
    pids+=($!)
    echo "[paper] narrow_space alpha $alpha: progress in $OUT/run_narrow_space_alpha_$alpha.log"
  done
fi
status=0
for pid in "${pids[@]}"; do wait "$pid" || status=1; done
python -m difnav_policy.cli.paper report --out "$OUT" ${PAPER_FLAGS:-}
if [ "${BUNDLE:-1}" = 1 ]; then
  for category in $CATEGORIES; do
    final="$OUT/$category/alpha_0.10/final.pt"
    [ -f "$OUT/$category/alpha_0.10/final.done" ] || { echo "[paper] $category: no final model yet, not bundled"; continue; }
    python scripts/bundle_checkpoint.py "$final" --fp16 \
      --out "ros2_ws/src/difnav_policy/checkpoints/paper/$category.pt" \
      --description "DifNav per-scene model ($category), the paper's protocol (scripts/reproduce_paper.sh): BC on clean expert demonstrations, 5 DAgger rounds at alpha 0.10, final fine-tune on the aggregate"
  done
fi
exit $status
