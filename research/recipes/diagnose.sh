#!/usr/bin/env bash
# The diagnosis rows of docs/diagnosis.md for one checkpoint, in process (no ROS graph):
#   research/recipes/diagnose.sh CKPT OUT [EPISODES_PER_CATEGORY]
# Rows: val_seen, train routes, val_seen with the stop disabled (OSR within 75 decisions),
# val_seen with the expert's stop. Route-balanced episodes; tables in OUT/*/summary.md.
set -euo pipefail
cd "$(dirname "$0")/../.."
. ./env.sh
ckpt=${1:?checkpoint}; out=${2:?output directory}; per=${3:-8}
run() { python -m research.extension.in_process eval --checkpoint "$ckpt" --per-category "$per" "$@"; }
run --split val_seen --out "$out/val_seen" | tail -1
run --split train --out "$out/train" | tail -1
run --split val_seen --never-stop --out "$out/val_seen_never_stop" | tail -1
run --split val_seen --oracle-stop --out "$out/val_seen_oracle_stop" | tail -1
