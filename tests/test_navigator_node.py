"""bag -> train -> checkpoint -> navigator in its own process, deciding on a published panorama."""

import math
import time

import numpy as np
from conftest import spin_until

VIEWS, SIZE = 12, 32


def panorama_and_odometry(node):
    from difnav_msgs.msg import Panorama
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import Image

    rng = np.random.default_rng(1)
    stamp = node.get_clock().now().to_msg()
    pano = Panorama(hfov=math.pi / 2, max_depth=10.0,
                    headings=[i * 2 * math.pi / VIEWS for i in range(VIEWS)])
    pano.header.stamp, pano.header.frame_id = stamp, "base_link"
    for _ in range(VIEWS):
        pano.rgb.append(Image(height=SIZE, width=SIZE, encoding="rgb8", step=SIZE * 3,
                              data=rng.integers(0, 256, SIZE * SIZE * 3, dtype=np.uint8).tobytes()))
        pano.depth.append(Image(height=SIZE, width=SIZE, encoding="32FC1", step=SIZE * 4,
                                data=np.full(SIZE * SIZE, 2.0, np.float32).tobytes()))
    odom = Odometry(child_frame_id="base_link")
    odom.header.stamp, odom.header.frame_id = stamp, "odom"
    odom.pose.pose.position.x, odom.pose.pose.position.y = 1.0, 2.0
    odom.pose.pose.orientation.w = 1.0
    return pano, odom


def test_navigator_publishes_goal_stop_and_every_sample(processes, ros_node, tiny_checkpoint):
    from difnav_msgs.msg import Panorama, StopDecision
    from geometry_msgs.msg import PoseArray, PoseStamped
    from nav_msgs.msg import Odometry
    from rclpy.qos import QoSProfile, QoSReliabilityPolicy
    from std_msgs.msg import String

    reliable = QoSProfile(depth=10, reliability=QoSReliabilityPolicy.RELIABLE)
    goals, stops, samples = [], [], []
    ros_node.create_subscription(PoseStamped, "waypoint_goal", goals.append, reliable)
    ros_node.create_subscription(StopDecision, "stop", stops.append, reliable)
    ros_node.create_subscription(PoseArray, "candidate_waypoints", samples.append, reliable)
    from difnav_common.qos import ODOM_QOS, PANORAMA_QOS
    pano_pub = ros_node.create_publisher(Panorama, "panorama", PANORAMA_QOS)
    odom_pub = ros_node.create_publisher(Odometry, "odom", ODOM_QOS)
    instruction_pub = ros_node.create_publisher(String, "instruction", reliable)
    processes.ros2_run("navigator", "difnav_policy", "navigator", "--ros-args",
                       "-p", f"checkpoint:={tiny_checkpoint}", "-p", "num_samples:=6",
                       "-p", "seed:=0")
    assert spin_until(ros_node, lambda: instruction_pub.get_subscription_count() > 0
                      and pano_pub.get_subscription_count() > 0, 120), processes.log("navigator")

    def until(predicate, *messages, timeout=60):
        """Publish the messages every 0.5 s (as the simulator re-publishes its observation: the
        navigator's best-effort volatile readers may miss a message sent as they match)."""
        deadline = time.monotonic() + timeout
        while not predicate() and time.monotonic() < deadline:
            for publisher, msg in messages:
                publisher.publish(msg)
            spin_until(ros_node, predicate, 0.5)
        return predicate()

    # A panorama with the wrong number of views is rejected with a log line; the node lives on.
    pano, odom = panorama_and_odometry(ros_node)
    bad = Panorama(header=pano.header, hfov=pano.hfov, headings=pano.headings[:4],
                   rgb=pano.rgb[:4], depth=pano.depth[:4])
    instruction_pub.publish(String(data="walk straight ahead and stop"))
    assert until(lambda: "panorama rejected" in processes.log("navigator"),
                 (odom_pub, odom), (pano_pub, bad)), processes.log("navigator")
    assert not stops

    pano, odom = panorama_and_odometry(ros_node)
    assert until(lambda: stops and samples, (odom_pub, odom), (pano_pub, pano)), \
        processes.log("navigator")
    spin_until(ros_node, lambda: False, 1.0)
    assert len(stops) == 1, "one decision per panorama stamp, however often it comes"
    assert len(samples[-1].poses) == 6
    assert all(math.isfinite(p.position.x) and math.isfinite(p.position.y) for p in samples[-1].poses)
    if not stops[-1].stop:
        assert spin_until(ros_node, lambda: bool(goals), 10)
        goal = goals[-1]
        assert goal.header.frame_id == "odom"
        assert math.hypot(goal.pose.position.x - 1.0, goal.pose.position.y - 2.0) < 2.0
    assert stops[-1].threshold > 0


def test_a_missing_checkpoint_is_a_clear_startup_error(processes, tmp_path):
    proc = processes.ros2_run("navigator", "difnav_policy", "navigator", "--ros-args",
                              "-p", f"checkpoint:={tmp_path / 'missing.pt'}")
    proc.wait(timeout=120)
    assert proc.returncode == 2
    assert "missing.pt" in processes.log("navigator") and "not found" in processes.log("navigator")
