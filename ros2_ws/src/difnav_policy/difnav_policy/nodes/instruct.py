"""`ros2 run difnav_policy instruct "TEXT"`: publish one instruction on /instruction.

Waits for the navigator's subscription (by node name, --node; other readers such as
dagger_expert may be discovered first and must not satisfy the wait), publishes once, and exits
when every subscriber has acknowledged it (reliable QoS), or after a timeout with a message and a
non-zero exit status.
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
    parser.add_argument("--node", default="navigator",
                        help="wait until this node subscribes (default navigator; '' = any subscriber)")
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
        def matched() -> bool:
            if publisher.get_subscription_count() == 0:
                return False
            if not args.node:
                return True
            return any(info.node_name == args.node for info in node.get_subscriptions_info_by_topic(topic))

        while not matched():
            if node.get_clock().now() > deadline:
                who = f"node '{args.node}'" if args.node else "subscriber"
                print(f"instruct: no {who} on {topic} after {args.timeout:.1f} s; "
                      "is the navigator running (same ROS_DOMAIN_ID)? --node names another reader",
                      file=sys.stderr)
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
