#!/usr/bin/env bash
# make test: each package's pytest suite through colcon test, then the research tools' tests in
# research/tests/ (about a minute; they were package tests before research/ left the packages),
# and the cross-process tests in tests/, side by side (the cross-process tests mostly wait on
# other processes). Exits non-zero when any test fails and prints one summary line of the counts.
set -uo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
set +u; . ./env.sh; set -u
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-$(( ($$ % 100) + 101 ))}"
export PYTHONDONTWRITEBYTECODE=1
RESULTS="$ROOT/ros2_ws/build/test_results_all"
rm -rf "$RESULTS" && mkdir -p "$RESULTS"
echo "[test] ROS_DOMAIN_ID=$ROS_DOMAIN_ID ROS_AUTOMATIC_DISCOVERY_RANGE=$ROS_AUTOMATIC_DISCOVERY_RANGE"

(
  (cd ros2_ws && colcon test --event-handlers console_cohesion+ status- \
    --pytest-args -q -p no:cacheprovider > "$RESULTS/colcon_test.log" 2>&1)
  packages_status=$?
  python -m pytest -q -p no:cacheprovider research/tests --junitxml="$RESULTS/research.xml" \
    > "$RESULTS/research_test.log" 2>&1 || packages_status=1
  exit $packages_status
) &
packages=$!

status=0
python -m pytest -q -p no:cacheprovider tests --junitxml="$RESULTS/cross_process.xml" || status=1
wait $packages || status=1
echo "[test] package suites (colcon test):"
cat "$RESULTS/colcon_test.log"
echo "[test] research tools (research/tests):"
tail -n 3 "$RESULTS/research_test.log"
(cd ros2_ws && colcon test-result --verbose) || status=1

python scripts/test_summary.py ros2_ws/build "$RESULTS" || status=1
exit $status
