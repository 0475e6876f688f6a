#!/usr/bin/env bash
# Session 4's recipe (2026-12-15): the data lever "more routes per scene", with routes that share
# their start pose. data/shared adds 81 train routes to each seen scene and 2 train-only scenes
# per category (121 routes each), in groups of 3 routes from one start pose to 3 goals; its
# val_seen and val_unseen are the default dataset's. One clean and one DART (25 deg) expert
# demonstration per added route (the first instruction of each), on top of session 3's 360 + 360
# demonstrations of the default train split, then BC from scratch. Each step skips work it finds
# done; the training resumes. Usage: scripts/recipe_more_routes.sh [OUT]
set -euo pipefail
cd "$(dirname "$0")/.."
. ./env.sh
export OMP_NUM_THREADS=1
out=${1:-runs/q}
config=ros2_ws/src/difnav_policy/config/bundled.json
collect() { python -m difnav_policy.evaluation.in_process collect "$@"; }
cache() { python -m difnav_policy.data.features --config "$config" --no-progress "$@"; }
[ -f "$out/bags/expert/collect_summary.json" ] || collect --split train --out "$out/bags/expert"
[ -f "$out/bags/dart1/collect_summary.json" ] || collect --split train --dart-noise-deg 25 --seed 1 --out "$out/bags/dart1"
[ -f "$out/bags/val_seen_expert/collect_summary.json" ] || collect --split val_seen --out "$out/bags/val_seen_expert"
[ -f data/shared/dataset.json ] || python -m difnav_sim.tasks.dataset --out data/shared --no-progress \
  --val-episodes-per-scene 8 --extra-train-routes-per-scene 81 --extra-train-scenes-per-category 2 --goals-per-start 3
# route-balanced order puts the 120 default train routes first: --skip 120 leaves the added ones
added=(--dataset data/shared --split train --skip 120 --episodes 969)
[ -f "$out/bags/shared_expert/collect_summary.json" ] || collect "${added[@]}" --out "$out/bags/shared_expert"
[ -f "$out/bags/shared_dart/collect_summary.json" ] || collect "${added[@]}" --dart-noise-deg 25 --seed 2 \
  --out "$out/bags/shared_dart" &
cache "$out/bags/expert" "$out/bags/dart1" "$out/bags/val_seen_expert" "$out/bags/shared_expert"
wait
cache "$out/bags/shared_dart"
python -m difnav_policy.training.train --bags "$out/bags/expert" "$out/bags/dart1" "$out/bags/shared_expert" \
  "$out/bags/shared_dart" --val-bags "$out/bags/val_seen_expert" --config "$config" --steps 3000 \
  --batch-size 64 --lr 5e-4 --num-threads 2 --checkpoint-every 500 --val-every 500 --resume \
  --out "$out/e4_shared.pt"
