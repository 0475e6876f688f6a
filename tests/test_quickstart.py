"""The README's quick start: simulator (auto start), navigator, then `instruct`, as three
separate `ros2 run` processes; the navigator must act on the simulator's first panorama."""

import math
import os
import re
from pathlib import Path

import pytest
from conftest import spin_until


def test_simulator_navigator_and_instruct(processes, ros_node, tiny_dataset, tiny_checkpoint):
    from difnav_msgs.msg import EpisodeResult
    from geometry_msgs.msg import PoseArray
    from rclpy.qos import QoSProfile, QoSReliabilityPolicy

    reliable = QoSProfile(depth=10, reliability=QoSReliabilityPolicy.RELIABLE)
    samples, results = [], []
    ros_node.create_subscription(PoseArray, "candidate_waypoints", samples.append, reliable)
    ros_node.create_subscription(EpisodeResult, "episode_result", results.append, reliable)
    processes.ros2_run("simulator", "difnav_sim", "simulator", "--ros-args",
                       "-p", f"dataset:={tiny_dataset}", "-p", "width:=32", "-p", "height:=32",
                       "-p", "max_steps:=3")
    processes.ros2_run("navigator", "difnav_policy", "navigator", "--ros-args",
                       "-p", f"checkpoint:={tiny_checkpoint}")
    assert spin_until(ros_node, lambda: " in open_area_000" in processes.log("simulator")
                      and "loaded checkpoint" in processes.log("navigator"), 120), \
        processes.log("simulator") + processes.log("navigator")
    instruct = processes.ros2_run("instruct", "difnav_policy", "instruct", "walk to the kitchen")
    assert spin_until(ros_node, lambda: bool(results), 120), (
        processes.log("simulator") + processes.log("navigator") + processes.log("instruct"))
    assert samples, "the navigator published no diffusion samples"
    assert instruct.wait(30) == 0
    assert results[0].steps >= 1 and results[0].end_reason in ("stop", "max_steps")


BUNDLED = Path(__file__).resolve().parents[1] / "ros2_ws/src/difnav_policy/checkpoints/difnav_default.pt"


@pytest.fixture(scope="module")
def default_data_dir(tmp_path_factory):
    """$DIFNAV_DATA_DIR with the procedural default dataset, made once as the simulator would."""
    from difnav_sim.tasks.dataset import ensure_default_dataset

    data = tmp_path_factory.mktemp("difnav_data")
    old = os.environ.get("DIFNAV_DATA_DIR")
    os.environ["DIFNAV_DATA_DIR"] = str(data)
    try:
        ensure_default_dataset()
    finally:
        if old is None:
            os.environ.pop("DIFNAV_DATA_DIR")
        else:
            os.environ["DIFNAV_DATA_DIR"] = old
    return data


@pytest.mark.skipif(not BUNDLED.exists(), reason="no bundled checkpoint in this checkout")
def test_the_readme_quick_start_literally(processes, ros_node, default_data_dir):
    """Every default: the simulator's 128 px panoramas, the bundled 64 px checkpoint, no
    parameters. The navigator resizes, the robot moves and the episode ends."""
    from difnav_msgs.msg import EpisodeResult
    from nav_msgs.msg import Odometry
    from rclpy.qos import QoSProfile, QoSReliabilityPolicy

    reliable = QoSProfile(depth=10, reliability=QoSReliabilityPolicy.RELIABLE)
    results, odometry = [], []
    ros_node.create_subscription(EpisodeResult, "episode_result", results.append, reliable)
    ros_node.create_subscription(Odometry, "odom", odometry.append, reliable)
    env = {"DIFNAV_DATA_DIR": str(default_data_dir)}
    processes.ros2_run("simulator", "difnav_sim", "simulator", env=env)
    processes.ros2_run("navigator", "difnav_policy", "navigator", env=env)
    assert spin_until(ros_node, lambda: "loaded checkpoint" in processes.log("navigator")
                      and re.search(r"episode \S+ in \S+: ", processes.log("simulator")), 180), \
        processes.log("simulator") + processes.log("navigator")
    processes.ros2_run("instruct", "difnav_policy", "instruct",
                       "walk past the red sofa and stop next to the fridge", env=env)
    logs = lambda: processes.log("simulator") + processes.log("navigator")  # noqa: E731
    assert spin_until(ros_node, lambda: bool(results), 300), logs()
    assert "resized to the checkpoint's 64x64" in processes.log("navigator"), logs()
    assert "rejected" not in processes.log("navigator"), logs()
    assert results[0].steps >= 1 and results[0].end_reason in ("stop", "max_steps")
    start = odometry[0].pose.pose.position
    moved = [math.hypot(o.pose.pose.position.x - start.x, o.pose.pose.position.y - start.y)
             for o in odometry]
    assert max(moved) > 0.2, f"the robot did not move: {moved[:5]}"
