# Shared by the stop and DAgger recipes (scripts/recipe_stop_*.sh, recipe_dagger_*.sh); source it, do not run it.
# Sets the environment and $bundle (E7, see below) and defines: rollouts (in-process collection on data/big train),
# never_stop (DAgger rollouts of a checkpoint), own_rollouts (two of them side by side, held out), features (the feature cache of bag directories), trace (a never-stop traced evaluation of
# held-out episodes, two halves side by side, merged into DIR/stop_traces.json), traced (a checkpoint's traces with sampler
# seeds 0 and 1 on one part, and their stop-rule replay), goal_data (session 14's demonstrations and R1's rollouts)
# and fit_goal_head (a new goal head on R1's fixed encoder).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
. ./env.sh >/dev/null
export OMP_NUM_THREADS=1
# E7 with 32 samples per decision, the checkpoint bundled in sessions 7-10 and the start of
# sessions 8-11: these recipes call it "the bundle". Taken from git history, so that they
# still start from it after the bundled checkpoint changed (session 11).
bundle=runs/e7/difnav_default.pt  # this file name names its stop_signals output
if [ ! -s $bundle ]; then
  mkdir -p runs/e7
  git show 6b82210:ros2_ws/src/difnav_policy/checkpoints/difnav_default.pt > $bundle.part || {
    echo "E7 (commit 6b82210) is not in this clone's history: clone without --depth" >&2; exit 1; }
  mv $bundle.part $bundle
fi
rollouts() { python -m difnav_policy.cli.in_process collect --dataset data/big --split train "$@"; }
# never_stop CKPT DIR SKIP EPISODES SEED: the policy alone on training routes, its stop ignored,
# every state labelled by the expert (DAgger's rollouts); skipped when DIR is complete, resumed
# when it was interrupted
never_stop() {
  local ckpt=$1 dir=$2 skip=$3 episodes=$4 seed=$5
  [ -f $dir/collect_summary.json ] || rollouts --checkpoint $ckpt --alpha 0 --never-stop --max-steps 45 \
    --num-samples 8 --skip $skip --episodes $episodes --seed $seed --resume --out $dir
}
features() { python -m difnav_policy.cli.features --config ros2_ws/src/difnav_policy/config/bundled.json "$@"; }
# own_rollouts CKPT DIR_A SKIP_A DIR_B SKIP_B EPISODES IDS_OUT IDS: never_stop CKPT into two
# directories side by side (seeds 31 and 32), the held-out routes moved out of both (the script is
# seeded: IDS_OUT must equal IDS, the ids of the round before), and their feature caches
own_rollouts() {
  local ckpt=$1 a=$2 skip_a=$3 b=$4 skip_b=$5 episodes=$6 ids_out=$7 ids=$8
  never_stop $ckpt $a $skip_a $episodes 31 &
  never_stop $ckpt $b $skip_b $episodes 32 &
  wait
  python scripts/holdout_routes.py data/big data/default --out $ids_out --exclude $a $b
  cmp $ids_out $ids
  features $a &
  features $b &
  wait
}

# trace CKPT DIR SEED IDS [EVAL ARGS...]: skipped when DIR/stop_traces.json exists
trace() {
  local ckpt=$1 dir=$2 seed=$3 ids=$4
  shift 4
  [ -f $dir/stop_traces.json ] && return
  mkdir -p $dir
  local n h; n=$(wc -l < $ids); h=$(( (n + 1) / 2 ))
  head -n $h $ids > $dir/ids_a.txt
  tail -n +$((h + 1)) $ids > $dir/ids_b.txt
  for half in a b; do
    python -m difnav_policy.cli.in_process eval --dataset data/big --split train --checkpoint $ckpt \
      --episode-ids $dir/ids_$half.txt --never-stop --trace --seed $seed --plots 0 --out $dir/$half "$@" \
      > $dir/$half.log 2>&1 &
  done
  wait
  python - $dir <<'PY'
import json, sys
a, b = (json.load(open(f"{sys.argv[1]}/{half}/stop_traces.json")) for half in "ab")
a["episodes"] += b["episodes"]
json.dump(a, open(f"{sys.argv[1]}/stop_traces.json", "w"))
PY
}

# traced CKPT OUT PART NAME IDS: never-stop traces of CKPT on PART (holdout: the held-out training
# routes; val_seen, val_unseen) with sampler seeds 0 and 1 in OUT/PART_NAME_s0, _s1, and every stop
# rule replayed on both in OUT/stop_rules_PART_NAME
traced() {
  local ckpt=$1 out=$2 part=$3 name=$4 ids=$5 split=$3
  [ $part = holdout ] && split=train
  for seed in 0 1; do
    trace $ckpt $out/${part}_${name}_s$seed $seed $ids --split $split
  done
  python -m difnav_policy.evaluation.stop_rules $out/${part}_${name}_s0/stop_traces.json \
    $out/${part}_${name}_s1/stop_traces.json --out $out/stop_rules_${part}_${name} | tail -4
}

# goal_data OUT R1: session 14's data for the goal heads, built for a fresh machine. The datasets
# (data/default, data/big), 1440 clean and 1440 DART demonstrations of data/big in OUT/bags, the
# held-out routes' bags moved out (OUT/holdout_ids.txt, the same 27 routes as sessions 6-13), the
# val_seen demonstrations, and 80 never-stop rollouts of R1 on the third instruction of training
# routes (DAgger's rollouts, every state labelled by the expert: the heads are judged on the
# policy's states, so they also see some in training; 480 were planned, R1 takes 12 s per rollout
# here), with their feature caches. Every step skips what it finds done.
goal_data() {
  local out=$1 r1=$2
  mkdir -p $out
  [ -d data/default ] || ros2 run difnav_sim make_dataset --out data/default --val-episodes-per-scene 8 --no-progress
  [ -d data/big ] || ros2 run difnav_sim make_dataset --out data/big --extra-train-routes-per-scene 120 \
    --extra-train-scenes-per-category 2 --goals-per-start 3 --val-episodes-per-scene 8 --no-progress
  [ -f $out/bags/expert/collect_summary.json ] || rollouts --episodes 1440 --out $out/bags/expert &
  [ -f $out/bags/dart1/collect_summary.json ] || rollouts --skip 1440 --episodes 1440 --dart-noise-deg 25 \
    --seed 1 --out $out/bags/dart1 &
  wait
  [ -f $out/holdout_ids.txt ] || python scripts/holdout_routes.py data/big data/default --out $out/holdout_ids.txt \
    --exclude $out/bags/expert $out/bags/dart1
  [ -f $out/bags/val_seen_expert/collect_summary.json ] || python -m difnav_policy.cli.in_process collect \
    --dataset data/big --split val_seen --out $out/bags/val_seen_expert
  features $out/bags/expert $out/bags/val_seen_expert &
  features $out/bags/dart1 $out/bags/expert_holdout $out/bags/dart1_holdout &
  wait
  own_rollouts $r1 $out/bags/r1_ns_a 2880 $out/bags/r1_ns_b 3120 40 $out/holdout_ids_again.txt $out/holdout_ids.txt
}

# fit_goal_head DATA OUT R1 NAME FIELD=VALUE...: a new goal head (the config changes given) trained
# alone on R1's fixed encoder, everything else of R1 kept to the last weight, so its motion and its
# stop are R1's: 3000 x 64 on goal_data's bags in DATA, held out on its held-out demonstrations,
# written to OUT/NAME.pt. data/big's scenes give the landmark head its targets.
fit_goal_head() {
  local data=$1 out=$2 r1=$3 name=$4
  shift 4
  [ -f $out/$name.log.json ] || OMP_NUM_THREADS=2 ros2 run difnav_policy train \
    --bags $data/bags/expert $data/bags/dart1 $data/bags/r1_ns_a $data/bags/r1_ns_b \
    --val-bags $data/bags/expert_holdout --init $r1 --set "$@" --fresh goal_head --train-only goal_head \
    --freeze-depth-cnn --feature-dtype float16 --steps 3000 --batch-size 64 --lr 5e-4 --num-threads 2 \
    --checkpoint-every 250 --val-every 500 --scene-dirs data/big --resume --out $out/$name.pt
}
