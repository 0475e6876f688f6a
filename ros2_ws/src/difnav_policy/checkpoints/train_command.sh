#!/usr/bin/env bash
# The exact command that trained the bundled checkpoint (copied into checkpoints/ with the results).
set -euo pipefail
cd "$(dirname "$0")/../../../.."
. ./env.sh
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST ROS_DOMAIN_ID=64 OMP_NUM_THREADS=1
ros2 run difnav_sim make_dataset --no-progress
ros2 run difnav_policy dagger pipeline --out runs/bundled --seed 0 \
  --config ros2_ws/src/difnav_policy/config/bundled.json \
  --demo-episodes 360 --bc-steps 2500 \
  --rounds 1 --episodes 36 --alpha 0.10 --steps 600 \
  --final-steps 400 --eval-per-category 8 --num-threads 1 --lr 3e-4
python scripts/bundle_checkpoint.py runs/bundled/final.pt
