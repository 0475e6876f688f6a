#!/usr/bin/env bash
# Session 14's experiment (2026-12-21): where the instruction's goal is, read from the views.
# Session 13's point-goal control (PG1, 89.5 on the held-out routes) showed that the whole gap
# in the training scenes is the goal's location, and R1's goal head (an MLP on S_t) has r 0.19
# with the true distance on new routes. The views themselves know the objects the instructions
# name (docs/probe_views.md, AUC 0.98), so this recipe poses the goal as a pointer over the
# panorama's views (goal_head_kind=view_pointer, model/goal_head.py) on R1's fixed encoder and
# compares it with R1's own goal head, teacher-forced and as a stop on R1's never-stop traces.
# Built for a fresh machine: the data is data/big's expert and DART demonstrations (session 6's
# commands), the held-out routes those of sessions 6-13. Every step skips what it finds done.
#   scripts/recipe_goal_pointer.sh [OUT]     (default runs/s14)
. "$(dirname "$0")/recipe_lib.sh"
out=${1:-runs/s14}
r1=ros2_ws/src/difnav_policy/checkpoints/difnav_default.pt
mkdir -p $out

# Data: the datasets, 1440 clean and 1440 DART demonstrations, the held-out routes' bags moved
# out, the val_seen demonstrations, and their feature caches
[ -d data/default ] || ros2 run difnav_sim make_dataset --out data/default --val-episodes-per-scene 8 --no-progress
[ -d data/big ] || ros2 run difnav_sim make_dataset --out data/big --extra-train-routes-per-scene 120 \
  --extra-train-scenes-per-category 2 --goals-per-start 3 --val-episodes-per-scene 8 --no-progress
[ -f $out/bags/expert/collect_summary.json ] || rollouts --episodes 1440 --out $out/bags/expert &
[ -f $out/bags/dart1/collect_summary.json ] || rollouts --skip 1440 --episodes 1440 --dart-noise-deg 25 \
  --seed 1 --out $out/bags/dart1 &
wait
[ -f $out/holdout_ids.txt ] || python scripts/holdout_routes.py data/big data/default --out $out/holdout_ids.txt \
  --exclude $out/bags/expert $out/bags/dart1
[ -f $out/bags/val_seen_expert/collect_summary.json ] || python -m difnav_policy.evaluation.in_process collect \
  --dataset data/big --split val_seen --out $out/bags/val_seen_expert
features $out/bags/expert $out/bags/val_seen_expert &
features $out/bags/dart1 $out/bags/expert_holdout $out/bags/dart1_holdout &
wait

# R1's own never-stop rollouts on the third instruction of 80 training routes, every state
# labelled by the expert (DAgger's rollouts): the pointer is judged on the policy's states, so it
# also sees some in training. The held-out routes leave them too (the same 27 routes). 480 were
# planned; R1 (two state encoders, bags written) took 12 s per rollout here, so session 14 cut
# the collection at 40 per process.
own_rollouts $r1 $out/bags/r1_ns_a 2880 $out/bags/r1_ns_b 3120 40 $out/holdout_ids_again.txt $out/holdout_ids.txt

# fit_goal_head NAME [FIELD=VALUE...]: a new goal head trained alone on R1's fixed encoder (everything
# else of R1 kept to the last weight, so its motion and its stop are R1's), 3000 x 64
fit_goal_head() {
  local name=$1
  shift
  [ -f $out/$name.log.json ] || OMP_NUM_THREADS=2 ros2 run difnav_policy train \
    --bags $out/bags/expert $out/bags/dart1 $out/bags/r1_ns_a $out/bags/r1_ns_b \
    --val-bags $out/bags/expert_holdout --init $r1 --set "$@" --fresh goal_head --train-only goal_head \
    --freeze-depth-cnn --feature-dtype float16 --steps 3000 --batch-size 64 --lr 5e-4 --num-threads 2 \
    --checkpoint-every 250 --val-every 500 --resume --out $out/$name.pt
}
# GP1: the view pointer
fit_goal_head gp1 goal_head_kind=view_pointer
# GP1's never-stop traces of the held-out routes: R1's motion and stop decision for decision,
# with the pointer's distance beside them
traced $out/gp1.pt $out holdout gp1 $out/holdout_ids.txt
# GP2: GP1 with the state encoder and the waypoint head training too (R1's round recipe, the
# frozen stop kept), so that the pointer's target can shape the view tokens it reads
[ -f $out/gp2.log.json ] || OMP_NUM_THREADS=2 ros2 run difnav_policy train \
  --bags $out/bags/expert $out/bags/dart1 $out/bags/r1_ns_a $out/bags/r1_ns_b \
  --val-bags $out/bags/expert_holdout --init $out/gp1.pt --train-only state_encoder action_head goal_head \
  --freeze-depth-cnn --feature-dtype float16 --steps 1000 --batch-size 64 --lr 2e-4 --num-threads 2 \
  --checkpoint-every 250 --val-every 500 --resume --out $out/gp2.pt
# GP2's never-stop traces of the held-out routes, and GP2 against R1 (GP1's traces are R1's
# trajectories and stop) with each one's own stop
traced $out/gp2.pt $out holdout gp2 $out/holdout_ids.txt
python -m difnav_policy.evaluation.compare --a $out/holdout_gp1_s0/stop_traces.json \
  $out/holdout_gp1_s1/stop_traces.json --b $out/holdout_gp2_s0/stop_traces.json \
  $out/holdout_gp2_s1/stop_traces.json --names R1 GP2 --out $out/compare_holdout_gp2
