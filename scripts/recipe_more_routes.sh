#!/usr/bin/env bash
# Session 4's recipe (2026-12-15): the data lever "more routes per scene". data/extended adds 80
# train routes to each seen scene and 2 train-only scenes per category (120 routes each); its
# val_seen and val_unseen are the default dataset's. One clean and one DART (25 deg) expert
# demonstration per route (1080 routes, route-balanced: the first instruction of each route), on
# top of session 3's 360 + 360 demonstrations of the default train split, then BC from scratch.
# Each step skips work it finds done; the training resumes. Usage: scripts/recipe_more_routes.sh [OUT]
set -euo pipefail
cd "$(dirname "$0")/.."
. ./env.sh
export OMP_NUM_THREADS=1
out=${1:-runs/q}
config=ros2_ws/src/difnav_policy/config/bundled.json
collect() { python -m difnav_policy.evaluation.in_process collect "$@"; }
cache() { python -m difnav_policy.data.features --config "$config" "$@"; }
[ -f data/extended/dataset.json ] || python -m difnav_sim.tasks.dataset --out data/extended --no-progress \
  --val-episodes-per-scene 8 --extra-train-routes-per-scene 80 --extra-train-scenes-per-category 2
ext=(--dataset data/extended --split train --episodes 1080)
[ -f "$out/bags/ext_expert/collect_summary.json" ] || collect "${ext[@]}" --out "$out/bags/ext_expert"
[ -f "$out/bags/ext_dart/collect_summary.json" ] || collect "${ext[@]}" --dart-noise-deg 25 --seed 2 \
  --out "$out/bags/ext_dart" &
cache "$out/bags/ext_expert"
wait
cache "$out/bags/ext_dart"
python -m difnav_policy.training.train --bags "$out/bags/expert" "$out/bags/dart1" "$out/bags/ext_expert" \
  "$out/bags/ext_dart" --val-bags "$out/bags/val_seen_expert" --config "$config" --steps 3000 \
  --batch-size 64 --lr 5e-4 --num-threads 2 --checkpoint-every 500 --val-every 500 --resume \
  --out "$out/e4_routes.pt"
