"""Publishes the seeded panorama and odometry of helpers.observation on /panorama and /odom
(reliable, so that the test sees every message) until it is stopped."""

import sys
from pathlib import Path

import rclpy
from rclpy.node import Node

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from helpers.observation import odometry_message, panorama_message  # noqa: E402


def main():
    seed = int(sys.argv[1])
    rclpy.init()
    node = Node("observation_publisher")
    from difnav_msgs.msg import Panorama
    from nav_msgs.msg import Odometry

    panorama_pub = node.create_publisher(Panorama, "panorama", 1)
    odom_pub = node.create_publisher(Odometry, "odom", 1)
    panorama, odom = panorama_message(seed), odometry_message(seed)

    def publish():
        panorama_pub.publish(panorama)
        odom_pub.publish(odom)

    node.create_timer(0.2, publish)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, rclpy.executors.ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
