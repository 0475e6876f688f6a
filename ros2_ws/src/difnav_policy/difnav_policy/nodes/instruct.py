"""`ros2 run difnav_policy instruct "TEXT"`: publish one instruction on /instruction.

Waits for a subscriber (the navigator), publishes once, and exits when every subscriber has
acknowledged it (reliable QoS), or after a timeout with a message and a non-zero exit status.
"""

import argparse
import sys

import rclpy
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import QoSDurabilityPolicy, QoSProfile, QoSReliabilityPolicy
from std_msgs.msg import String

INSTRUCTION_QOS = QoSProfile(
    depth=1,
    reliability=QoSReliabilityPolicy.RELIABLE,
    durability=QoSDurabilityPolicy.VOLATILE,
)


def parse_args(argv):
    parser = argparse.ArgumentParser(
        prog="ros2 run difnav_policy instruct",
        description="Publish one natural-language instruction on /instruction (remappable) and "
        "exit once a subscriber received it.",
    )
    parser.add_argument("text", help="the instruction, e.g. \"walk to the kitchen\"")
    parser.add_argument("--timeout", type=float, default=10.0,
                        help="seconds to wait for a subscriber and its acknowledgement (default 10)")
    return parser.parse_args(argv)


def main(argv=None):
    argv = sys.argv if argv is None else argv
    ros_args = rclpy.utilities.remove_ros_args(argv)[1:]
    args = parse_args(ros_args)
    if not args.text.strip():
        print("instruct: the instruction is empty; nothing published", file=sys.stderr)
        return 2
    rclpy.init(args=argv)
    node = Node("instruct")
    try:
        publisher = node.create_publisher(String, "instruction", INSTRUCTION_QOS)
        topic = publisher.topic_name
        deadline = node.get_clock().now() + Duration(seconds=args.timeout)
        while publisher.get_subscription_count() == 0:
            if node.get_clock().now() > deadline:
                print(f"instruct: no subscriber on {topic} after {args.timeout:.1f} s; "
                      "is the navigator running (same ROS_DOMAIN_ID)?", file=sys.stderr)
                return 1
            rclpy.spin_once(node, timeout_sec=0.05)
        publisher.publish(String(data=args.text))
        remaining = (deadline - node.get_clock().now()).nanoseconds / 1e9
        if not publisher.wait_for_all_acked(Duration(seconds=max(remaining, 1.0))):
            print(f"instruct: published on {topic} but not acknowledged within the timeout",
                  file=sys.stderr)
            return 1
        node.get_logger().info(f"instruction published on {topic}: {args.text!r}")
        return 0
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    sys.exit(main())
