# Shared by the research recipes (research/recipes/recipe_*.sh); source it, do not run it. It
# sources scripts/recipe_lib.sh (the environment, $bundle, rollouts, never_stop, features,
# own_rollouts, trace) with the research command lines, which load every checkpoint, research
# levers and diagnosis controls included: $IN_PROCESS (research.extension.in_process), $TRAIN
# (research.extension.train, `ros2 run difnav_policy train`'s flags plus --scene-dirs) and
# $VALIDATION (research.extension.validation). It adds traced (a checkpoint's traces with sampler
# seeds 0 and 1 on one part, and their stop-rule replay), goal_data (the goal heads' demonstrations
# and R1's rollouts) and fit_goal_head (a new goal head on R1's fixed encoder).
IN_PROCESS="python -m research.extension.in_process"
TRAIN="python -m research.extension.train"
VALIDATION="python -m research.extension.validation"
. "$(dirname "${BASH_SOURCE[0]}")/../../scripts/recipe_lib.sh"

# traced CKPT OUT PART NAME IDS: never-stop traces of CKPT on PART (holdout: the held-out training
# routes; val_seen, val_unseen) with sampler seeds 0 and 1 in OUT/PART_NAME_s0, _s1, and every stop
# rule replayed on both in OUT/stop_rules_PART_NAME
traced() {
  local ckpt=$1 out=$2 part=$3 name=$4 ids=$5 split=$3
  [ $part = holdout ] && split=train
  for seed in 0 1; do
    trace $ckpt $out/${part}_${name}_s$seed $seed $ids --split $split
  done
  python -m research.stops.stop_rules $out/${part}_${name}_s0/stop_traces.json \
    $out/${part}_${name}_s1/stop_traces.json --out $out/stop_rules_${part}_${name} | tail -4
}

# goal_data OUT R1: the goal heads' data (recipe_goal_pointer.sh's), built for a fresh machine. The
# datasets (data/default, data/big), 1440 clean and 1440 DART demonstrations of data/big in OUT/bags,
# the held-out routes' bags moved out (OUT/holdout_ids.txt, the same 27 routes as every recipe since
# scripts/recipe_big_routes.sh), the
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
  [ -f $out/bags/val_seen_expert/collect_summary.json ] || $IN_PROCESS collect \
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
  [ -f $out/$name.log.json ] || OMP_NUM_THREADS=2 $TRAIN \
    --bags $data/bags/expert $data/bags/dart1 $data/bags/r1_ns_a $data/bags/r1_ns_b \
    --val-bags $data/bags/expert_holdout --init $r1 --set "$@" --fresh goal_head --train-only goal_head \
    --freeze-depth-cnn --feature-dtype float16 --steps 3000 --batch-size 64 --lr 5e-4 --num-threads 2 \
    --checkpoint-every 250 --val-every 500 --scene-dirs data/big --resume --out $out/$name.pt
}
