#!/usr/bin/env bash
# The landmark-stop experiment (2026-12-21): the stop as "the thing the instruction names is in sight,
# and near". R1 loses 27 of its 79 points of ceiling to the stop on the held-out routes, most on
# instructions that end at an object ("wait by the white fridge"). recipe_goal_pointer.sh's pointer aimed at
# the goal point, which is mostly behind walls: no perceptual target. This recipe aims the same
# pointer at the named landmark (goal_head_kind=landmark_pointer: a view, or "not in sight",
# from line of sight in the dataset's scenes, research/landmarks/), trained alone on R1's fixed
# encoder (LP1), and measures it as a stop against R1's own and against two privileged controls:
# the true landmark (stop_signals --landmark-control) and the true goal room
# (research/probes/room_stop_control.py).
# Every head trained alone on R1's encoder moves exactly as R1 does, so R1's never-stop rollouts
# are collected once as bags (the held-out routes, val_seen, val_unseen; sampler seeds 0 and 1)
# and every stop rule is replayed on them with stop_signals, without rendering again.
#   research/recipes/recipe_landmark.sh [OUT] [DATA]     (defaults runs/s15, runs/s14: goal_data's bags)
. "$(dirname "$0")/research_lib.sh"
out=${1:-runs/s15}
data=${2:-runs/s14}
r1=$out/r1.pt  # R1, copied so that a later bundle does not change what the rollouts ran
mkdir -p $out
[ -f $r1 ] || cp ros2_ws/src/difnav_policy/checkpoints/difnav_default.pt $r1

goal_data $data $r1
fit_goal_head $data $out $r1 lp1 goal_head_kind=landmark_pointer

# r1_rollouts PART SPLIT DATASET [COLLECT ARGS...]: R1's never-stop rollouts as bags, seeds 0 and 1
r1_rollouts() {
  local part=$1 split=$2 dataset=$3
  shift 3
  for seed in 0 1; do
    [ -f $out/bags/r1_${part}_ns_s$seed/collect_summary.json ] || $IN_PROCESS \
      collect --dataset $dataset --split $split --checkpoint $r1 --alpha 0 --never-stop --seed $seed --resume \
      --out $out/bags/r1_${part}_ns_s$seed "$@" > $out/collect_${part}_s$seed.log 2>&1 &
  done
  wait
  features $out/bags/r1_${part}_ns_s0 &
  features $out/bags/r1_${part}_ns_s1 &
  wait
}
# replay PART DATASET SPLIT: LP1's signals and the landmark control on PART's bags, their rules by
# stop clause, LP1's best landmark rule and the control against R1's own stop, the room control
replay() {
  local part=$1 dataset=$2 split=$3
  for seed in 0 1; do
    [ -f $out/signals_${part}_s$seed/lp1.json ] || python -m research.stops.stop_signals \
      --bags $out/bags/r1_${part}_ns_s$seed --checkpoints $out/lp1.pt --out $out/signals_${part}_s$seed --no-progress
    [ -f $out/landmark_control_${part}_s$seed/r1.json ] || python -m research.stops.stop_signals \
      --bags $out/bags/r1_${part}_ns_s$seed --checkpoints $r1 --landmark-control $dataset \
      --out $out/landmark_control_${part}_s$seed --no-progress
  done
  local lp1="$out/signals_${part}_s0/lp1.json $out/signals_${part}_s1/lp1.json"
  local control="$out/landmark_control_${part}_s0/r1.json $out/landmark_control_${part}_s1/r1.json"
  python -m research.stops.stop_rules $lp1 --dataset $dataset --split $split \
    --out $out/stop_rules_${part}_lp1 | tail -4
  python -m research.stops.stop_rules $control --dataset $dataset --split $split \
    --out $out/stop_rules_${part}_landmark_control | tail -4
  # the rules chosen on the held-out routes: goal_head_m < 2 m twice in a row, else R1's own stop
  # until the landmark is first placed within 9 m (the best of both sweeps there)
  python -m research.stops.compare --a $lp1 --b $lp1 --names R1 LP1 --rule-b goal_head_m 2 2 \
    --rule-b-fallback 9 --out $out/compare_${part}_lp1 | tail -3
  python -m research.stops.compare --a $lp1 --b $control --names R1 landmark-control \
    --rule-b goal_head_m 2 2 --rule-b-fallback 9 --out $out/compare_${part}_landmark_control | tail -3
  python -m research.probes.room_stop_control --traces $lp1 --dataset $dataset --split $split \
    | tee $out/room_stop_control_${part}.txt
}

r1_rollouts holdout train data/big --episode-ids $data/holdout_ids.txt
replay holdout data/big train
r1_rollouts val_seen val_seen data/default
r1_rollouts val_unseen val_unseen data/default
replay val_seen data/default val_seen
replay val_unseen data/default val_unseen
