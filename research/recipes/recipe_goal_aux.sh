#!/usr/bin/env bash
# The goal-auxiliary runs as run (2026-12-16), in process: the default dataset's clean + DART expert
# demonstrations, then E1b (config/bundled.json), E5 (+ goal_auxiliary_weight 0.5) and E6
# (E5 + panorama_instruction_attention), 2000 x 64 each, their whole-split evaluations and
# grounding tables. About 3 CPU hours on 2 cores when run alone; each step skips what it finds
# done. Results: docs/experiments.md (E1b, E5, E6). Usage: research/recipes/recipe_goal_aux.sh [OUT]
set -euo pipefail
cd "$(dirname "$0")/../.."
. ./env.sh
export OMP_NUM_THREADS=1
out=${1:-runs/q}
scripts/collect_demos.sh "$out"
bundled=ros2_ws/src/difnav_policy/config/bundled.json
python -m difnav_policy.cli.features --config "$bundled" "$out/bags/expert" "$out/bags/dart1" "$out/bags/val_seen_expert"
mkdir -p "$out/configs"
python - "$bundled" "$out/configs" <<'PY'
import json, sys
base = json.load(open(sys.argv[1]))
json.dump({**base, "goal_auxiliary_weight": 0.5}, open(f"{sys.argv[2]}/goal_aux.json", "w"), indent=1)
json.dump({**base, "goal_auxiliary_weight": 0.5, "panorama_instruction_attention": True},
          open(f"{sys.argv[2]}/goal_aux_pano_attn.json", "w"), indent=1)
PY
for run in "e1b_lang $bundled" "e5_goal $out/configs/goal_aux.json" "e6_goal_pano $out/configs/goal_aux_pano_attn.json"; do
  set -- $run
  ros2 run difnav_policy train --bags "$out/bags/expert" "$out/bags/dart1" --val-bags "$out/bags/val_seen_expert" \
    --config "$2" --steps 2000 --batch-size 64 --lr 5e-4 --num-threads 2 --checkpoint-every 250 --val-every 250 \
    --resume --out "$out/$1.pt"
  for split in val_seen val_unseen; do
    python -m difnav_policy.cli.in_process eval --checkpoint "$out/$1.pt" --split $split --out "$out/eval_$1_$split"
  done
  python -m difnav_policy.cli.validation --checkpoint "$out/$1.pt" --bags "$out/bags/val_seen_expert" | tee "$out/ground_$1.md"
done
python -m research.probes.probe_views --train "$out/bags/expert" --test "$out/bags/val_seen_expert" | tee "$out/probe_views.md"
