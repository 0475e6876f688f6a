#!/usr/bin/env bash
# The exact commands that trained the bundled checkpoint (R1, 2026-12-20; results in README.md here).
# scripts/recipe_dagger_own_rollouts.sh takes E7 (the previous bundle, trained by
# scripts/recipe_big_routes.sh) from git history, collects its never-stop rollouts and its
# demonstrations where missing, trains R1 and measures E7 and R1 (about 3 hours on 2 cores from
# nothing; it resumes).
set -euo pipefail
cd "$(dirname "$0")/../../../.."
. ./env.sh
scripts/recipe_dagger_own_rollouts.sh runs/s11
# The stop threshold (0.15) and the 32 samples per decision are E7's, kept.
python scripts/bundle_checkpoint.py runs/s11/r1.pt --stop-threshold 0.15 --num-samples 32 \
  --description "DifNav bundled default: R1 (scripts/recipe_dagger_own_rollouts.sh, 2026-12-20): E7 after one DAgger round on 1,413 of its own never-stop rollouts, the motion trained, E7's stop kept in a frozen stop encoder; 32 samples per decision"
