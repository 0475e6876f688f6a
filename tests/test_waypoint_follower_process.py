"""`ros2 run difnav_policy waypoint_follower` as its own process, in a private namespace: a robot's
best-effort odometry and a goal give /cmd_vel toward the goal, a goal in another frame is
rejected with a log line, and on SIGTERM or SIGINT it publishes zero once more and exits 0."""

import math
import os
import signal

import pytest
from conftest import spin_until


@pytest.mark.parametrize("signum", [pytest.param(signal.SIGTERM, id="SIGTERM"),
                                    pytest.param(signal.SIGINT, id="SIGINT")])
def test_the_follower_drives_rejects_other_frames_and_stops_with_zero(signum, processes, ros_node):
    from geometry_msgs.msg import PoseStamped, Twist
    from nav_msgs.msg import Odometry
    from rclpy.qos import QoSProfile, QoSReliabilityPolicy, qos_profile_sensor_data

    ns = f"/wf_process_{os.getpid()}_{int(signum)}"
    reliable = QoSProfile(depth=50, reliability=QoSReliabilityPolicy.RELIABLE)
    commands = []
    ros_node.create_subscription(Twist, f"{ns}/cmd_vel", commands.append, reliable)
    goal_pub = ros_node.create_publisher(PoseStamped, f"{ns}/waypoint_goal", reliable)
    odom_pub = ros_node.create_publisher(Odometry, f"{ns}/odom", qos_profile_sensor_data)

    def odometry():
        msg = Odometry(child_frame_id="base_link")
        msg.header.stamp = ros_node.get_clock().now().to_msg()
        msg.header.frame_id = "odom"
        msg.pose.pose.orientation.z, msg.pose.pose.orientation.w = math.sin(0.25), math.cos(0.25)
        odom_pub.publish(msg)

    ros_node.create_timer(0.05, odometry)

    def goal(frame):
        msg = PoseStamped()
        msg.header.frame_id = frame
        msg.pose.position.x, msg.pose.position.y = 2.0 * math.cos(0.5), 2.0 * math.sin(0.5)
        msg.pose.orientation.w = 1.0
        goal_pub.publish(msg)

    proc = processes.ros2_run("follower", "difnav_policy", "waypoint_follower", "--ros-args",
                              "-r", f"__ns:={ns}", "-p", "control_rate:=25.0")
    log = lambda: processes.log("follower")  # noqa: E731
    assert spin_until(ros_node, lambda: goal_pub.get_subscription_count() > 0
                      and "following" in log() and commands, 60), log()

    goal("map")
    assert spin_until(ros_node, lambda: "goal rejected: frame 'map'" in log(), 10), log()
    assert not any(c.linear.x or c.angular.z for c in commands)

    goal("odom")  # 2 m ahead along the robot's heading (yaw 0.5)
    assert spin_until(ros_node, lambda: commands[-1].linear.x > 0.1, 10), log()
    assert abs(commands[-1].angular.z) < 0.05 and commands[-1].linear.x <= 0.5

    os.killpg(proc.pid, signum)
    assert spin_until(ros_node, lambda: proc.poll() is not None, 20), log()
    spin_until(ros_node, lambda: False, 0.3)  # the last messages in flight
    assert proc.returncode == 0, log()
    assert "Traceback" not in log() and "shutdown: zero velocity published" in log(), log()
    last = commands[-1]
    assert last.linear.x == 0.0 and last.angular.z == 0.0, "the last /cmd_vel is zero"
