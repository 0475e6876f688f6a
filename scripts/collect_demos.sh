#!/usr/bin/env bash
# The demonstrations every in-process recipe starts from (default dataset, in process): 360 clean
# expert episodes of train, 360 DART ones (25 deg, seed 1) and the 72 val_seen expert episodes for
# held-out measures. Skips what it finds done. Usage: scripts/collect_demos.sh OUT
set -euo pipefail
cd "$(dirname "$0")/.."
. ./env.sh
out=$1
collect() { OMP_NUM_THREADS=1 python -m difnav_policy.cli.in_process collect "$@"; }
[ -d data/default ] || ros2 run difnav_sim make_dataset --no-progress
[ -f "$out/bags/expert/collect_summary.json" ] || collect --split train --out "$out/bags/expert"
[ -f "$out/bags/dart1/collect_summary.json" ] || collect --split train --dart-noise-deg 25 --seed 1 --out "$out/bags/dart1"
[ -f "$out/bags/val_seen_expert/collect_summary.json" ] || collect --split val_seen --out "$out/bags/val_seen_expert"
