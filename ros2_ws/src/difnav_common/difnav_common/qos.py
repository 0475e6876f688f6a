"""QoS profiles of the DifNav streams, chosen per stream: the one home for the simulator and
the policy nodes (difnav_common.qos re-exports them), and the readers' QoS parameters.

Publishers of panoramas and odometry (the simulator's): reliable, transient local, keep the
newest only. Readers (the navigator and the baselines, by default): best effort and volatile,
keep one, which is the one combination every publisher matches: reliable or best-effort,
volatile or transient-local (a diff-drive controller's odometry is reliable and volatile, a
camera driver's often best effort). A volatile reader gets nothing published before it matched,
so the lock-step simulator re-publishes its current observation while it waits for a goal
(parameter republish_period), and a navigator started after it still gets the episode's first
panorama; the readers drop a re-published panorama (the same header stamp) as a repeat.
Readers keep one sample, not rclpy's sensor-data depth 5: with depth 5 a navigator slower than
the camera worked through a queue of up to 4 older panoramas (measured: 6 stale decisions after
a 30 Hz stream ended, `python -m difnav_policy.graph.bench flood --sensor-qos`).
`sensor_reliability:=reliable` (lost fragments repaired, reliable publishers only) and
`sensor_durability:=transient_local` (the last sample on a late join, transient-local publishers
only) are the alternatives; a publisher such a reader cannot match is reported in one log line
naming the parameter that fixes it (incompatible_qos_callbacks).
"""

from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.qos import (QoSDurabilityPolicy, QoSHistoryPolicy, QoSPolicyKind, QoSProfile,
                       QoSReliabilityPolicy)

PANORAMA_QOS = QoSProfile(depth=1, history=QoSHistoryPolicy.KEEP_LAST,
                          reliability=QoSReliabilityPolicy.RELIABLE,
                          durability=QoSDurabilityPolicy.TRANSIENT_LOCAL)
PANORAMA_SENSOR_QOS = QoSProfile(depth=1, history=QoSHistoryPolicy.KEEP_LAST,
                                 reliability=QoSReliabilityPolicy.BEST_EFFORT,
                                 durability=QoSDurabilityPolicy.VOLATILE)
ODOM_QOS = QoSProfile(depth=1, history=QoSHistoryPolicy.KEEP_LAST,
                      reliability=QoSReliabilityPolicy.RELIABLE,
                      durability=QoSDurabilityPolicy.TRANSIENT_LOCAL)
ODOM_SENSOR_QOS = QoSProfile(depth=1, history=QoSHistoryPolicy.KEEP_LAST,
                             reliability=QoSReliabilityPolicy.BEST_EFFORT,
                             durability=QoSDurabilityPolicy.VOLATILE)
COMMAND_QOS = QoSProfile(depth=10, reliability=QoSReliabilityPolicy.RELIABLE)
# Episode results and a node's status figures (the assembler's coverage): the newest, latched.
EPISODE_QOS = QoSProfile(depth=1, reliability=QoSReliabilityPolicy.RELIABLE,
                         durability=QoSDurabilityPolicy.TRANSIENT_LOCAL)
STATUS_QOS = EPISODE_QOS

# Robot streams. Camera images and CameraInfo are read best effort and volatile (matches every
# driver) with depth 5, so that the assembler's stamp synchroniser can pair the views of one
# moment; the robot-mode simulator publishes them (and odometry) reliable and volatile, as
# drivers and diff-drive controllers do. /waypoint_goal for a follower: reliable, volatile, keep
# the newest. cmd_vel: the follower publishes reliable (matches every subscriber), the simulator
# reads best effort (matches every publisher), the newest only.
CAMERA_QOS = QoSProfile(depth=5, history=QoSHistoryPolicy.KEEP_LAST,
                        reliability=QoSReliabilityPolicy.BEST_EFFORT,
                        durability=QoSDurabilityPolicy.VOLATILE)
ROBOT_SENSOR_QOS = QoSProfile(depth=1, history=QoSHistoryPolicy.KEEP_LAST,
                              reliability=QoSReliabilityPolicy.RELIABLE,
                              durability=QoSDurabilityPolicy.VOLATILE)
GOAL_QOS = ROBOT_SENSOR_QOS
CMD_VEL_PUBLISHER_QOS = ROBOT_SENSOR_QOS
CMD_VEL_READER_QOS = QoSProfile(depth=1, history=QoSHistoryPolicy.KEEP_LAST,
                                reliability=QoSReliabilityPolicy.BEST_EFFORT,
                                durability=QoSDurabilityPolicy.VOLATILE)

# The readers' parameters: value -> policy. The first of each is the default (matches everything).
SENSOR_RELIABILITY = {"best_effort": QoSReliabilityPolicy.BEST_EFFORT,
                      "reliable": QoSReliabilityPolicy.RELIABLE}
SENSOR_DURABILITY = {"volatile": QoSDurabilityPolicy.VOLATILE,
                     "transient_local": QoSDurabilityPolicy.TRANSIENT_LOCAL}
SENSOR_QOS_PARAMETERS = {
    "sensor_reliability": (
        "best_effort",
        "QoS reliability of the panorama and odometry subscriptions: best_effort (default: "
        "matches reliable and best-effort publishers) or reliable (lost fragments are repaired; "
        "matches reliable publishers only)"),
    "sensor_durability": (
        "volatile",
        "QoS durability of the panorama and odometry subscriptions: volatile (default: matches "
        "volatile and transient-local publishers; the simulator re-publishes for late joiners) "
        "or transient_local (the last sample on a late join; transient-local publishers only)"),
    "sensor_qos": (
        False,
        "true: best effort and volatile whatever sensor_reliability and sensor_durability say "
        "(kept for old command lines: the default matches every publisher already)"),
}


def sensor_reader_qos(reliability: str = "best_effort", durability: str = "volatile") -> QoSProfile:
    """The profile of a panorama or odometry reader (keep last 1); ValueError on an unknown name."""
    if reliability not in SENSOR_RELIABILITY:
        raise ValueError(f"parameter 'sensor_reliability' must be one of "
                         f"{', '.join(SENSOR_RELIABILITY)}, got {reliability!r}")
    if durability not in SENSOR_DURABILITY:
        raise ValueError(f"parameter 'sensor_durability' must be one of "
                         f"{', '.join(SENSOR_DURABILITY)}, got {durability!r}")
    return QoSProfile(depth=1, history=QoSHistoryPolicy.KEEP_LAST,
                      reliability=SENSOR_RELIABILITY[reliability],
                      durability=SENSOR_DURABILITY[durability])


def declare_sensor_qos(node, descriptor) -> QoSProfile:
    """Declare sensor_reliability, sensor_durability and sensor_qos on node (descriptor(text)
    makes a ParameterDescriptor) and return the reader profile they give."""
    for name, (default, text) in SENSOR_QOS_PARAMETERS.items():
        node.declare_parameter(name, default, descriptor(text))
    if node.get_parameter("sensor_qos").value:
        return sensor_reader_qos()
    return sensor_reader_qos(node.get_parameter("sensor_reliability").value,
                             node.get_parameter("sensor_durability").value)


def describe_qos(profile: QoSProfile) -> str:
    reliability = "reliable" if profile.reliability == QoSReliabilityPolicy.RELIABLE else "best effort"
    durability = ("transient local" if profile.durability == QoSDurabilityPolicy.TRANSIENT_LOCAL
                  else "volatile")
    return f"{reliability}, {durability}"


def incompatible_qos_message(node_name: str, topic: str, profile: QoSProfile, policy) -> str:
    """The one line saying that a publisher of topic cannot be matched, and what fixes it."""
    if policy == QoSPolicyKind.RELIABILITY:
        fix = (f"the publisher is best effort: start {node_name} with "
               "-p sensor_reliability:=best_effort (the default, which matches every publisher)")
    elif policy == QoSPolicyKind.DURABILITY:
        fix = (f"the publisher is volatile: start {node_name} with "
               "-p sensor_durability:=volatile (the default, which matches every publisher)")
    else:
        fix = f"compare both ends with `ros2 topic info -v {topic}`"
    name = getattr(policy, "name", str(policy))
    return (f"a publisher of {topic} cannot be matched by this {describe_qos(profile)} "
            f"subscription (incompatible {name}); nothing from it arrives: {fix}")


def incompatible_qos_callbacks(node, topic: str, profile: QoSProfile) -> SubscriptionEventCallbacks:
    """Event callbacks for a subscription of topic (relative name, as created) with profile: a
    publisher it cannot match is logged as an error, once per publisher, with the fix."""
    resolved = node.resolve_topic_name(topic)

    def report(info):
        node.get_logger().error(incompatible_qos_message(
            node.get_name(), resolved, profile, QoSPolicyKind(info.last_policy_kind)))

    return SubscriptionEventCallbacks(incompatible_qos=report)
