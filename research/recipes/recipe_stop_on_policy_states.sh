#!/usr/bin/env bash
# The stop-on-policy-states experiments as run (2026-12-19; H1's seed-1 trace added), in process: the stop (and the action head)
# re-trained on the bundled checkpoint's own rollouts with everything else fixed, then
# never-stop traces of the 27 held-out training routes (two sampler seeds) replayed by
# stop_rules. Rows: H1 (distance head alone), H2 (its own stop encoder), A1 / A2 (a new
# diffusion / regression head on the fixed state encoder). About 2 hours on 2 cores; every
# step skips what it finds done. Results: docs/experiments.md and docs/diagnosis.md (H1, H2, A1, A2).
#   research/recipes/recipe_stop_on_policy_states.sh [OUT]     (default runs/s8)
. "$(dirname "$0")/research_lib.sh"
out=${1:-runs/s8}

# Datasets (the default one with its 8 val routes per scene, and data/big), held-out ids
[ -d data/default ] || ros2 run difnav_sim make_dataset --out data/default --val-episodes-per-scene 8 --no-progress
[ -d data/big ] || ros2 run difnav_sim make_dataset --out data/big --extra-train-routes-per-scene 120 \
  --extra-train-scenes-per-category 2 --goals-per-start 3 --val-episodes-per-scene 8 --no-progress
# Never-stop rollouts of the bundle (third instruction of 480 routes) and 240 expert demonstrations
[ -f $out/bags/ns_a/collect_summary.json ] || rollouts --checkpoint $bundle --alpha 0 --never-stop \
  --max-steps 45 --num-samples 8 --skip 2880 --episodes 240 --seed 21 --out $out/bags/ns_a &
[ -f $out/bags/ns_b/collect_summary.json ] || rollouts --checkpoint $bundle --alpha 0 --never-stop \
  --max-steps 45 --num-samples 8 --skip 3120 --episodes 240 --seed 22 --out $out/bags/ns_b &
wait
[ -f $out/bags/expert/collect_summary.json ] || rollouts --episodes 240 --out $out/bags/expert
python scripts/holdout_routes.py data/big data/default --out $out/holdout_ids.txt \
  --exclude $out/bags/ns_a $out/bags/ns_b $out/bags/expert
features $out/bags/ns_a $out/bags/expert &
features $out/bags/ns_b &
wait

# The trainings: everything but the named modules fixed (the motion stays the bundle's)
fit() {
  local name=$1 steps=$2 lr=$3; shift 3
  [ -f $out/$name.log.json ] && return  # written when a training ends
  OMP_NUM_THREADS=2 $TRAIN --bags $out/bags/ns_a $out/bags/ns_b $out/bags/expert \
    --init $bundle --freeze-depth-cnn --steps $steps --batch-size 64 --lr $lr --num-threads 2 \
    --checkpoint-every 500 --resume --out $out/$name.pt "$@"
}
fit h1 2000 1e-3 --train-only distance_head
fit h2 2000 3e-4 --set stop_encoder=true --train-only stop_encoder distance_head --val-every 500 \
  --val-bags $out/bags/ns_a_holdout $out/bags/ns_b_holdout
fit a1_diffusion 3000 5e-4 --train-only action_head --fresh action_head
fit a2_regression 3000 5e-4 --train-only action_head --set action_head=regression

# Never-stop traces of the held-out routes (two halves side by side), then the stop-rule replay
for model in bundled h1 h2 a1_diffusion a2_regression; do
  ckpt=$out/$model.pt; [ $model = bundled ] && ckpt=$bundle
  for seed in 0 1; do trace $ckpt $out/tr_${model}_s$seed $seed $out/holdout_ids.txt; done
  python -m research.stops.stop_rules $out/tr_${model}_s0/stop_traces.json \
    $out/tr_${model}_s1/stop_traces.json --out $out/stop_rules_$model | tail -3
done
