#!/usr/bin/env bash
# make demo: the bundled checkpoint drives a few episodes of the procedural default dataset,
# simulator and navigator as separate ROS processes; prints the metrics table and writes the
# top-down pictures to out/demo/.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
set +u; . ./env.sh; set -u
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-$(( ($$ % 100) + 101 ))}"
OUT="${DEMO_OUT:-$ROOT/out/demo}"
echo "[demo] dataset: ${DIFNAV_DATA_DIR}/default (generated on first use)"
ros2 run difnav_sim make_dataset --no-progress >/dev/null
ros2 run difnav_policy evaluate --split val_seen --per-category "${DEMO_EPISODES_PER_CATEGORY:-2}" \
  --plots 3 --out "$OUT"
echo "[demo] top-down pictures: $(ls "$OUT"/episode_*.png | head -n 3 | tr '\n' ' ')"
