"""`ros2 run difnav_policy dagger_expert`: DAgger's expert in the loop, and the episode recorder.

Wiring (README.md, "Training"): the navigator's outputs are remapped to /policy/waypoint_goal
and /policy/stop. For every policy decision this node asks /oracle_waypoint for the expert label,
lets difnav_policy.dagger.mixing choose (the expert with probability alpha), publishes the
executed action on /waypoint_goal or /stop, and records the whole episode (observations,
instruction, episode info, policy decision, expert label, executed action, result) as one
rosbag2 bag. The logic is difnav_policy.dagger.expert; this node is its ROS adapter.
"""

import sys

from geometry_msgs.msg import Point, PoseStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from rclpy.serialization import deserialize_message, serialize_message
from std_msgs.msg import String

from difnav_msgs.msg import DaggerDecision, EpisodeInfo, EpisodeResult, Panorama, StopDecision
from difnav_msgs.srv import OracleWaypoint
from difnav_policy.dagger.expert import (LIVE_SETTINGS, DaggerExpert, DecisionOutput,
                                         ExpertSettings, OracleReply, StopOutput,
                                         default_bag_dir, stamp_ns)
from difnav_policy.dagger.mixing import Action
from difnav_common.signals import run_node
from difnav_common.qos import COMMAND_QOS, EPISODE_QOS, ODOM_QOS, PANORAMA_QOS


def parameters():
    """(name, default, description) of every parameter, in declaration order."""
    return (
        ("alpha", 1.0, "probability of executing the expert's action at a decision (1: "
                       "demonstrations, 0: pure policy rollouts with expert labels)"),
        ("oracle_radius", 0.5, "radius of the oracle's waypoint = waypoint spacing of the data "
                               "[m]"),
        ("oracle_timeout", 5.0, "seconds to wait for /oracle_waypoint before the label is marked "
                                "missing"),
        ("bag_dir", default_bag_dir(), "directory receiving one bag per episode"),
        ("storage", "mcap", "rosbag2 storage: mcap or sqlite3"),
        ("seed", 0, "seed of the alpha draws"),
        ("expert_only", False, "act on every new panorama without a policy (no navigator running); "
                               "needs alpha 1. This is how the first demonstrations are recorded "
                               "before any checkpoint exists"),
        ("watchdog", 30.0, "seconds without a panorama after an executed goal before the episode "
                           "is considered lost (simulator died): the bag is closed"),
    )


def point(xyz) -> Point:
    return Point(x=xyz[0], y=xyz[1], z=xyz[2])


def oracle_reply(response) -> OracleReply:
    if response is None or not response.success:
        why = response.message if response is not None else "no response"
        return OracleReply(None, failure=why)
    w = response.waypoint
    return OracleReply(Action((w.x, w.y, w.z), bool(response.stop)), response.geodesic_distance)


class DaggerExpertNode(Node):
    """The ExpertPort of a DaggerExpert: messages in, messages and oracle requests out."""

    def __init__(self):
        super().__init__("dagger_expert")
        for name, default, text in parameters():
            self.declare_parameter(name, default, ParameterDescriptor(description=text))
        settings = ExpertSettings(**{name: self.get_parameter(name).value
                                     for name, _, _ in parameters()})
        self.core = DaggerExpert(settings, self, self.get_logger(), serialize_message)
        self.add_post_set_parameters_callback(lambda params: [
            setattr(settings, p.name, p.value) for p in params if p.name in LIVE_SETTINGS])

        self.outputs = {
            "/waypoint_goal": self.create_publisher(PoseStamped, "waypoint_goal", COMMAND_QOS),
            "/stop": self.create_publisher(StopDecision, "stop", COMMAND_QOS),
            "/dagger/decision": self.create_publisher(DaggerDecision, "dagger/decision",
                                                      COMMAND_QOS)}
        self.oracle = self.create_client(OracleWaypoint, "oracle_waypoint")
        core = self.core
        self.create_subscription(EpisodeInfo, "episode", core.on_episode, EPISODE_QOS)
        self.create_subscription(EpisodeResult, "episode_result", core.on_result, COMMAND_QOS)
        self.create_subscription(Panorama, "panorama", self.on_panorama, PANORAMA_QOS, raw=True)
        self.create_subscription(Odometry, "odom", core.on_odometry, ODOM_QOS)
        self.create_subscription(String, "instruction", core.on_instruction, COMMAND_QOS)
        self.create_subscription(PoseStamped, "policy/waypoint_goal", core.on_policy_goal,
                                 COMMAND_QOS)
        self.create_subscription(StopDecision, "policy/stop", core.on_policy_stop, COMMAND_QOS)
        self.create_timer(1.0, core.check_watchdog)
        self.get_logger().info(f"alpha {core.mixer.alpha}, bags -> {core.bag_dir} "
                               f"({settings.storage})")

    def on_panorama(self, data: bytes):
        self.core.on_panorama(data, stamp_ns(deserialize_message(data, Panorama).header))

    # ------------------------------------------------------------------------------ ExpertPort
    def now(self):
        return self.get_clock().now().to_msg()

    def oracle_ready(self) -> bool:
        return self.oracle.service_is_ready()

    def ask_oracle(self, pose, radius, reply):
        request = OracleWaypoint.Request(radius=radius)
        request.pose = pose
        future = self.oracle.call_async(request)
        future.add_done_callback(lambda f: reply(oracle_reply(f.result())))

    def call_later(self, seconds, callback):
        timer = self.create_timer(seconds, callback)
        return lambda: self.destroy_timer(timer)

    def publish(self, topic, message):
        self.outputs[topic].publish(message)

    def message(self, out):
        if isinstance(out, DecisionOutput):
            executed = out.mixed.executed
            msg = DaggerDecision(step=out.step, policy_stop=out.policy.stop,
                                 policy_predicted_distance=out.policy_predicted_distance,
                                 label_valid=out.mixed.label_valid,
                                 expert_executed=out.mixed.expert_executed,
                                 executed_stop=executed.stop, agent_pose=out.agent_pose,
                                 policy_waypoint=point(out.policy.waypoint),
                                 executed_waypoint=point(executed.waypoint))
            if out.expert is not None:
                msg.expert_waypoint, msg.expert_stop = point(out.expert.waypoint), out.expert.stop
                msg.expert_geodesic_distance = out.expert_geodesic_distance
        elif isinstance(out, StopOutput):
            msg = StopDecision(stop=True, predicted_distance=out.predicted_distance,
                               threshold=out.threshold)
        else:
            msg = PoseStamped()
            msg.pose.position = point(out.waypoint)
            o = msg.pose.orientation
            o.x, o.y, o.z, o.w = out.orientation
        msg.header.stamp, msg.header.frame_id = out.stamp, out.frame_id
        return msg


def main(argv=None):
    return run_node(DaggerExpertNode, "dagger_expert", (ValueError, OSError),
                    on_exit=lambda node: node.core.close_bag("shutdown"))


if __name__ == "__main__":
    sys.exit(main())
