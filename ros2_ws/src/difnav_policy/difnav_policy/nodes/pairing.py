"""Which panorama a decision node acts on: the newest one, once, unless it is stale, and only
when the odometry of its moment is in (the simulator publishes /odom and /panorama with one
stamp, but the two topics may arrive in either order).

Stale means older than max_age *and* overtaken by odometry that has moved: a robot streams
odometry, so a panorama older than max_age whose robot has since moved (more than STILL_DISTANCE
or STILL_ANGLE, by the odometry observed at its stamp and now) is from a camera that stopped.
A robot that stood still since keeps its old panorama: a rotate-in-place capture that took
seconds to assemble on a loaded computer is still the view from where the robot stands, and
dropping it would leave the robot waiting for a capture that nothing asks for. The lock-step simulator publishes nothing between its
observation and the next goal (it re-publishes that observation, with its stamp): odometry no
newer than the panorama says the world has not moved since, so that panorama is decided on
however old it is (an instruction given minutes after the simulator's first panorama)."""

import math
from collections import deque

from rclpy.time import Time

from difnav_common.observation import pose_from_odometry

STILL_DISTANCE = 0.05  # [m] less motion than this since a panorama: it is still the robot's view
STILL_ANGLE = 0.05  # [rad]
HISTORY = 4096  # odometry poses kept to look up a panorama's moment (80 s at 50 Hz)


def stamp_key(stamp) -> tuple[int, int]:
    return stamp.sec, stamp.nanosec


class PanoramaGate:
    def __init__(self, node, odom_topic: str = "odom"):
        self.node = node
        self.odom_topic = odom_topic
        self.last_decided = None
        self.poses = deque(maxlen=HISTORY)  # (stamp ns, x, y, yaw), in arrival order

    def observe(self, odometry) -> None:
        """Every odometry message (its pose at its stamp), for moved_since()."""
        try:
            x, y, _, yaw = pose_from_odometry(odometry)
        except (ValueError, AttributeError):
            return
        self.poses.append((Time.from_msg(odometry.header.stamp).nanoseconds, x, y, yaw))

    def moved_since(self, t_ns: int) -> bool:
        """Whether the robot moved between t_ns and its newest odometry; True when no pose from
        t_ns or before is kept (nothing says it stood still)."""
        then = next((p for p in reversed(self.poses) if p[0] <= t_ns), None)
        if then is None:
            return True
        now = self.poses[-1]
        turned = abs(math.remainder(now[3] - then[3], 2.0 * math.pi))
        return math.hypot(now[1] - then[1], now[2] - then[2]) > STILL_DISTANCE or turned > STILL_ANGLE

    def reset(self):
        self.last_decided = None

    def ready(self, stamp, odometry, max_age: float):
        """The panorama's key when a decision on it may be taken now, else None (a stale one is
        marked decided, so it is dropped rather than retried)."""
        key = stamp_key(stamp)
        if key == self.last_decided:
            return None
        if odometry is None:
            publishers = self.node.count_publishers(self.node.resolve_topic_name(self.odom_topic))
            self.node.get_logger().warning(
                f"no odometry yet on {self.node.resolve_topic_name(self.odom_topic)} "
                f"({publishers} publisher{'' if publishers == 1 else 's'}); waiting before deciding",
                throttle_duration_sec=5.0)
            return None
        panorama_time = Time.from_msg(stamp)
        odometry_time = Time.from_msg(odometry.header.stamp)
        if odometry_time < panorama_time:
            return None  # the pose of this panorama is not in yet; on_odometry decides again
        age = (self.node.get_clock().now() - panorama_time).nanoseconds / 1e9
        if max_age > 0 and age > max_age and odometry_time > panorama_time \
                and self.moved_since(panorama_time.nanoseconds):
            self.node.get_logger().warning(f"dropping a stale panorama ({age:.1f} s old, the robot "
                                           "has moved since)", throttle_duration_sec=5.0)
            self.last_decided = key
            return None
        return key

    def decided(self, key):
        self.last_decided = key
