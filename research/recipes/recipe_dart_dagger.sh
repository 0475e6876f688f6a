#!/usr/bin/env bash
# The DART + DAgger recipe (E3, 2026-12-15), in process: clean + DART expert demonstrations, BC, one DAgger
# round (alpha 0.10, 120 rollouts, one per training route), fine-tune. About 60 CPU minutes on
# 2 cores; each step skips work it finds done. Its results are in docs/diagnosis.md; it did not
# beat the bundled checkpoint's SR, so it is not bundled. Usage: research/recipes/recipe_dart_dagger.sh [OUT]
set -euo pipefail
cd "$(dirname "$0")/../.."
. ./env.sh
export OMP_NUM_THREADS=1
out=${1:-runs/q}
collect() { python -m difnav_policy.cli.in_process collect "$@"; }
scripts/collect_demos.sh "$out"
ros2 run difnav_policy train --bags "$out/bags/expert" "$out/bags/dart1" --val-bags "$out/bags/val_seen_expert" \
  --config ros2_ws/src/difnav_policy/config/bundled.json --steps 2000 --batch-size 64 --lr 5e-4 \
  --num-threads 1 --checkpoint-every 500 --val-every 250 --resume --out "$out/e1_lang.pt"
[ -f "$out/bags/round1/collect_summary.json" ] || collect --checkpoint "$out/e1_lang.pt" --alpha 0.1 \
  --split train --per-category 40 --episodes 120 --seed 11 --out "$out/bags/round1"
ros2 run difnav_policy train --bags "$out/bags/expert" "$out/bags/dart1" "$out/bags/round1" \
  --val-bags "$out/bags/val_seen_expert" --init "$out/e1_lang.pt" --steps 600 --batch-size 64 \
  --lr 2e-4 --num-threads 2 --val-every 200 --out "$out/e3_round1.pt"
python -m difnav_policy.cli.in_process eval --checkpoint "$out/e3_round1.pt" --split val_seen --out "$out/eval_val_seen"
