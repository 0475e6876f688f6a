#!/usr/bin/env bash
# The more-routes experiments (E4, 2026-12-15, docs/experiments.md): the data lever "more routes per
# scene" with unique or shared start poses, then longer training with and without drawing the
# hard decisions (first decisions, turns) more often. Each step skips work it finds done;
# trainings resume. About 3 CPU hours on 2 cores. Usage: research/recipes/recipe_more_routes.sh [OUT]
#   E4a: BC on the default train demonstrations (clean + DART) + one clean demonstration per
#        added unique-start route (data/extended);
#   E4b: the same with the shared-start routes (data/shared, 3 goals per start);
#   C1:  E4b fine-tuned 1500 more steps with the shared routes' DART demonstrations added;
#   C2:  C1 with --hard-decision-weight 4.
set -euo pipefail
cd "$(dirname "$0")/../.."
. ./env.sh
export OMP_NUM_THREADS=1
out=${1:-runs/q}
config=ros2_ws/src/difnav_policy/config/bundled.json
collect() { python -m difnav_policy.cli.in_process collect "$@"; }
cache() { python -m difnav_policy.cli.features --config "$config" --no-progress "$@"; }
done_in() { [ -f "$1/collect_summary.json" ]; }
train() { python -m difnav_policy.cli.train --val-bags "$out/bags/val_seen_expert" --batch-size 64 \
  --num-threads 2 --checkpoint-every 500 --val-every 500 --resume "$@"; }
evaluate() {  # whole val_seen in process, and the grounding table
  [ -f "$out/eval_$1/summary.json" ] || python -m difnav_policy.cli.in_process eval \
    --checkpoint "$out/$1.pt" --dataset data/default --split val_seen --out "$out/eval_$1"
  python -m difnav_policy.cli.validation --checkpoint "$out/$1.pt" --bags "$out/bags/val_seen_expert" \
    > "$out/$1.grounding.md"
}
[ -f data/default/dataset.json ] || python -m difnav_sim.tasks.dataset --out data/default --no-progress \
  --val-episodes-per-scene 8
[ -f data/extended/dataset.json ] || python -m difnav_sim.tasks.dataset --out data/extended --no-progress \
  --val-episodes-per-scene 8 --extra-train-routes-per-scene 80 --extra-train-scenes-per-category 2
[ -f data/shared/dataset.json ] || python -m difnav_sim.tasks.dataset --out data/shared --no-progress \
  --val-episodes-per-scene 8 --extra-train-routes-per-scene 81 --extra-train-scenes-per-category 2 --goals-per-start 3
done_in "$out/bags/expert" || collect --split train --out "$out/bags/expert"
done_in "$out/bags/dart1" || collect --split train --dart-noise-deg 25 --seed 1 --out "$out/bags/dart1"
done_in "$out/bags/val_seen_expert" || collect --split val_seen --out "$out/bags/val_seen_expert"
# route-balanced order puts the 120 default train routes first: --skip 120 leaves the added ones
done_in "$out/bags/ext_expert" || collect --dataset data/extended --split train --skip 120 --episodes 960 \
  --out "$out/bags/ext_expert"
done_in "$out/bags/shared_expert" || collect --dataset data/shared --split train --skip 120 --episodes 969 \
  --out "$out/bags/shared_expert"
done_in "$out/bags/shared_dart" || collect --dataset data/shared --split train --skip 120 --episodes 969 \
  --dart-noise-deg 25 --seed 2 --out "$out/bags/shared_dart"
cache "$out"/bags/{expert,dart1,val_seen_expert,ext_expert,shared_expert,shared_dart}
base=("$out/bags/expert" "$out/bags/dart1")
train --bags "${base[@]}" "$out/bags/ext_expert" --config "$config" --steps 2000 --lr 5e-4 --out "$out/e4a_unique.pt"
train --bags "${base[@]}" "$out/bags/shared_expert" --config "$config" --steps 2000 --lr 5e-4 --out "$out/e4b_shared.pt"
more=("${base[@]}" "$out/bags/shared_expert" "$out/bags/shared_dart")
train --bags "${more[@]}" --init "$out/e4b_shared.pt" --steps 1500 --lr 3e-4 --out "$out/c1_more.pt"
train --bags "${more[@]}" --init "$out/e4b_shared.pt" --steps 1500 --lr 3e-4 --hard-decision-weight 4 \
  --out "$out/c2_hard.pt"
for model in e4a_unique e4b_shared c1_more c2_hard; do evaluate "$model"; done
python -m difnav_policy.cli.report E4a=$out/eval_e4a_unique E4b=$out/eval_e4b_shared \
  C1=$out/eval_c1_more C2=$out/eval_c2_hard --out "$out/levers.md"
