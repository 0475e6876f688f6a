"""PanoramaGate: each panorama once (a re-published one, the same stamp, is a repeat), only with
the odometry of its moment, and stale only when odometry has moved on past it and the robot has
moved since."""

import math
from types import SimpleNamespace as NS

from builtin_interfaces.msg import Time as TimeMsg
from rclpy.clock_type import ClockType
from rclpy.time import Time

from difnav_policy.nodes.pairing import PanoramaGate

S = 1_000_000_000


def stamp(ns):
    return TimeMsg(sec=ns // S, nanosec=ns % S)


def odometry(ns, x=0.0, yaw=0.0):
    orientation = NS(x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))
    return NS(header=NS(stamp=stamp(ns)),
              pose=NS(pose=NS(position=NS(x=x, y=0.0, z=0.0), orientation=orientation)))


class FakeNode:
    def __init__(self):
        self.now_ns = 100 * S
        self.lines = []

    def get_clock(self):
        return NS(now=lambda: Time(nanoseconds=self.now_ns, clock_type=ClockType.ROS_TIME))

    def get_logger(self):
        return NS(warning=lambda text, **_: self.lines.append(text))

    def resolve_topic_name(self, name):
        return "/" + name

    def count_publishers(self, topic):
        return 0


def test_each_panorama_once_with_its_odometry():
    node = FakeNode()
    gate = PanoramaGate(node)
    assert gate.ready(stamp(99 * S), None, 30.0) is None
    assert "no odometry yet on /odom (0 publishers)" in node.lines[-1]
    assert gate.ready(stamp(99 * S), odometry(98 * S), 30.0) is None  # its pose is not in yet
    key = gate.ready(stamp(99 * S), odometry(99 * S), 30.0)
    assert key == (99, 0)
    gate.decided(key)
    assert gate.ready(stamp(99 * S), odometry(99 * S), 30.0) is None  # re-published: a repeat
    assert gate.ready(stamp(99 * S + 1), odometry(99 * S + 1), 30.0) == (99, 1)


def test_an_old_panorama_is_stale_only_when_odometry_moved_on():
    node = FakeNode()
    node.now_ns = 200 * S
    gate = PanoramaGate(node)
    # The lock-step simulator: odometry of the panorama's moment and nothing since (an
    # instruction 100 s after the episode's first panorama): decided on.
    assert gate.ready(stamp(100 * S), odometry(100 * S), 30.0) == (100, 0)
    # A robot whose camera stopped while odometry streams on and the robot drives: dropped, once.
    gate.observe(odometry(101 * S, x=0.0))
    gate.observe(odometry(199 * S, x=1.0))
    assert gate.ready(stamp(101 * S), odometry(199 * S, x=1.0), 30.0) is None
    assert "stale" in node.lines[-1]
    assert gate.last_decided == (101, 0)
    # A fresh one with the newer odometry is decided on; max_age 0 disables the check.
    assert gate.ready(stamp(190 * S), odometry(199 * S), 30.0) == (190, 0)
    assert gate.ready(stamp(102 * S), odometry(199 * S), 0.0) == (102, 0)


def test_an_old_panorama_of_a_robot_that_stood_still_is_decided_on():
    """Rotate-in-place: the turn's panorama took seconds to assemble on a loaded computer while
    the robot stood still after the turn; it is the view from where the robot is."""
    node = FakeNode()
    node.now_ns = 110 * S
    gate = PanoramaGate(node)
    for t in range(100, 111):
        gate.observe(odometry(t * S, x=2.0, yaw=0.5 + 0.001 * t))
    assert gate.ready(stamp(104 * S), odometry(110 * S, x=2.0), 2.0) == (104, 0)
    assert not node.lines
    # turned in place since (no translation): moved
    gate.observe(odometry(111 * S, x=2.0, yaw=1.5))
    node.now_ns = 111 * S
    assert gate.ready(stamp(105 * S), odometry(111 * S, x=2.0, yaw=1.5), 2.0) is None
    assert "stale" in node.lines[-1] and "moved since" in node.lines[-1]
    # no odometry kept from the panorama's moment: nothing says the robot stood still
    fresh = PanoramaGate(node)
    fresh.observe(odometry(111 * S, x=2.0))
    assert fresh.ready(stamp(50 * S), odometry(111 * S, x=2.0), 2.0) is None
    # a malformed odometry message is not kept (the node reports it elsewhere)
    fresh.observe(NS(header=NS(stamp=stamp(112 * S)), pose=None))
    assert len(fresh.poses) == 1
