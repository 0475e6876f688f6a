"""The lock-step simulator's re-publication of its current observation.

The simulator publishes one observation (/odom + /panorama, one header stamp) per executed goal
and then waits. A reader that matched after that (a navigator started later) with a volatile
subscription, which is the navigator's default since it matches every publisher, would never get
it, and a best-effort reader that lost it would wait forever. So while an episode runs and the
simulator waits for the next goal, it publishes the same two messages again, the same stamp,
every republish_period seconds: readers take a panorama whose stamp they have seen as a repeat
(the navigator decides on each stamp once, dagger_expert records each once), and a late reader
gets the episode's current observation. The first re-publication comes republish_period after
the observation, so a navigator that answers in time never sees one. Robot mode (continuous
streams) has nothing to re-publish.
"""

import time

from rcl_interfaces.msg import ParameterDescriptor

DEFAULT_PERIOD_S = 1.0


class ObservationRepeater:
    def __init__(self, node):
        """node: the simulator node (running: whether an episode runs; odom_pub, panorama_pub:
        the publishers; robot: set in robot mode)."""
        node.declare_parameter("republish_period", DEFAULT_PERIOD_S, ParameterDescriptor(
            description="lock-step: while waiting for the next goal, re-publish the current "
                        "/odom and /panorama (same stamp) every this many seconds, so that a "
                        "reader that joined late or lost them gets them; 0 disables"))
        self.node = node
        self.period = float(node.get_parameter("republish_period").value)
        if self.period < 0:
            raise ValueError(f"parameter 'republish_period' must be >= 0, got {self.period}")
        self.odometry = self.panorama = None
        self.published_at = 0.0
        self.count = 0
        if self.period > 0:
            node.create_timer(min(self.period / 4.0, 0.25), self.tick)

    def published(self, odometry, panorama) -> None:
        """The observation just published: the one to repeat until the next."""
        self.odometry, self.panorama = odometry, panorama
        self.published_at = time.monotonic()

    def tick(self) -> None:
        if self.panorama is None or not getattr(self.node, "running", False) \
                or getattr(self.node, "robot", None) is not None:
            return
        if time.monotonic() - self.published_at < self.period:
            return
        self.node.odom_pub.publish(self.odometry)
        self.node.panorama_pub.publish(self.panorama)
        self.published_at = time.monotonic()
        self.count += 1
