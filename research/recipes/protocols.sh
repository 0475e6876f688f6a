#!/usr/bin/env bash
# The two evaluation protocols with one training recipe (issue 6):
#   paper:  one scene per category; train on its training routes; evaluate on new routes in
#           the same scene (val_seen) and, for reference, on a scene never seen (val_unseen).
#   unseen: the same number of training episodes (360) and routes (40 per category) spread over
#           SCENES scenes per category; evaluate on val_unseen (scenes never seen) and val_seen.
# Each protocol: expert demonstrations (alpha = 1), BC training, two evaluations through the ROS
# graph. Results: $OUT/<protocol>/eval_<split>/summary.md and $OUT/protocols.md.
#
# Usage: research/recipes/protocols.sh [paper] [unseen]      (default: both)
# Environment: OUT (runs/protocols), STEPS (600), LR (3e-4), CONFIG (config/study_cpu.json),
#   SCENES (4), EVAL_PER_CATEGORY (4), SEED (0), THREADS (1).
set -euo pipefail
cd "$(dirname "$0")/../.."
. ./env.sh
export ROS_AUTOMATIC_DISCOVERY_RANGE=${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}
export ROS_DOMAIN_ID=${ROS_DOMAIN_ID:-$((RANDOM % 200 + 10))}
OUT=${OUT:-runs/protocols}
STEPS=${STEPS:-600}
LR=${LR:-3e-4}
CONFIG=${CONFIG:-ros2_ws/src/difnav_policy/config/study_cpu.json}
SCENES=${SCENES:-4}
EVAL_PER_CATEGORY=${EVAL_PER_CATEGORY:-4}
SEED=${SEED:-0}
THREADS=${THREADS:-1}
export OMP_NUM_THREADS=$THREADS
protocols=("$@")
[ ${#protocols[@]} -gt 0 ] || protocols=(paper unseen)

dataset_for() {
  case "$1" in
    paper) ros2 run difnav_sim make_dataset --no-progress >&2
           python -c "from difnav_sim.tasks.dataset import ensure_default_dataset as d; print(d())" ;;
    unseen) local dir="$OUT/unseen/dataset"
            [ -f "$dir/.complete" ] || {
              ros2 run difnav_sim make_dataset --out "$dir" --scenes-per-category "$SCENES" \
                --unseen-scenes-per-category 1 --episodes-per-scene $((40 / SCENES)) \
                --val-episodes-per-scene 8 --instructions-per-route 3 --seed "$SEED" --no-progress >&2
              touch "$dir/.complete"; }
            echo "$dir" ;;
    *) echo "unknown protocol '$1' (paper, unseen)" >&2; exit 2 ;;
  esac
}

for protocol in "${protocols[@]}"; do
  dir="$OUT/$protocol"
  mkdir -p "$dir"
  dataset=$(dataset_for "$protocol")
  [ -f "$dir/demos.done" ] || {
    ros2 run difnav_policy dagger collect --dataset "$dataset" --split train --alpha 1 \
      --config "$CONFIG" --seed "$SEED" --out "$dir/demos"
    touch "$dir/demos.done"; }
  [ -f "$dir/bc.pt" ] || ros2 run difnav_policy train --config "$CONFIG" --bags "$dir/demos" \
    --out "$dir/bc.pt" --steps "$STEPS" --lr "$LR" --seed "$SEED" --num-threads "$THREADS"
  for split in val_seen val_unseen; do
    [ -f "$dir/eval_$split/summary.md" ] || ros2 run difnav_policy evaluate --checkpoint "$dir/bc.pt" \
      --dataset "$dataset" --split "$split" --per-category "$EVAL_PER_CATEGORY" --plots 2 \
      --seed "$SEED" --out "$dir/eval_$split"
  done
done

{
  echo "# Protocols: BC, $STEPS steps, lr $LR, $(basename "$CONFIG"), seed $SEED"
  for protocol in "${protocols[@]}"; do
    for split in val_seen val_unseen; do
      echo; echo "## $protocol / $split"; echo
      cat "$OUT/$protocol/eval_$split/summary.md"
    done
  done
} > "$OUT/protocols.md"
cat "$OUT/protocols.md"
