#!/usr/bin/env bash
# The recipe of the bundled checkpoint, R1 (2026-12-20), in process: one DAgger round with
# enough rollouts to matter. E7 (the BC model, bundled 2026-12-16 to 2026-12-20: expert + DART
# demonstrations of data/big) is trained further on the aggregate of its demonstrations and 1,413
# of its own never-stop rollouts (the policy alone, its stop ignored, every state labelled by the
# expert). The stop is held fixed: the distance head reads a frozen copy of E7's state encoder
# (stop_encoder), because every stop re-fitted on these rollouts stopped worse (the stop studies,
# research/recipes/recipe_stop_*.sh); the motion (state encoder, diffusion head, goal head)
# trains. Then never-stop traces of the 27 held-out training routes, val_seen and val_unseen (two
# sampler seeds, E7 and R1), compared route by route (research.stops.compare, a research tool).
# E7's rollouts are those of the stop studies (collected here with their commands and seeds when
# missing); E7 itself comes from git history (recipe_lib.sh). About 2 hours on 2 cores with
# the rollouts there, 3 without; every step skips what it finds done and the training
# resumes. Results: docs/experiments.md and ros2_ws/src/difnav_policy/checkpoints/README.md (R1).
#   scripts/recipe_dagger_own_rollouts.sh [OUT] [S8] [S9]     (defaults runs/s11, runs/s8, runs/s9)
. "$(dirname "$0")/recipe_lib.sh"
out=${1:-runs/s11}
s8=${2:-runs/s8}
s9=${3:-runs/s9}
mkdir -p $out

# E7's never-stop rollouts on the third instruction of every training route, and 240 clean
# first-instruction demonstrations (the stop studies' rollouts: runs/s8, runs/s9)
never_stop $bundle $s8/bags/ns_a 2880 240 21 &
never_stop $bundle $s8/bags/ns_b 3120 240 22 &
wait
never_stop $bundle $s9/bags/ns_c 3360 480 23 &
never_stop $bundle $s9/bags/ns_d 3840 480 24 &
wait
[ -f $s8/bags/expert/collect_summary.json ] || rollouts --episodes 240 --out $s8/bags/expert

# The rest of E7's demonstrations again (scripts/recipe_big_routes.sh's commands)
[ -f $out/bags/expert/collect_summary.json ] || rollouts --skip 240 --episodes 1200 --out $out/bags/expert &
[ -f $out/bags/dart1/collect_summary.json ] || rollouts --skip 1440 --episodes 1440 --dart-noise-deg 25 \
  --seed 1 --out $out/bags/dart1 &
wait
# The 27 held-out routes leave every training directory (nothing moves where they already left)
python scripts/holdout_routes.py data/big data/default --out $out/holdout_ids.txt --exclude $out/bags/expert \
  $out/bags/dart1 $s8/bags/ns_a $s8/bags/ns_b $s8/bags/expert $s9/bags/ns_c $s9/bags/ns_d
features $out/bags/expert $s8/bags/expert $s8/bags/ns_a $s9/bags/ns_c &
features $out/bags/dart1 $s8/bags/ns_b $s9/bags/ns_d &
wait

# R1: the aggregate, the motion trained, the stop fixed
demos="$s8/bags/expert $out/bags/expert $out/bags/dart1"
own_rollouts="$s8/bags/ns_a $s8/bags/ns_b $s9/bags/ns_c $s9/bags/ns_d"
[ -f $out/r1.log.json ] || OMP_NUM_THREADS=2 ros2 run difnav_policy train --bags $demos $own_rollouts \
  --val-bags $s8/bags/expert_holdout $out/bags/expert_holdout \
  --init $bundle --set stop_encoder=true --train-only state_encoder action_head goal_head \
  --freeze-depth-cnn --steps 3000 --batch-size 64 --lr 2e-4 --num-threads 2 \
  --checkpoint-every 250 --val-every 1000 --resume --out $out/r1.pt

# Never-stop traces of E7 and R1, two seeds: the held-out routes (where R1 was chosen), then the
# whole val splits (measured once, never tuned on)
python - data/big $out <<'PY'
import gzip, json, sys
for split in ("val_seen", "val_unseen"):
    episodes = json.load(gzip.open(f"{sys.argv[1]}/episodes/{split}/{split}.json.gz"))["episodes"]
    open(f"{sys.argv[2]}/{split}_ids.txt", "w").write("".join(f"{e['episode_id']}\n" for e in episodes))
PY
for part in holdout val_seen val_unseen; do
  [ $part = holdout ] && split=train || split=$part
  for seed in 0 1; do
    for model in r1 e7; do
      [ $model = r1 ] && ckpt=$out/r1.pt || ckpt=$bundle
      trace $ckpt $out/${part}_${model}_s$seed $seed $out/${part}_ids.txt --split $split
    done
  done
  python -m research.stops.stop_rules $out/${part}_r1_s0/stop_traces.json \
    $out/${part}_r1_s1/stop_traces.json --out $out/stop_rules_${part}_r1 | tail -4
  python -m research.stops.compare --a $out/${part}_e7_s0/stop_traces.json \
    $out/${part}_e7_s1/stop_traces.json --b $out/${part}_r1_s0/stop_traces.json \
    $out/${part}_r1_s1/stop_traces.json --names E7 R1 --out $out/compare_$part
done
