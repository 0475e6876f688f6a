#!/usr/bin/env bash
# E7's recipe as run (2026-12-16; the bundled R1 starts from E7), in process, one command: E6 (config
# bundled.json + goal_auxiliary_weight 0.5 + panorama_instruction_attention, 2000 x 64 on the
# default dataset's clean + DART demonstrations), then E7: E6 continued for 7000 x 64 with its
# depth CNN frozen on data/big (1440 routes in 9 scenes, shared starts), less a held-out part of
# train (27 routes) on which the stop threshold is chosen; then the whole val_seen and
# val_unseen. About 2.5 hours on 2 cores when run alone; every step skips what it finds done
# and the trainings resume. Results: docs/experiments.md (E6, E7).
#   scripts/recipe_big_routes.sh [OUT]     (default runs/s6; E6 goes to OUT/e6)
set -euo pipefail
cd "$(dirname "$0")/.."
. ./env.sh
export OMP_NUM_THREADS=1
out=${1:-runs/s6}
bundled=ros2_ws/src/difnav_policy/config/bundled.json
eval_run() { python -m difnav_policy.cli.in_process eval --dataset data/big "$@"; }

# E6, unless given: OUT/e6/e6_goal_pano.pt
e6=$out/e6/e6_goal_pano.pt
if [ ! -f "$out/e6/.done" ]; then
  scripts/collect_demos.sh "$out/e6"
  python -m difnav_policy.cli.features --config "$bundled" "$out/e6/bags/expert" "$out/e6/bags/dart1"
  python - "$bundled" "$out/e6/goal_aux_pano_attn.json" <<'PY'
import json, sys
json.dump({**json.load(open(sys.argv[1])), "goal_auxiliary_weight": 0.5,
           "panorama_instruction_attention": True}, open(sys.argv[2], "w"), indent=1)
PY
  OMP_NUM_THREADS=2 ros2 run difnav_policy train --bags "$out/e6/bags/expert" "$out/e6/bags/dart1" \
    --config "$out/e6/goal_aux_pano_attn.json" --steps 2000 --batch-size 64 --lr 5e-4 --num-threads 2 \
    --checkpoint-every 250 --resume --out "$e6"
  touch "$out/e6/.done"
fi

# data/big, its demonstrations, the held-out part of train
[ -d data/big ] || ros2 run difnav_sim make_dataset --out data/big --extra-train-routes-per-scene 120 \
  --extra-train-scenes-per-category 2 --goals-per-start 3 --val-episodes-per-scene 8 --no-progress
collect() { python -m difnav_policy.cli.in_process collect --dataset data/big "$@"; }
[ -f "$out/bags/expert/collect_summary.json" ] || collect --split train --episodes 1440 --out "$out/bags/expert" &
[ -f "$out/bags/dart1/collect_summary.json" ] || collect --split train --skip 1440 --episodes 1440 \
  --dart-noise-deg 25 --seed 1 --out "$out/bags/dart1" &
wait
[ -f "$out/bags/val_seen_expert/collect_summary.json" ] || collect --split val_seen --out "$out/bags/val_seen_expert"
python scripts/holdout_routes.py data/big data/default --out "$out/holdout_ids.txt" \
  --exclude "$out/bags/expert" "$out/bags/dart1"
python -m difnav_policy.cli.features --config "$bundled" "$out/bags/expert" &
python -m difnav_policy.cli.features --config "$bundled" "$out/bags/dart1" "$out/bags/expert_holdout" &
wait

# E7
OMP_NUM_THREADS=2 ros2 run difnav_policy train --bags "$out/bags/expert" "$out/bags/dart1" \
  --val-bags "$out/bags/expert_holdout" --init "$e6" --resume --freeze-depth-cnn --steps 7000 \
  --batch-size 64 --lr 5e-4 --num-threads 2 --checkpoint-every 250 --val-every 1000 --out "$out/e7.pt"

# The stop threshold on the held-out routes, then the val splits with the chosen one
for t in 0.10 0.15 0.20; do
  [ -f "$out/eval_e7_holdout_t$t/summary.json" ] || eval_run --checkpoint "$out/e7.pt" --split train \
    --episode-ids "$out/holdout_ids.txt" --stop-threshold $t --out "$out/eval_e7_holdout_t$t" &
done
wait
best=$(python - "$out" <<'PY'
import json, sys
sr = {t: json.load(open(f"{sys.argv[1]}/eval_e7_holdout_t{t}/summary.json"))["summary"]["all"]["SR"]
      for t in ("0.10", "0.15", "0.20")}
print(max(sr, key=lambda t: (sr[t], t == "0.15")))  # ties: the default 0.15
PY
)
echo "stop threshold chosen on the held-out routes: $best"
for split in val_seen val_unseen; do
  eval_run --checkpoint "$out/e7.pt" --split $split --stop-threshold "$best" --out "$out/eval_e7_$split" &
done
wait
python -m difnav_policy.cli.validation --checkpoint "$out/e7.pt" --bags "$out/bags/val_seen_expert" | tee "$out/ground_e7.md"
