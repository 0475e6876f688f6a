"""The research tests reuse the package suites' helpers (tiny policies, feature batches, episode
records, the room mesh): their test folders join sys.path. Run from the repository root:
`python -m pytest research/tests` (scripts/run_tests.sh does)."""

import sys
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[2]
for folder in (ROOT / "ros2_ws/src/difnav_policy/test", ROOT / "ros2_ws/src/difnav_sim/test"):
    if str(folder) not in sys.path:
        sys.path.insert(0, str(folder))

torch.set_num_threads(1)
