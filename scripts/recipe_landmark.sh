#!/usr/bin/env bash
# Session 15's experiment (2026-12-21): the stop as "the thing the instruction names is in sight,
# and near". R1 loses 27 of its 79 points of ceiling to the stop on the held-out routes, most on
# instructions that end at an object ("wait by the white fridge"). Session 14's pointer aimed at
# the goal point, which is mostly behind walls: no perceptual target. This recipe aims the same
# pointer at the named landmark (goal_head_kind=landmark_pointer: a view, or "not in sight",
# from line of sight in the dataset's scenes, data/landmarks.py), trained alone on R1's fixed
# encoder (LP1), and replays stop rules on LP1's never-stop traces, which are R1's trajectories
# and R1's own stop with the landmark's distance beside them.
#   scripts/recipe_landmark.sh [OUT] [DATA]     (defaults runs/s15, runs/s14: goal_data's bags)
. "$(dirname "$0")/recipe_lib.sh"
out=${1:-runs/s15}
data=${2:-runs/s14}
r1=ros2_ws/src/difnav_policy/checkpoints/difnav_default.pt
mkdir -p $out

goal_data $data $r1
fit_goal_head $data $out $r1 lp1 goal_head_kind=landmark_pointer
traced $out/lp1.pt $out holdout lp1 $data/holdout_ids.txt
