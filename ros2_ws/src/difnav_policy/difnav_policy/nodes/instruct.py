"""`ros2 run difnav_policy instruct "TEXT"`: publish one instruction on /instruction.

Waits for the navigator's subscription (by node name, --node; other readers such as
dagger_expert may be discovered first and must not satisfy the wait), publishes once, and exits
when every subscriber has acknowledged it (reliable QoS), or after a timeout with a message and a
non-zero exit status.

When a simulator node runs (--simulator), it reads the instruction too: an instruction that is
not its episode's own gets a free episode (no goal, not scored). So instruct also waits, briefly,
for the simulator's subscription; without it the simulator would score the path against its own
episode's goal. On a robot (no simulator) this costs SIMULATOR_DISCOVERY_S; `--simulator ''`
skips it.
"""

import argparse
import sys

import rclpy
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import QoSDurabilityPolicy, QoSProfile, QoSReliabilityPolicy
from std_msgs.msg import String

# After the navigator matched: how long to look for a simulator node, and how long to wait for
# its /instruction subscription. Discovery of another participant can lag the navigator's by
# seconds on a loaded machine (a missed initial announcement is repeated only periodically), and
# an instruction published before the simulator matched is lost to it (volatile).
SIMULATOR_DISCOVERY_S = 3.0
SIMULATOR_WAIT_S = 3.0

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
    parser.add_argument("--simulator", default="simulator",
                        help="when a node of this name runs, wait (a few seconds at most) for its "
                        "subscription too, so that it serves a free episode for the instruction "
                        "(default simulator; '' = do not wait)")
    return parser.parse_args(argv)


def wait_for_simulator(node, name: str, topic: str, subscribed) -> None:
    """Until the simulator node `name` subscribes, if it runs (bounded; a note when it does not)."""
    began = node.get_clock().now()

    def elapsed() -> float:
        return (node.get_clock().now() - began).nanoseconds / 1e9

    def running() -> bool:
        return any(n == name for n, _ in node.get_node_names_and_namespaces())

    while not subscribed(name):
        if not running() and elapsed() > SIMULATOR_DISCOVERY_S:
            return  # no simulator: a robot
        if elapsed() > SIMULATOR_DISCOVERY_S + SIMULATOR_WAIT_S:
            print(f"instruct: the {name} node does not read {topic} "
                  "(no episode started yet, or free_episodes false): it scores the path against "
                  "its own episode's goal, not against this instruction", file=sys.stderr)
            return
        rclpy.spin_once(node, timeout_sec=0.05)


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

        def subscribed(name: str) -> bool:
            return any(info.node_name == name for info in node.get_subscriptions_info_by_topic(topic))

        def matched() -> bool:
            if publisher.get_subscription_count() == 0:
                return False
            return not args.node or subscribed(args.node)

        while not matched():
            if node.get_clock().now() > deadline:
                who = f"node '{args.node}'" if args.node else "subscriber"
                print(f"instruct: no {who} on {topic} after {args.timeout:.1f} s; "
                      "is the navigator running (same ROS_DOMAIN_ID)? --node names another reader",
                      file=sys.stderr)
                return 1
            rclpy.spin_once(node, timeout_sec=0.05)
        if args.simulator and args.simulator != args.node:
            wait_for_simulator(node, args.simulator, topic, subscribed)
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
