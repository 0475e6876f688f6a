"""Which panorama a decision node acts on: the newest one, once, unless it is stale, and only
when the odometry of its moment is in (the simulator publishes /odom and /panorama with one
stamp, but the two topics may arrive in either order).

Stale means older than max_age *and* overtaken by odometry: a robot streams odometry, so a
panorama with newer odometry than itself that is older than max_age is from a camera that
stopped, and the robot has moved since. The lock-step simulator publishes nothing between its
observation and the next goal (it re-publishes that observation, with its stamp): odometry no
newer than the panorama says the world has not moved since, so that panorama is decided on
however old it is (an instruction given minutes after the simulator's first panorama)."""

from rclpy.time import Time


def stamp_key(stamp) -> tuple[int, int]:
    return stamp.sec, stamp.nanosec


class PanoramaGate:
    def __init__(self, node, odom_topic: str = "odom"):
        self.node = node
        self.odom_topic = odom_topic
        self.last_decided = None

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
        if max_age > 0 and age > max_age and odometry_time > panorama_time:
            self.node.get_logger().warning(f"dropping a stale panorama ({age:.1f} s old, odometry "
                                           "has moved on)", throttle_duration_sec=5.0)
            self.last_decided = key
            return None
        return key

    def decided(self, key):
        self.last_decided = key
