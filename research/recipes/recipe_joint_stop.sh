#!/usr/bin/env bash
# The joint-stop experiments (2026-12-20), in process: the stop trained jointly with the motion, the
# paper's way, and the privileged point-goal control at the same recipe.
# - J1 = R1 (the bundled checkpoint) without its frozen stop encoder: the distance head reads S_t,
#   the state the waypoints read, and the distance head, the state encoder, the diffusion head and
#   the goal head all train on the whole DAgger aggregate of rounds 1 and 2 (every state labelled
#   with the expert's geodesic distance and waypoint). Round 1's recipe otherwise.
# - PG1 = J1's recipe plus privileged_goal: the goal vector in the agent frame added to the current
#   trajectory token (a diagnosis control, not DifNav), 1500 steps instead of 3000 (a given goal is
#   learnt fast; the time available). Its ceiling says whether the motion stack (control, labels,
#   the waypoint head) reaches about 95 % when it knows where the goal is; its SR whether the stop
#   does.
# - G1 = R1's own recipe (E7's frozen stop kept) with the auxiliary goal target weighted 4x
#   (goal_auxiliary_weight 2.0 instead of 0.5), 1000 steps: does more pressure to locate the goal
#   on S_t, the gap PG1 points at, move the motion?
# Each is traced (never-stop, two sampler seeds) on the 27 held-out training routes and compared
# route by route with R1; PG1 then also on val_seen and val_unseen (does the control carry to
# scenes never seen?). J1, not chosen on the held-out routes, was not measured on them.
# Needs rounds 1 and 2 (runs/s11, runs/s12: scripts/recipe_dagger_own_rollouts.sh, then
# research/recipes/recipe_dagger_round2.sh). About 2.5 hours on 2 cores; every step skips what is done and
# the trainings resume.
#   research/recipes/recipe_joint_stop.sh [OUT] [ROUND1] [ROUND2] [S8] [S9]
#   (defaults runs/s13, runs/s11, runs/s12, runs/s8, runs/s9)
. "$(dirname "$0")/research_lib.sh"
out=${1:-runs/s13}
r1dir=${2:-runs/s11}
r2dir=${3:-runs/s12}
s8=${4:-runs/s8}
s9=${5:-runs/s9}
r1=$r1dir/r1.pt
for need in $r1 $r2dir/bags/r1_a/collect_summary.json $r2dir/bags/r1_b/collect_summary.json; do
  [ -s $need ] || { echo "$need is missing: run the DAgger recipes of rounds 1 and 2 first" >&2; exit 1; }
done
mkdir -p $out

demos="$s8/bags/expert $r1dir/bags/expert $r1dir/bags/dart1"
rollouts="$s8/bags/ns_a $s8/bags/ns_b $s9/bags/ns_c $s9/bags/ns_d $r2dir/bags/r1_a $r2dir/bags/r1_b"
# joint NAME STEPS VAL_EVERY [FIELD=VALUE...]: R1 without its stop encoder, everything but the depth
# CNN trained on the aggregate; the extra fields go to --set
joint() {
  local name=$1 steps=$2 val_every=$3
  shift 3
  [ -f $out/$name.log.json ] || OMP_NUM_THREADS=2 $TRAIN --bags $demos $rollouts \
    --val-bags $s8/bags/expert_holdout $r1dir/bags/expert_holdout \
    --init $r1 --set stop_encoder=false "$@" \
    --train-only state_encoder action_head goal_head distance_head \
    --freeze-depth-cnn --feature-dtype float16 --steps $steps --batch-size 64 --lr 2e-4 --num-threads 2 \
    --checkpoint-every 250 --val-every $val_every --resume --out $out/$name.pt
}
# measured NAME PART: NAME's traces and stop rules on PART, compared with R1 (and with every round)
measured() {
  local name=$1 part=$2
  traced $out/$name.pt $out $part $name $r1dir/${part}_ids.txt
  python -m research.stops.compare --a $r1dir/${part}_r1_s0/stop_traces.json \
    $r1dir/${part}_r1_s1/stop_traces.json --b $out/${part}_${name}_s0/stop_traces.json \
    $out/${part}_${name}_s1/stop_traces.json --names R1 ${name^^} --out $out/compare_${part}_$name
  python -m research.stops.rounds \
    --round E7 $r1dir/${part}_e7_s0/stop_traces.json $r1dir/${part}_e7_s1/stop_traces.json \
    --round R1 $r1dir/${part}_r1_s0/stop_traces.json $r1dir/${part}_r1_s1/stop_traces.json \
    --round R2 $r2dir/${part}_r2_s0/stop_traces.json $r2dir/${part}_r2_s1/stop_traces.json \
    --round ${name^^} $out/${part}_${name}_s0/stop_traces.json $out/${part}_${name}_s1/stop_traces.json \
    --title "DAgger rounds and $name, $part" --out $out/rounds_${part}_$name
}

joint j1 3000 1000
measured j1 holdout
joint pg1 1500 500 privileged_goal=true
measured pg1 holdout
measured pg1 val_seen
measured pg1 val_unseen
[ -f $out/g1.log.json ] || OMP_NUM_THREADS=2 $TRAIN --bags $demos $rollouts \
  --val-bags $s8/bags/expert_holdout $r1dir/bags/expert_holdout \
  --init $r1 --set goal_auxiliary_weight=2.0 --train-only state_encoder action_head goal_head \
  --freeze-depth-cnn --feature-dtype float16 --steps 1000 --batch-size 64 --lr 2e-4 --num-threads 2 \
  --checkpoint-every 250 --val-every 500 --resume --out $out/g1.pt
measured g1 holdout
