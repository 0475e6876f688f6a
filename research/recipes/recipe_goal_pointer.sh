#!/usr/bin/env bash
# The goal-pointer experiment (2026-12-21): where the instruction's goal is, read from the views.
# The point-goal control PG1 (recipe_joint_stop.sh, 89.5 on the held-out routes) showed that the whole gap
# in the training scenes is the goal's location, and R1's goal head (an MLP on S_t) has r 0.19
# with the true distance on new routes. The views themselves know the objects the instructions
# name (docs/probe_views.md, AUC 0.98), so this recipe poses the goal as a pointer over the
# panorama's views (goal_head_kind=view_pointer, research/extension/goal_pointers.py) on R1's fixed encoder and
# compares it with R1's own goal head, teacher-forced and as a stop on R1's never-stop traces.
# Built for a fresh machine: the data is data/big's expert and DART demonstrations (the commands of
# scripts/recipe_big_routes.sh), the held-out routes those of every recipe since. Every step skips
# what it finds done.
#   research/recipes/recipe_goal_pointer.sh [OUT]     (default runs/s14)
. "$(dirname "$0")/research_lib.sh"
out=${1:-runs/s14}
r1=ros2_ws/src/difnav_policy/checkpoints/difnav_default.pt
mkdir -p $out

# Data: goal_data (research_lib.sh)
goal_data $out $r1

# GP1: the view pointer
fit_goal_head $out $out $r1 gp1 goal_head_kind=view_pointer
# GP1's never-stop traces of the held-out routes: R1's motion and stop decision for decision,
# with the pointer's distance beside them
traced $out/gp1.pt $out holdout gp1 $out/holdout_ids.txt
# GP2: GP1 with the state encoder and the waypoint head training too (R1's round recipe, the
# frozen stop kept), so that the pointer's target can shape the view tokens it reads
[ -f $out/gp2.log.json ] || OMP_NUM_THREADS=2 $TRAIN \
  --bags $out/bags/expert $out/bags/dart1 $out/bags/r1_ns_a $out/bags/r1_ns_b \
  --val-bags $out/bags/expert_holdout --init $out/gp1.pt --train-only state_encoder action_head goal_head \
  --freeze-depth-cnn --feature-dtype float16 --steps 1000 --batch-size 64 --lr 2e-4 --num-threads 2 \
  --checkpoint-every 250 --val-every 500 --resume --out $out/gp2.pt
# GP2's never-stop traces of the held-out routes, and GP2 against R1 (GP1's traces are R1's
# trajectories and stop) with each one's own stop
traced $out/gp2.pt $out holdout gp2 $out/holdout_ids.txt
python -m research.stops.compare --a $out/holdout_gp1_s0/stop_traces.json \
  $out/holdout_gp1_s1/stop_traces.json --b $out/holdout_gp2_s0/stop_traces.json \
  $out/holdout_gp2_s1/stop_traces.json --names R1 GP2 --out $out/compare_holdout_gp2
