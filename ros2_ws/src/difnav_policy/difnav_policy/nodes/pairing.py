"""Which panorama a decision node acts on: the newest one, once, unless it is stale, and only
when the odometry of its moment is in (the simulator publishes /odom and /panorama with one
stamp, but the two topics may arrive in either order)."""

from rclpy.time import Time


class PanoramaGate:
    def __init__(self, node):
        self.node = node
        self.last_decided = None

    def reset(self):
        self.last_decided = None

    def ready(self, stamp, odometry, max_age: float):
        """The panorama's key when a decision on it may be taken now, else None (a stale one is
        marked decided, so it is dropped rather than retried)."""
        key = (stamp.sec, stamp.nanosec)
        if key == self.last_decided:
            return None
        age = (self.node.get_clock().now() - Time.from_msg(stamp)).nanoseconds / 1e9
        if max_age > 0 and age > max_age:
            self.node.get_logger().warning(f"dropping a stale panorama ({age:.1f} s old)",
                                           throttle_duration_sec=5.0)
            self.last_decided = key
            return None
        if odometry is None:
            self.node.get_logger().warning("no odometry yet; waiting before deciding",
                                           throttle_duration_sec=5.0)
            return None
        if Time.from_msg(odometry.header.stamp) < Time.from_msg(stamp):
            return None  # the pose of this panorama is not in yet; on_odometry decides again
        return key

    def decided(self, key):
        self.last_decided = key
