"""The waypoint_follower node in this process (own rclpy context, own namespace so that nothing
else on the machine's ROS graph talks to it): odometry + a goal give a /cmd_vel toward the goal,
a stop gives zero; goals in another frame and NaN goals are rejected with zero; under sim time a
/clock going backwards resets it; its parameter file states the declared defaults."""

import math
import os
import time
from pathlib import Path

import pytest
import yaml

rclpy = pytest.importorskip("rclpy")

from geometry_msgs.msg import PoseStamped, Twist  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import QoSProfile, QoSReliabilityPolicy  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402

from difnav_msgs.msg import StopDecision  # noqa: E402
from difnav_policy.nodes.waypoint_follower_node import WaypointFollowerNode  # noqa: E402

PARAMS_FILE = Path(__file__).resolve().parents[1] / "config" / "waypoint_follower.yaml"
RELIABLE = QoSProfile(depth=10, reliability=QoSReliabilityPolicy.RELIABLE)


class Graph:
    """A follower and a probe node (robot odometry at 20 Hz, goals, stops, /cmd_vel) in one
    private context and namespace."""

    def __init__(self, args=(), **follower_options):
        self.ns = f"/wf_test_{os.getpid()}_{time.monotonic_ns() % 10**9}"
        self.context = rclpy.Context()
        rclpy.init(args=["--ros-args", *args], context=self.context)
        self.follower = WaypointFollowerNode(namespace=self.ns, context=self.context,
                                             **follower_options)
        self.probe = Node("probe", namespace=self.ns, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.follower)
        self.executor.add_node(self.probe)
        self.commands = []
        self.probe.create_subscription(Twist, "cmd_vel", self.commands.append, RELIABLE)
        self.goals = self.probe.create_publisher(PoseStamped, "waypoint_goal", RELIABLE)
        self.stops = self.probe.create_publisher(StopDecision, "stop", RELIABLE)
        # a robot's reliable odometry: the follower's best-effort reader matches it
        self.odom = self.probe.create_publisher(Odometry, "odom", RELIABLE)
        self.pose = (1.0, 2.0, 0.0)
        self.odom_frame = "odom"
        self.probe.create_timer(0.05, self.publish_odometry)

    def publish_odometry(self):
        msg = Odometry(child_frame_id="base_link")
        msg.header.stamp = self.probe.get_clock().now().to_msg()
        msg.header.frame_id = self.odom_frame
        msg.pose.pose.position.x, msg.pose.pose.position.y = self.pose[0], self.pose[1]
        msg.pose.pose.orientation.z = math.sin(self.pose[2] / 2)
        msg.pose.pose.orientation.w = math.cos(self.pose[2] / 2)
        self.odom.publish(msg)

    def goal(self, x, y, frame="odom"):
        msg = PoseStamped()
        msg.header.stamp = self.probe.get_clock().now().to_msg()
        msg.header.frame_id = frame
        msg.pose.position.x, msg.pose.position.y = x, y
        msg.pose.orientation.w = 1.0
        self.goals.publish(msg)

    def stop(self):
        self.stops.publish(StopDecision(stop=True))

    def spin_until(self, predicate, timeout=10.0):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if predicate():
                return True
            self.executor.spin_once(timeout_sec=0.02)
        return predicate()

    def spin_for(self, seconds):
        self.spin_until(lambda: False, seconds)

    def close(self):
        self.executor.shutdown()
        self.follower.destroy_node()
        self.probe.destroy_node()
        rclpy.try_shutdown(context=self.context)


@pytest.fixture
def graph():
    g = Graph()
    yield g
    g.close()


def moving(twist):
    return twist.linear.x != 0.0 or twist.angular.z != 0.0


def test_odometry_and_a_goal_drive_toward_it_and_a_stop_zeroes(graph):
    # idle: zero commands at the control rate
    assert graph.spin_until(lambda: len(graph.commands) >= 3), "no /cmd_vel while idle"
    assert not any(moving(c) for c in graph.commands)
    assert graph.spin_until(lambda: graph.goals.get_subscription_count() > 0
                            and graph.stops.get_subscription_count() > 0)

    graph.goal(3.0, 2.0)  # 2 m straight ahead of (1, 2) facing +x
    assert graph.spin_until(lambda: graph.commands[-1].linear.x > 0.1), graph.commands[-5:]
    last = graph.commands[-1]
    assert last.linear.x <= 0.5 and abs(last.angular.z) < 1e-6
    speeds = [c.linear.x for c in graph.commands]
    assert all(b - a <= 0.5 * 0.05 + 1e-6 for a, b in zip(speeds, speeds[1:])), "ramped"

    graph.stop()
    assert graph.spin_until(lambda: not moving(graph.commands[-1]))
    count = len(graph.commands)
    graph.spin_for(0.5)  # the goal is cleared: zero until the next goal
    assert len(graph.commands) > count and not any(moving(c) for c in graph.commands[count:])
    assert graph.follower.follower.goal is None

    # a goal behind: turn in place
    graph.goal(-1.0, 2.5)
    assert graph.spin_until(lambda: graph.commands[-1].angular.z > 0.2)
    assert graph.commands[-1].linear.x == 0.0


def test_a_goal_in_another_frame_or_with_nan_is_rejected_with_zero(graph):
    assert graph.spin_until(lambda: graph.goals.get_subscription_count() > 0
                            and graph.follower.odom_frame == "odom")
    graph.goal(3.0, 2.0)
    assert graph.spin_until(lambda: moving(graph.commands[-1]))
    graph.goal(3.0, 2.0, frame="map")
    assert graph.spin_until(lambda: graph.follower.follower.goal is None)
    count = len(graph.commands)
    graph.spin_for(0.3)
    assert not any(moving(c) for c in graph.commands[count:])

    graph.goal(3.0, 2.0)
    assert graph.spin_until(lambda: moving(graph.commands[-1]))
    graph.goal(float("nan"), 2.0)
    assert graph.spin_until(lambda: graph.follower.follower.goal is None)
    count = len(graph.commands)
    graph.spin_for(0.3)
    assert not any(moving(c) for c in graph.commands[count:])
    # the node lives on: the next valid goal is followed
    graph.goal(3.0, 2.0)
    assert graph.spin_until(lambda: moving(graph.commands[-1]))


def test_nan_or_stopped_odometry_is_zero(graph):
    assert graph.spin_until(lambda: graph.goals.get_subscription_count() > 0
                            and graph.follower.odom_frame == "odom")
    graph.goal(3.0, 2.0)
    assert graph.spin_until(lambda: moving(graph.commands[-1]))
    graph.pose = (float("nan"), 2.0, 0.0)
    assert graph.spin_until(lambda: graph.follower.follower.pose is None)
    count = len(graph.commands)
    graph.spin_for(0.3)
    assert not any(moving(c) for c in graph.commands[count:])
    graph.pose = (1.0, 2.0, 0.0)
    assert graph.spin_until(lambda: moving(graph.commands[-1]))


def test_under_sim_time_a_clock_going_backwards_resets_the_controller():
    # /clock remapped into the namespace: no other process's clock reaches this test
    ns_clock = f"/wf_clock_{os.getpid()}"
    g = Graph(args=["-r", f"/clock:={ns_clock}"],
              parameter_overrides=[Parameter("use_sim_time", Parameter.Type.BOOL, True)])
    try:
        clock = g.probe.create_publisher(Clock, ns_clock, RELIABLE)
        sim = {"t": 100.0}

        def tick():
            sim["t"] += 0.05
            msg = Clock()
            msg.clock.sec = int(sim["t"])
            msg.clock.nanosec = int((sim["t"] % 1.0) * 1e9)
            clock.publish(msg)

        g.probe.create_timer(0.05, tick, clock=rclpy.clock.Clock(
            clock_type=rclpy.clock.ClockType.STEADY_TIME))
        assert g.spin_until(lambda: g.follower.now() > 99.0
                            and g.goals.get_subscription_count() > 0)
        g.goal(3.0, 2.0)
        assert g.spin_until(lambda: g.commands and moving(g.commands[-1]))
        sim["t"] = 5.0  # the simulator restarted
        assert g.spin_until(lambda: g.follower.last_mode == "clock_reset" or
                            (g.follower.follower.goal is None and g.follower.now() < 50.0))
        assert g.follower.follower.goal is None
        count = len(g.commands)
        g.spin_for(0.3)
        assert not any(moving(c) for c in g.commands[count:])
        g.goal(3.0, 2.0)  # a goal of the new timeline is followed
        assert g.spin_until(lambda: moving(g.commands[-1]))
    finally:
        g.close()


def test_bad_parameters_are_startup_errors():
    context = rclpy.Context()
    rclpy.init(args=[], context=context)
    try:
        for name, value in (("max_linear_velocity", -1.0), ("control_rate", 0.0),
                            ("goal_tolerance", "far")):
            kind = Parameter.Type.STRING if isinstance(value, str) else Parameter.Type.DOUBLE
            with pytest.raises(ValueError, match=name):
                WaypointFollowerNode(context=context,
                                     parameter_overrides=[Parameter(name, kind, value)])
    finally:
        rclpy.try_shutdown(context=context)


def test_the_params_file_states_the_declared_defaults_and_is_applied(tmp_path):
    shipped = yaml.safe_load(PARAMS_FILE.read_text())["waypoint_follower"]["ros__parameters"]
    changed = dict(shipped, max_linear_velocity=0.8, goal_timeout=3.0)
    params_file = tmp_path / "waypoint_follower.yaml"
    params_file.write_text(yaml.safe_dump({"waypoint_follower": {"ros__parameters": changed}}))
    context = rclpy.Context()
    rclpy.init(args=["--ros-args", "--params-file", str(params_file)], context=context)
    try:
        node = WaypointFollowerNode(context=context)
        assert node.config.max_linear_velocity == 0.8 and node.config.goal_timeout == 3.0
        declared = set(node.list_parameters([], 0).names) - {"use_sim_time",
                                                             "start_type_description_service"}
        assert declared == set(shipped), "the file names every parameter, and only those"
        for key, value in shipped.items():
            assert node.describe_parameter(key).description, key
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
    context = rclpy.Context()
    rclpy.init(args=[], context=context)
    try:
        node = WaypointFollowerNode(context=context)
        for key, value in shipped.items():
            assert node.get_parameter(key).value == pytest.approx(value), key
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
