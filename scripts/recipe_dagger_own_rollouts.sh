#!/usr/bin/env bash
# Session 11's experiment (2026-12-20), in process: one DAgger round with enough rollouts to
# matter. The bundle (E7, the BC model: expert + DART demonstrations of data/big) is trained
# further on the aggregate of its own demonstrations and 1,413 of its own never-stop rollouts
# (sessions 8 and 9: the policy alone, every state labelled by the expert). The stop is held
# fixed: the distance head reads a frozen copy of the bundle's state encoder (stop_encoder),
# because every stop re-fitted on the rollouts stopped worse (sessions 8-10); the motion
# (state encoder, diffusion head, goal head) trains. Then never-stop traces of the 27
# held-out training routes and of val_seen (two sampler seeds), replayed by stop_rules.
# Needs sessions 8 and 9's bags (scripts/recipe_stop_on_policy_states.sh, then
# scripts/recipe_stop_many_rollouts.sh). About 1.5 hours on 2 cores; every step skips what it
# finds done and the training resumes. Results: docs/experiments.md, session 11.
#   scripts/recipe_dagger_own_rollouts.sh [OUT] [S8] [S9]     (defaults runs/s11, runs/s8, runs/s9)
. "$(dirname "$0")/recipe_lib.sh"
out=${1:-runs/s11}
s8=${2:-runs/s8}
s9=${3:-runs/s9}
for d in $s8/bags/ns_a $s8/bags/ns_b $s8/bags/expert $s9/bags/ns_c $s9/bags/ns_d; do
  [ -d $d ] || { echo "$d is missing: run the session 8 and 9 recipes first" >&2; exit 1; }
done
mkdir -p $out

# The BC demonstrations again (session 6's; the first 240 first-instruction ones are session 8's)
[ -f $out/bags/expert/collect_summary.json ] || rollouts --skip 240 --episodes 1200 --out $out/bags/expert &
[ -f $out/bags/dart1/collect_summary.json ] || rollouts --skip 1440 --episodes 1440 --dart-noise-deg 25 \
  --seed 1 --out $out/bags/dart1 &
wait
python scripts/holdout_routes.py data/big data/default --out $out/holdout_ids.txt \
  --exclude $out/bags/expert $out/bags/dart1
cmp $out/holdout_ids.txt $s8/holdout_ids.txt  # the same 81 held-out episodes as sessions 8-10
features $out/bags/expert &
features $out/bags/dart1 &
wait

# R1: the aggregate, the motion trained, the stop fixed
demos="$s8/bags/expert $out/bags/expert $out/bags/dart1"
own_rollouts="$s8/bags/ns_a $s8/bags/ns_b $s9/bags/ns_c $s9/bags/ns_d"
round1() {
  local name=$1; shift
  [ -f $out/$name.log.json ] && return  # written when a training ends
  OMP_NUM_THREADS=2 ros2 run difnav_policy train --bags "$@" \
    --val-bags $s8/bags/expert_holdout $out/bags/expert_holdout \
    --init $bundle --set stop_encoder=true --train-only state_encoder action_head goal_head \
    --freeze-depth-cnn --steps 3000 --batch-size 64 --lr 2e-4 --num-threads 2 \
    --checkpoint-every 250 --val-every 1000 --resume --out $out/$name.pt
}
round1 r1 $demos $own_rollouts

# Never-stop traces: the held-out routes, then val_seen (measured, never tuned on)
for seed in 0 1; do trace $out/r1.pt $out/tr_r1_s$seed $seed $s8/holdout_ids.txt; done
python -m difnav_policy.evaluation.stop_rules $out/tr_r1_s0/stop_traces.json $out/tr_r1_s1/stop_traces.json \
  --out $out/stop_rules_r1 | tail -4
