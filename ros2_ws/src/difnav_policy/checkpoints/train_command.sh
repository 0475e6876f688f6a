#!/usr/bin/env bash
# The exact commands that trained the bundled checkpoint (session 6, E7; results in README.md here).
# scripts/recipe_big_routes.sh runs them in order (about 2.5 hours on 2 cores) and resumes.
set -euo pipefail
cd "$(dirname "$0")/../../../.."
. ./env.sh
scripts/recipe_big_routes.sh runs/s6
# 32 samples per decision: chosen in session 7 on the held-out routes (docs/experiments.md, S4)
python scripts/bundle_checkpoint.py runs/s6/e7.pt --stop-threshold 0.15 --num-samples 32 \
  --description "DifNav bundled default: E7 of session 6 (scripts/recipe_big_routes.sh): E6 continued 7000 x 64 on data/big with the depth CNN frozen; 32 samples per decision (session 7, chosen on the held-out routes)"
