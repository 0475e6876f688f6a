"""The navigator's asynchronous decision mode (config/navigator_robot.yaml) in its own process,
fed as a robot feeds it: a camera stream (best effort) and an odometry stream (reliable,
volatile, as a diff-drive controller publishes), both at 10 Hz. After each waypoint it waits for
arrival (reached, no progress or timeout), then decides on the first panorama after it."""

import math
import time
from pathlib import Path

from conftest import spin_until
from test_navigator_node import panorama_and_odometry

ROBOT_PARAMS = (Path(__file__).resolve().parents[1] / "ros2_ws" / "src" / "difnav_policy" / "config"
                / "navigator_robot.yaml")


def never_stopping(checkpoint, out):
    """The checkpoint with a stop threshold no prediction goes under: every decision a waypoint."""
    import torch

    payload = torch.load(checkpoint, map_location="cpu", weights_only=False)
    payload["config"]["stop_threshold"] = -1.0
    torch.save(payload, out)
    return out


def test_async_decisions_wait_for_arrival(processes, ros_node, tiny_checkpoint, tmp_path):
    from difnav_msgs.msg import Panorama, StopDecision
    from geometry_msgs.msg import PoseStamped
    from nav_msgs.msg import Odometry
    from rclpy.qos import QoSProfile, QoSReliabilityPolicy, qos_profile_sensor_data
    from std_msgs.msg import String

    reliable = QoSProfile(depth=10, reliability=QoSReliabilityPolicy.RELIABLE)
    goals, stops = [], []
    ros_node.create_subscription(PoseStamped, "waypoint_goal", goals.append, reliable)
    ros_node.create_subscription(StopDecision, "stop", stops.append, reliable)
    pano_pub = ros_node.create_publisher(Panorama, "panorama", qos_profile_sensor_data)
    odom_pub = ros_node.create_publisher(Odometry, "odom", 10)  # reliable, volatile
    instruction_pub = ros_node.create_publisher(String, "instruction", reliable)
    checkpoint = never_stopping(tiny_checkpoint, tmp_path / "never_stops.pt")
    processes.ros2_run("navigator", "difnav_policy", "navigator", "--ros-args",
                       "--params-file", str(ROBOT_PARAMS), "-p", f"checkpoint:={checkpoint}",
                       "-p", "num_samples:=2", "-p", "seed:=0", "-p", "no_progress_timeout:=3.0")
    assert spin_until(ros_node, lambda: instruction_pub.get_subscription_count() > 0
                      and odom_pub.get_subscription_count() > 0, 120), processes.log("navigator")

    position = [1.0, 2.0]

    def stream(seconds, predicate=lambda: False):
        """Publish odometry at `position` and a fresh panorama, both stamped now, at 10 Hz."""
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline and not predicate():
            pano, odom = panorama_and_odometry(ros_node)
            odom.pose.pose.position.x, odom.pose.pose.position.y = position
            odom_pub.publish(odom)
            pano_pub.publish(pano)
            spin_until(ros_node, predicate, 0.1)
        return predicate()

    instruction_pub.publish(String(data="walk straight ahead"))
    started = time.monotonic()
    assert stream(30, lambda: bool(goals) and bool(stops)), processes.log("navigator")
    first_decision_s = time.monotonic() - started
    print(f"first decision {first_decision_s:.2f} s after the instruction")
    assert not stops[-1].stop and goals[-1].header.frame_id == "odom"

    # driving: the robot has not reached the waypoint, so no decision on the streaming panoramas
    goal = goals[-1].pose.position
    assert math.hypot(goal.x - position[0], goal.y - position[1]) > 0.25
    stream(2.0)
    assert len(stops) == 1, processes.log("navigator")

    # reached: odometry on the waypoint, then a decision on a panorama after it
    position[:] = [goal.x, goal.y]
    assert stream(20, lambda: len(stops) >= 2), processes.log("navigator")
    assert "waypoint 1: reached" in processes.log("navigator")

    # blocked: the robot does not move towards the second waypoint; after no_progress_timeout
    # (3 s) it counts as arrived and the navigator decides again
    stream(1.5)
    assert len(stops) == 2, processes.log("navigator")
    assert stream(20, lambda: len(stops) >= 3), processes.log("navigator")
    assert "waypoint 2: no progress" in processes.log("navigator")

    # a new instruction: decided on at once (the gate opens for a new episode)
    count = len(stops)
    instruction_pub.publish(String(data="turn around"))
    assert stream(20, lambda: len(stops) > count), processes.log("navigator")
