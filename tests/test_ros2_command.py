"""The project's ros2 command on the wheels-only setup behaves like ros2run."""

import os
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SHIM = ROOT / "tools" / "ros2" / "ros2"

pytestmark = pytest.mark.skipif(
    shutil.which("ros2") != str(SHIM), reason="a real ros2 CLI is installed; the shim is not in use")


def ros2(*args):
    return subprocess.run([str(SHIM), *args], capture_output=True, text=True, timeout=30)


def test_run_help_shows_usage():
    result = ros2("run", "--help")
    assert result.returncode == 0 and "usage: ros2 run" in result.stdout


def test_run_execs_the_package_executable_with_its_arguments():
    result = ros2("run", "difnav_policy", "instruct", "--help")
    assert result.returncode == 0, result.stderr
    assert "Publish one natural-language instruction" in result.stdout


def test_run_prefix_wraps_the_executable():
    result = ros2("run", "--prefix", "echo PREFIXED", "difnav_policy", "instruct", "x")
    assert result.returncode == 0
    assert result.stdout.startswith("PREFIXED ") and result.stdout.rstrip().endswith("instruct x")


def test_unknown_package_and_executable_are_clear_errors():
    result = ros2("run", "no_such_pkg", "x")
    assert result.returncode == 1 and "Package 'no_such_pkg' not found" in result.stderr
    result = ros2("run", "difnav_policy", "no_such_exe")
    assert result.returncode == 1 and "No executable found" in result.stderr
    assert "instruct" in result.stderr


def test_pkg_prefix_and_executables_come_from_the_ament_index():
    prefix = ros2("pkg", "prefix", "difnav_policy").stdout.strip()
    assert Path(prefix, "lib", "difnav_policy", "instruct").exists()
    assert "difnav_policy instruct" in ros2("pkg", "executables", "difnav_policy").stdout


def test_other_verbs_name_the_full_ros_install():
    result = ros2("topic", "list")
    assert result.returncode == 2
    assert "Docker" in result.stderr and "full ROS 2" in result.stderr


def test_env_sh_does_not_shadow_a_real_ros2(tmp_path):
    fake = tmp_path / "ros2"
    fake.write_text("#!/bin/sh\necho real\n")
    fake.chmod(0o755)
    env = {**os.environ, "PATH": f"{tmp_path}:/usr/bin:/bin"}
    result = subprocess.run(["bash", "-c", f". {ROOT}/env.sh && command -v ros2"],
                            capture_output=True, text=True, env=env, timeout=30)
    assert result.stdout.strip() == str(fake)
