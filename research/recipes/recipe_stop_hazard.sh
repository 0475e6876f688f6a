#!/usr/bin/env bash
# The stop-hazard experiments as run (2026-12-20), in process:
# - the stop signals of the bundle, H3 and H4 on every recorded never-stop rollout
#   (research.stops.stop_signals), and on the held-out ones with and without swapped instructions;
# - the first-passage hazard stop fitted on the training rollouts and replayed on the
#   held-out traces (research.stops.stop_hazard), cross-fitted too;
# - the bundle's motion with 64 waypoint samples per decision;
# - H5: H4's recipe with dropout 0.3 in the stop encoder;
# - the hazard chosen on the held-out routes, measured once on val_seen.
# Needs the bags, checkpoints and traces of research/recipes/recipe_stop_on_policy_states.sh and
# research/recipes/recipe_stop_many_rollouts.sh. About 1.5 hours on 2 cores; every step skips what
# it finds done. Results: docs/experiments.md and docs/diagnosis.md (H5, the hazard stop).
#   research/recipes/recipe_stop_hazard.sh [OUT] [S8] [S9]     (defaults runs/s10, runs/s8, runs/s9)
. "$(dirname "$0")/research_lib.sh"
out=${1:-runs/s10}
s8=${2:-runs/s8}
s9=${3:-runs/s9}
for f in $s9/h3.pt $s9/h4.pt $s8/tr_bundled_s1/stop_traces.json $s9/tr_h4_s1/stop_traces.json $s9/bags/ns_d; do
  [ -e $f ] || { echo "$f is missing: run recipe_stop_on_policy_states.sh and recipe_stop_many_rollouts.sh first" >&2; exit 1; }
done
mkdir -p $out
signals() { OMP_NUM_THREADS=2 python -m research.stops.stop_signals --no-progress "$@"; }
checkpoints="$bundle $s9/h3.pt $s9/h4.pt"
held_out_bags="$s8/bags/ns_a_holdout $s8/bags/ns_b_holdout"

# D1: the signals on the training rollouts, and on the held-out ones with swapped instructions
[ -f $out/signals_train/h4.json ] || signals --bags $s8/bags/ns_a $s8/bags/ns_b $s9/bags/ns_c \
  $s9/bags/ns_d --checkpoints $checkpoints --out $out/signals_train
[ -f $out/signals_holdout/h4.json ] || signals --bags $held_out_bags --checkpoints $checkpoints \
  --out $out/signals_holdout
[ -f $out/signals_holdout_swap/h4.json ] || signals --bags $held_out_bags --checkpoints $checkpoints \
  --out $out/signals_holdout_swap --swap-instructions
python - $out <<'PY'
import sys
from pathlib import Path
from research.stops.stop_rules import StopRule, evaluate_rule, load_traces, separation
for name in ("difnav_default", "h3", "h4"):
    for part in ("signals_train", "signals_holdout", "signals_holdout_swap"):
        episodes = load_traces(Path(sys.argv[1]) / part / f"{name}.json")
        print(f"{name:15s} {part:21s} AUROC {separation(episodes):.2f}  own rule SR "
              f"{evaluate_rule(episodes, StopRule('own', 0.5))['SR']:.1f} ({len(episodes)} episodes)")
PY

# S6: the hazard stop, on the bundle's signals alone and with H3's or H4's
train_of() { echo "$out/signals_train/difnav_default.json${1:+,$out/signals_train/$1.json}"; }
eval_of() {
  local seed
  for seed in 0 1; do
    echo -n "$s8/tr_bundled_s$seed/stop_traces.json${1:+,$s9/tr_$1_s$seed/stop_traces.json} "
  done
}
for source in "" h3 h4; do
  for hidden in 32 0; do
    dir=$out/hz_bundle${source:+_$source}_h$hidden
    [ -f $dir/hazard.md ] || python -m research.stops.stop_hazard --train "$(train_of $source)" \
      --eval $(eval_of $source) --hidden $hidden --cross-fit 3 --out $dir > /dev/null 2>&1
    echo "== $dir"; sed -n '/pooled/,$p' $dir/hazard.md | grep -v swept
  done
done

# M1: 64 waypoint samples per decision
for seed in 0 1; do
  trace $bundle $out/tr_bundled64_s$seed $seed $s8/holdout_ids.txt --num-samples 64
done
python -m research.stops.stop_rules $out/tr_bundled64_s0/stop_traces.json \
  $out/tr_bundled64_s1/stop_traces.json --out $out/stop_rules_bundled64 | tail -4

# H5: H4 with dropout 0.3 in the stop encoder
[ -f $out/h5.log.json ] || OMP_NUM_THREADS=2 $TRAIN \
  --bags $s8/bags/ns_a $s8/bags/ns_b $s8/bags/expert $s9/bags/ns_c $s9/bags/ns_d \
  --val-bags $held_out_bags \
  --init $bundle --freeze-depth-cnn --steps 2000 --batch-size 64 --lr 3e-4 --num-threads 2 \
  --checkpoint-every 500 --val-every 500 --resume --out $out/h5.pt \
  --train-only stop_encoder distance_head \
  --set stop_encoder=true stop_mode=within_radius dropout=0.3 --fresh distance_head
[ -f $out/signals_holdout/h5.json ] || signals --bags $held_out_bags --checkpoints $out/h5.pt \
  --out $out/signals_holdout
for seed in 0 1; do trace $out/h5.pt $out/tr_h5_s$seed $seed $s8/holdout_ids.txt; done
python -m research.stops.stop_rules $out/tr_h5_s0/stop_traces.json $out/tr_h5_s1/stop_traces.json \
  --out $out/stop_rules_h5 | tail -4

# S7: the hazard chosen on the held-out routes (bundle + H4, hidden 32) measured once on val_seen
python - $out/val_seen_ids.txt <<'PY'
import gzip, json, sys
episodes = json.load(gzip.open("data/big/episodes/val_seen/val_seen.json.gz"))["episodes"]
open(sys.argv[1], "w").write("".join(f"{e['episode_id']}\n" for e in episodes))
PY
for seed in 0 1; do
  trace $bundle $out/val_bundled_s$seed $seed $out/val_seen_ids.txt --split val_seen
  trace $s9/h4.pt $out/val_h4_s$seed $seed $out/val_seen_ids.txt --split val_seen
done
python -m research.stops.stop_rules $out/val_bundled_s0/stop_traces.json \
  $out/val_bundled_s1/stop_traces.json --out $out/stop_rules_val_bundled | tail -4
[ -f $out/hz_bundle_h4_h32_val_seen/hazard.md ] || python -m research.stops.stop_hazard \
  --train "$(train_of h4)" --eval $out/val_bundled_s0/stop_traces.json,$out/val_h4_s0/stop_traces.json \
  $out/val_bundled_s1/stop_traces.json,$out/val_h4_s1/stop_traces.json --out $out/hz_bundle_h4_h32_val_seen \
  > /dev/null 2>&1
sed -n '/pooled/,$p' $out/hz_bundle_h4_h32_val_seen/hazard.md | grep -v swept
