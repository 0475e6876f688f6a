#!/usr/bin/env bash
# The second DAgger round (R2, 2026-12-20), in process. R1 (the bundled checkpoint since
# 2026-12-20, scripts/recipe_dagger_own_rollouts.sh) rolls out alone on 960
# training routes (the second instruction of each, its stop ignored, every state labelled by the
# expert); R2 is R1 trained further on the whole aggregate: E7's demonstrations, E7's 1,413
# never-stop rollouts and R1's 960. The recipe is round 1's: the stop stays E7's (R1's frozen
# stop_encoder and distance head), the motion trains for 3000 steps. The feature tables are held
# in float16 so that the larger aggregate fits in 24 GB. Then never-stop traces of R2 (two seeds)
# on the 27 held-out training routes, val_seen and val_unseen, compared route by route with R1's
# and E7's traces from round 1.
# Needs round 1's outputs (runs/s11 by default; scripts/recipe_dagger_own_rollouts.sh makes
# them). About 2 hours on 2 cores; every step skips what it finds done and the training resumes.
#   research/recipes/recipe_dagger_round2.sh [OUT] [ROUND1] [S8] [S9]  (defaults runs/s12, runs/s11, runs/s8, runs/s9)
. "$(dirname "$0")/research_lib.sh"
out=${1:-runs/s12}
r1dir=${2:-runs/s11}
s8=${3:-runs/s8}
s9=${4:-runs/s9}
r1=$r1dir/r1.pt
[ -s $r1 ] || { echo "$r1 is missing: run scripts/recipe_dagger_own_rollouts.sh first" >&2; exit 1; }
mkdir -p $out

# The held-out routes leave the new directories too (the same 27 routes: the script is seeded)
own_rollouts $r1 $out/bags/r1_a 1440 $out/bags/r1_b 1920 480 $out/holdout_ids.txt $r1dir/holdout_ids.txt

demos="$s8/bags/expert $r1dir/bags/expert $r1dir/bags/dart1"
e7_rollouts="$s8/bags/ns_a $s8/bags/ns_b $s9/bags/ns_c $s9/bags/ns_d"
r1_rollouts="$out/bags/r1_a $out/bags/r1_b"
[ -f $out/r2.log.json ] || OMP_NUM_THREADS=2 $TRAIN --bags $demos $e7_rollouts $r1_rollouts \
  --val-bags $s8/bags/expert_holdout $r1dir/bags/expert_holdout \
  --init $r1 --train-only state_encoder action_head goal_head \
  --freeze-depth-cnn --feature-dtype float16 --steps 3000 --batch-size 64 --lr 2e-4 --num-threads 2 \
  --checkpoint-every 250 --val-every 1000 --resume --out $out/r2.pt

for part in holdout val_seen val_unseen; do
  traced $out/r2.pt $out $part r2 $r1dir/${part}_ids.txt
  for base in r1 e7; do
    python -m research.stops.compare --a $r1dir/${part}_${base}_s0/stop_traces.json \
      $r1dir/${part}_${base}_s1/stop_traces.json --b $out/${part}_r2_s0/stop_traces.json \
      $out/${part}_r2_s1/stop_traces.json --names ${base^^} R2 --out $out/compare_${part}_${base}
  done
done

# The per-round table and plot of each part: E7 (BC), R1, R2
for part in holdout val_seen val_unseen; do
  rounds=()
  for model in e7 r1; do
    rounds+=(--round ${model^^} $r1dir/${part}_${model}_s0/stop_traces.json $r1dir/${part}_${model}_s1/stop_traces.json)
  done
  rounds+=(--round R2 $out/${part}_r2_s0/stop_traces.json $out/${part}_r2_s1/stop_traces.json)
  python -m research.stops.rounds "${rounds[@]}" --title "DAgger rounds, $part" --out $out/rounds_$part
done
