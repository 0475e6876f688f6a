# Shared by the bundled checkpoint's DAgger recipe (scripts/recipe_dagger_own_rollouts.sh) and the research
# recipes (research/recipes/research_lib.sh sources it); source it, do not run it.
# Sets the environment and $bundle (E7, see below) and defines: rollouts (in-process collection on data/big train),
# never_stop (DAgger rollouts of a checkpoint), own_rollouts (two of them side by side, held out), features (the
# feature cache of bag directories) and trace (a never-stop traced evaluation of held-out episodes, two halves side
# by side, merged into DIR/stop_traces.json). $IN_PROCESS is the in-process command line they run (default the
# product's; research_lib.sh sets the research one, which also loads research checkpoints).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
. ./env.sh >/dev/null
export OMP_NUM_THREADS=1
IN_PROCESS=${IN_PROCESS:-"python -m difnav_policy.cli.in_process"}
# E7 with 32 samples per decision, the checkpoint bundled from 2026-12-16 (commit 6b82210) until R1
# replaced it on 2026-12-20: these recipes call it "the bundle". Taken from git history, so that
# they still start from it after the bundled checkpoint changed.
bundle=runs/e7/difnav_default.pt  # this file name names its stop_signals output
if [ ! -s $bundle ]; then
  mkdir -p runs/e7
  git show 6b82210:ros2_ws/src/difnav_policy/checkpoints/difnav_default.pt > $bundle.part || {
    echo "E7 (commit 6b82210) is not in this clone's history: clone without --depth" >&2; exit 1; }
  mv $bundle.part $bundle
fi
rollouts() { $IN_PROCESS collect --dataset data/big --split train "$@"; }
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
    $IN_PROCESS eval --dataset data/big --split train --checkpoint $ckpt \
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
