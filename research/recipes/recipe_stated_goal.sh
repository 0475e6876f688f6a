#!/usr/bin/env bash
# The stated-goal experiment (2026-12-21): how far the words themselves can take this stack. PG1
# (recipe_joint_stop.sh, the goal point given) reaches 89.5 on the held-out routes and 87.5 on val_seen;
# R1 (the instruction only) 52.5 and 52.8. SG1 is PG1's recipe with, instead of the goal, the
# point the instruction's stop clause names (privileged_goal_point=stated: the named object's or
# doorway's centre, else the centre of the goal's room; research.landmarks.scenes.stated_goal):
# the words grounded perfectly in the map. Its SR bounds what reading the instruction can give
# this motion and stop; PG1 - SG1 is what the words leave unsaid, SG1 - R1 what the policy fails
# to ground. PG1B is PG1's control on the same data and budget as SG1. SGV is the same with a
# perfect detector of the named thing instead (privileged_goal_point=landmark_in_sight: the named object's or doorway's place only while it is
# in the camera's line of sight, nothing for a room): the input a landmark detector could give.
#   research/recipes/recipe_stated_goal.sh [OUT] [DATA] [R1DIR]  (defaults runs/s16, runs/s14: goal_data's
#   bags, runs/s15: R1 and its never-stop replays, research/recipes/recipe_landmark.sh)
. "$(dirname "$0")/research_lib.sh"
out=${1:-runs/s16}
data=${2:-runs/s14}
r1dir=${3:-runs/s15}
r1=$r1dir/r1.pt
mkdir -p $out
[ -f $r1 ] || cp ros2_ws/src/difnav_policy/checkpoints/difnav_default.pt $r1

goal_data $data $r1
# control NAME FIELD=VALUE...: PG1's recipe (R1 without its stop encoder, the motion and the
# joint stop trained, 1500 x 64) on goal_data's bags, with the config changes given
control() {
  local name=$1
  shift
  [ -f $out/$name.log.json ] || OMP_NUM_THREADS=2 $TRAIN \
    --bags $data/bags/expert $data/bags/dart1 $data/bags/r1_ns_a $data/bags/r1_ns_b \
    --val-bags $data/bags/expert_holdout --init $r1 --set stop_encoder=false "$@" \
    --train-only state_encoder action_head goal_head distance_head \
    --freeze-depth-cnn --feature-dtype float16 --steps 1500 --batch-size 64 --lr 2e-4 --num-threads 2 \
    --checkpoint-every 250 --val-every 500 --scene-dirs data/big --resume --out $out/$name.pt
}
# measured NAME PART DATASET SPLIT [IDS]: NAME's never-stop traces (seeds 0 and 1) on PART, its
# own stop by stop clause, and against R1's own stop on R1's never-stop replays of the same episodes
measured() {
  local name=$1 part=$2 dataset=$3 split=$4 ids=${5:-}
  for seed in 0 1; do  # a list of episodes: in two halves side by side; a whole split: both seeds side by side
    local dir=$out/${part}_${name}_s$seed
    [ -f $dir/stop_traces.json ] && continue
    if [ -n "$ids" ]; then
      trace $out/$name.pt $dir $seed $ids --dataset $dataset --split $split
    else
      $IN_PROCESS eval --dataset $dataset --split $split \
        --checkpoint $out/$name.pt --never-stop --trace --seed $seed --plots 0 --out $dir > $dir.log 2>&1 &
    fi
  done
  wait
  local traces="$out/${part}_${name}_s0/stop_traces.json $out/${part}_${name}_s1/stop_traces.json"
  python -m research.stops.stop_rules $traces --dataset $dataset --split $split \
    --out $out/stop_rules_${part}_$name | tail -4
  python -m research.stops.compare --a $r1dir/signals_${part}_s0/lp1.json \
    $r1dir/signals_${part}_s1/lp1.json --b $traces --names R1 ${name^^} --out $out/compare_${part}_$name | tail -3
}

control sg1 privileged_goal=true privileged_goal_point=stated
measured sg1 holdout data/big train $data/holdout_ids.txt
measured sg1 val_seen data/default val_seen
# PG1's control on SG1's data and budget (recipe_joint_stop.sh's PG1 had twice the samples, 1,413 rollouts): the goal itself
control pg1b privileged_goal=true
measured pg1b holdout data/big train $data/holdout_ids.txt
measured pg1b val_seen data/default val_seen
control sgv privileged_goal=true privileged_goal_point=landmark_in_sight
measured sgv holdout data/big train $data/holdout_ids.txt
measured sg1 val_unseen data/default val_unseen
measured pg1b val_unseen data/default val_unseen
measured sgv val_seen data/default val_seen
measured sgv val_unseen data/default val_unseen
