"""Observations and instructions cross from one ROS process to another, byte for byte."""

import subprocess
import sys
from pathlib import Path

import numpy as np
from conftest import spin_until
from helpers.observation import HEIGHT, NUM_VIEWS, WIDTH, observation_arrays

HELPERS = Path(__file__).resolve().parent / "helpers"


def test_panorama_and_odometry_cross_processes_byte_for_byte(processes, ros_node):
    from difnav_msgs.msg import Panorama
    from nav_msgs.msg import Odometry

    seed = 7
    received = {}
    ros_node.create_subscription(Panorama, "panorama", lambda m: received.setdefault("pano", m), 1)
    ros_node.create_subscription(Odometry, "odom", lambda m: received.setdefault("odom", m), 1)
    processes.start("publisher", [sys.executable, str(HELPERS / "observation_publisher.py"), str(seed)])

    assert spin_until(ros_node, lambda: len(received) == 2, timeout=30), (
        "nothing received; publisher log:\n" + processes.log("publisher"))
    rgb, depth, position, yaw = observation_arrays(seed)
    pano = received["pano"]
    assert len(pano.rgb) == NUM_VIEWS and len(pano.depth) == NUM_VIEWS
    for view in range(NUM_VIEWS):
        assert pano.rgb[view].encoding == "rgb8" and pano.depth[view].encoding == "32FC1"
        assert (pano.rgb[view].height, pano.rgb[view].width) == (HEIGHT, WIDTH)
        assert bytes(pano.rgb[view].data) == rgb[view].tobytes()
        assert bytes(pano.depth[view].data) == depth[view].tobytes()
    np.testing.assert_allclose(pano.headings, np.arange(NUM_VIEWS) * 2 * np.pi / NUM_VIEWS, rtol=1e-6)
    odom = received["odom"].pose.pose
    assert (odom.position.x, odom.position.y, odom.position.z) == tuple(map(float, position))
    assert received["odom"].child_frame_id == "base_link"


def test_instruct_is_received_by_a_listener_in_another_process(processes, ros_node):
    from std_msgs.msg import String

    heard = []
    ros_node.create_subscription(String, "instruction", lambda m: heard.append(m.data), 10)
    instruct = processes.ros2_run("instruct", "difnav_policy", "instruct", "walk to the kitchen",
                                  "--node", ros_node.get_name())
    assert spin_until(ros_node, lambda: bool(heard) and instruct.poll() is not None, timeout=30), (
        "instruction not received; instruct log:\n" + processes.log("instruct"))
    assert heard == ["walk to the kitchen"]
    assert instruct.returncode == 0, processes.log("instruct")


def test_instruct_times_out_without_subscriber_with_a_message():
    result = subprocess.run(["ros2", "run", "difnav_policy", "instruct", "--timeout", "1", "go"],
                            capture_output=True, text=True, timeout=30)
    assert result.returncode == 1
    assert "no node 'navigator' on /instruction" in result.stderr


def test_instruct_waits_for_the_navigator_not_for_any_reader(processes, ros_node):
    """Another reader of /instruction (dagger_expert records it) does not satisfy the wait."""
    from std_msgs.msg import String

    ros_node.create_subscription(String, "instruction", lambda m: None, 10)
    instruct = processes.ros2_run("instruct", "difnav_policy", "instruct", "--timeout", "2", "go")
    assert instruct.wait(30) == 1, processes.log("instruct")
    assert "no node 'navigator'" in processes.log("instruct")


def test_instruct_rejects_empty_instruction():
    result = subprocess.run(["ros2", "run", "difnav_policy", "instruct", "  "],
                            capture_output=True, text=True, timeout=30)
    assert result.returncode == 2 and "empty" in result.stderr
