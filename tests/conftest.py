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


@pytest.fixture(scope="session")
def tiny_dataset(tmp_path_factory):
    """A small procedural dataset (one scene per category, short routes), generated once per run."""
    from difnav_sim.tasks.dataset import make_dataset

    out = tmp_path_factory.mktemp("tiny_dataset")
    make_dataset(out, scenes_per_category=1, episodes_per_scene=2, val_episodes_per_scene=1,
                 unseen_scenes_per_category=1, instructions_per_route=1, seed=3,
                 min_distance=3.0, max_distance=10.0, progress=False)
    return out


TINY_VIEWS, TINY_SIZE = 12, 32


@pytest.fixture(scope="session")
def tiny_checkpoint(tmp_path_factory):
    """A policy trained for a few steps on two synthetic episode bags (32x32 views)."""
    import json
    import math

    import numpy as np
    from difnav_policy.data.bags import write_episode_record
    from difnav_policy.data.records import DecisionRecord, EpisodeRecord
    from difnav_policy.training.train import train

    root = tmp_path_factory.mktemp("navigator_bags")
    rng = np.random.default_rng(0)
    for index in range(2):
        decisions, (x, y, yaw) = [], (0.0, 0.0, 0.0)
        for step in range(4):
            waypoint = np.array([x + 0.5 * math.cos(yaw), y + 0.5 * math.sin(yaw), 0.0])
            decisions.append(DecisionRecord(
                step=step, rgb=rng.integers(0, 256, (TINY_VIEWS, TINY_SIZE, TINY_SIZE, 3), dtype=np.uint8),
                depth=np.full((TINY_VIEWS, TINY_SIZE, TINY_SIZE), 2.0, np.float32),
                headings=(np.arange(TINY_VIEWS) * 2 * np.pi / TINY_VIEWS).astype(np.float32),
                pose=(x, y, 0.0, yaw), label_valid=True, expert_waypoint=waypoint,
                expert_stop=step == 3, expert_geodesic_distance=2.0 - 0.5 * step,
                expert_executed=True, executed_waypoint=waypoint, executed_stop=step == 3,
                policy_waypoint=waypoint, policy_stop=False, policy_predicted_distance=0.0))
            x, y = waypoint[0], waypoint[1]
        write_episode_record(root / f"episode_{index}", EpisodeRecord(
            episode_id=str(index), instruction="walk straight ahead", decisions=decisions))
    config = {"rgb_hw": [TINY_SIZE, TINY_SIZE], "depth_hw": [TINY_SIZE, TINY_SIZE],
              "rgb_input_size": TINY_SIZE, "depth_input_size": 32, "hidden_size": 64,
              "down_dims": [32, 64, 128], "instruction_layers": 1, "cross_modal_layers": 1,
              "panorama_layers": 1}
    config_path = root / "config.json"
    config_path.write_text(json.dumps(config))
    return train(str(config_path), [root], root / "tiny.pt", steps=20, batch_size=4,
                 progress=False)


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
