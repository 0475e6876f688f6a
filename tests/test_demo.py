"""The demo path: `make demo`'s script with the bundled checkpoint, on one episode per category."""

import os
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
BUNDLED = ROOT / "ros2_ws/src/difnav_policy/checkpoints/difnav_default.pt"


@pytest.mark.skipif(not BUNDLED.exists(), reason="no bundled checkpoint in this checkout")
def test_demo_script_runs_the_bundled_checkpoint(tmp_path):
    env = {**os.environ, "DIFNAV_DATA_DIR": str(tmp_path / "data"), "DEMO_OUT": str(tmp_path / "demo"),
           "DEMO_EPISODES_PER_CATEGORY": "1"}
    result = subprocess.run(["bash", str(ROOT / "scripts/demo.sh")], env=env, capture_output=True,
                            text=True, timeout=900)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    assert "| all |" in result.stdout and "SPL" in result.stdout
    assert len(list((tmp_path / "demo").glob("episode_*.png"))) == 3
    assert (tmp_path / "demo" / "episodes.csv").exists()
