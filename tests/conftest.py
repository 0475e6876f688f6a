"""Fixtures for tests that run the stack's executables as separate ROS processes."""

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))


class Processes:
    """Starts commands in their own process groups and stops them with SIGTERM (Fast DDS cleanup)."""

    def __init__(self, log_dir: Path):
        self.log_dir = log_dir
        self.started = []

    def start(self, name, command, env=None):
        log = open(self.log_dir / f"{name}.log", "w")
        proc = subprocess.Popen(
            command, stdout=log, stderr=subprocess.STDOUT, start_new_session=True,
            env={**os.environ, **(env or {})},
        )
        self.started.append((name, proc, log))
        return proc

    def ros2_run(self, name, package, executable, *args, env=None):
        ros2 = shutil.which("ros2")
        assert ros2, "no ros2 command on PATH: source env.sh first"
        return self.start(name, [ros2, "run", package, executable, *args], env=env)

    def log(self, name):
        return (self.log_dir / f"{name}.log").read_text()

    def stop_all(self, timeout=10.0):
        for _, proc, _ in self.started:
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGTERM)
        deadline = time.monotonic() + timeout
        for _, proc, log in self.started:
            try:
                proc.wait(max(deadline - time.monotonic(), 0.1))
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
            log.close()


@pytest.fixture
def processes(tmp_path):
    procs = Processes(tmp_path)
    yield procs
    procs.stop_all()


@pytest.fixture
def ros_node():
    """An rclpy node in the test process, for listening to and talking with the processes."""
    import rclpy
    from rclpy.node import Node

    rclpy.init()
    node = Node("test_probe")
    yield node
    node.destroy_node()
    rclpy.try_shutdown()


def spin_until(node, predicate, timeout):
    import rclpy

    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        rclpy.spin_once(node, timeout_sec=0.05)
    return predicate()
