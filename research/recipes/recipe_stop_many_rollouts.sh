#!/usr/bin/env bash
# The many-rollouts stop experiments as run (2026-12-19), in process: H2 of
# recipe_stop_on_policy_states.sh (the stop with its own
# state encoder, trained on the bundle's never-stop rollouts with the motion fixed) with 3x the
# rollouts (the remaining 960 third-instruction episodes of data/big train), H3 with the
# distance target and H4 with the within_radius target; never-stop traces of the 27 held-out
# training routes (two sampler seeds) replayed by stop_rules. Needs the bags of
# research/recipes/recipe_stop_on_policy_states.sh. About 2 hours on 2 cores; every step skips what
# it finds done. Results: docs/experiments.md and docs/diagnosis.md (H3, H4).
#   research/recipes/recipe_stop_many_rollouts.sh [OUT] [S8]     (defaults runs/s9, runs/s8)
. "$(dirname "$0")/research_lib.sh"
out=${1:-runs/s9}
s8=${2:-runs/s8}
for d in ns_a ns_b expert; do
  [ -d $s8/bags/$d ] || { echo "$s8/bags/$d is missing: run research/recipes/recipe_stop_on_policy_states.sh first" >&2; exit 1; }
done

# Never-stop rollouts of the bundle on the third instruction of the remaining 960 routes
[ -f $out/bags/ns_c/collect_summary.json ] || rollouts --checkpoint $bundle --alpha 0 --never-stop \
  --max-steps 45 --num-samples 8 --skip 3360 --episodes 480 --seed 23 --out $out/bags/ns_c &
[ -f $out/bags/ns_d/collect_summary.json ] || rollouts --checkpoint $bundle --alpha 0 --never-stop \
  --max-steps 45 --num-samples 8 --skip 3840 --episodes 480 --seed 24 --out $out/bags/ns_d &
wait
python scripts/holdout_routes.py data/big data/default --out $out/holdout_ids.txt \
  --exclude $out/bags/ns_c $out/bags/ns_d
cmp $out/holdout_ids.txt $s8/holdout_ids.txt  # the same 81 held-out episodes as recipe_stop_on_policy_states.sh
features $out/bags/ns_c &
features $out/bags/ns_d &
wait

# The stop encoder and distance head trained, everything else fixed (H2's recipe, more data)
# (the held-out third instructions all lie in ns_a's and ns_b's range: ns_c and ns_d hold none)
held_out=()
for d in $s8/bags/ns_a_holdout $s8/bags/ns_b_holdout $out/bags/ns_c_holdout $out/bags/ns_d_holdout; do
  [ -d $d ] && held_out+=($d)
done
fit() {
  local name=$1; shift
  [ -f $out/$name.log.json ] && return  # written when a training ends
  OMP_NUM_THREADS=2 $TRAIN \
    --bags $s8/bags/ns_a $s8/bags/ns_b $s8/bags/expert $out/bags/ns_c $out/bags/ns_d \
    --val-bags "${held_out[@]}" \
    --init $bundle --freeze-depth-cnn --steps 2000 --batch-size 64 --lr 3e-4 --num-threads 2 \
    --checkpoint-every 500 --val-every 500 --resume --out $out/$name.pt \
    --train-only stop_encoder distance_head "$@"
}
fit h3 --set stop_encoder=true
fit h4 --set stop_encoder=true stop_mode=within_radius --fresh distance_head

# Never-stop traces of the held-out routes, then the stop-rule replay (the bundle's: recipe_stop_on_policy_states.sh)
for model in h3 h4; do
  for seed in 0 1; do trace $out/$model.pt $out/tr_${model}_s$seed $seed $out/holdout_ids.txt; done
  python -m research.stops.stop_rules $out/tr_${model}_s0/stop_traces.json \
    $out/tr_${model}_s1/stop_traces.json --out $out/stop_rules_$model | tail -3
done
