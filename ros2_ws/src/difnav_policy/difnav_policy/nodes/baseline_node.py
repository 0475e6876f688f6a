"""`ros2 run difnav_policy baseline --ros-args -p kind:=oracle|random|forward`: a bound as a node.

Stands in for the navigator in the same graph, with the same interface: subscribes /panorama,
/odom, /instruction and /episode_result; after an instruction it decides on each new panorama
(once the odometry of that panorama is in) and publishes /waypoint_goal (PoseStamped in the
odometry frame), /stop (StopDecision, every decision) and /candidate_waypoints. It goes idle on
its own stop and on /episode_result. The oracle kind asks /oracle_waypoint at every decision.
The decision rules are difnav_policy.baselines.bounds.
"""

import sys
import time

from nav_msgs.msg import Odometry
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.exceptions import ParameterException
from rclpy.node import Node
from std_msgs.msg import String

from difnav_msgs.msg import EpisodeResult, Panorama
from difnav_msgs.srv import OracleWaypoint
from difnav_policy.baselines.bounds import KINDS, OracleAnswer, OracleFailedError, make_rule
from difnav_policy.nodes.conversions import pose_from_odometry
from difnav_common.signals import run_node
from difnav_policy.nodes.outputs import DecisionPublishers
from difnav_policy.nodes.pairing import PanoramaGate
from difnav_common.qos import COMMAND_QOS, declare_sensor_qos, incompatible_qos_callbacks

ORACLE_ATTEMPTS = 3


def describe(text, dynamic=False):
    # dynamic typing lets `-p stop_probability:=1` (an integer) through; values are checked below
    return ParameterDescriptor(description=text, dynamic_typing=dynamic)


def number(node, name, kind):
    value = node.get_parameter(name).value
    if isinstance(value, bool) or not isinstance(value, (int, float)) or \
            (kind is int and int(value) != value):
        raise ValueError(f"parameter '{name}' must be {'an integer' if kind is int else 'a number'}, "
                         f"got {value!r}")
    return kind(value)


class BaselineNode(Node):
    def __init__(self):
        super().__init__("baseline")
        self.declare_parameter("kind", "", describe(
            f"which bound decides: {', '.join(KINDS)} (oracle: follow /oracle_waypoint, the upper "
            "bound; random: random heading; forward: straight ahead)"))
        self.declare_parameter("waypoint_spacing", 0.5, describe(
            "distance of each waypoint from the agent [m]; the oracle's search radius", True))
        self.declare_parameter("stop_probability", 1.0 / 30.0, describe(
            "random: probability of stopping at each decision", True))
        self.declare_parameter("stop_after", 20, describe(
            "forward: moves before the forward-only agent stops", True))
        self.declare_parameter("seed", 0, describe(
            "random: seed of the draws (each episode is seeded by seed and its instruction)", True))
        self.declare_parameter("oracle_timeout", 5.0, describe(
            f"oracle: seconds to wait for /oracle_waypoint before asking again ({ORACLE_ATTEMPTS} "
            "tries, then the episode is stopped with an error)", True))
        self.declare_parameter("max_panorama_age", 30.0, describe(
            "panoramas older than this [s] (by header stamp) are dropped; 0 disables", True))
        sensor_qos = declare_sensor_qos(self, describe)

        self.kind = self.get_parameter("kind").value
        if self.kind not in KINDS:
            raise ValueError(f"parameter 'kind' must be one of {', '.join(KINDS)}, "
                             f"got {self.kind!r} (-p kind:=oracle)")
        self.spacing = number(self, "waypoint_spacing", float)
        self.rule = make_rule(self.kind, spacing=self.spacing,
                              stop_probability=number(self, "stop_probability", float),
                              stop_after=number(self, "stop_after", int),
                              seed=number(self, "seed", int))
        self.oracle_timeout = number(self, "oracle_timeout", float)
        self.max_panorama_age = number(self, "max_panorama_age", float)
        if not self.oracle_timeout > 0:
            raise ValueError(f"parameter 'oracle_timeout' must be > 0, got {self.oracle_timeout}")

        self.outputs = DecisionPublishers(self)
        for msg_type, topic, callback in ((Panorama, "panorama", self.on_panorama),
                                          (Odometry, "odom", self.on_odometry)):
            self.create_subscription(msg_type, topic, callback, sensor_qos,
                                     event_callbacks=incompatible_qos_callbacks(self, topic,
                                                                                sensor_qos))
        self.create_subscription(String, "instruction", self.on_instruction, COMMAND_QOS)
        self.create_subscription(EpisodeResult, "episode_result", self.on_episode_result,
                                 COMMAND_QOS)
        if self.kind == "oracle":
            self.oracle = self.create_client(OracleWaypoint, "oracle_waypoint")
            self.create_timer(0.2, self.check_oracle)

        self.odometry = None
        self.panorama_stamp = None
        self.gate = PanoramaGate(self)
        self.active = False
        self.decisions = 0
        self.pending = None  # the oracle question of the current decision, while unanswered
        self.get_logger().info(f"{self.kind} baseline, waypoint spacing {self.spacing} m")

    # Callbacks only store the newest message; decide() runs when everything it needs is there.
    def on_instruction(self, msg: String):
        text = msg.data.strip()
        if not text:
            self.get_logger().warning("empty instruction ignored; the baseline stays idle")
            return
        self.rule.reset(text)
        self.active, self.decisions, self.pending = True, 0, None
        self.get_logger().info(f"new instruction, new episode: {text[:120]!r}")
        self.decide()

    def on_episode_result(self, msg: EpisodeResult):
        if self.active:
            self.get_logger().info(f"episode {msg.episode_id} ended by the simulator "
                                   f"({msg.end_reason}); waiting for the next instruction")
        self.active, self.pending = False, None

    def on_odometry(self, msg: Odometry):
        self.odometry = msg
        self.gate.observe(msg)
        self.decide()

    def on_panorama(self, msg: Panorama):
        self.panorama_stamp = msg.header.stamp
        self.decide()

    def decide(self):
        stamp = self.panorama_stamp
        if not self.active or stamp is None or self.pending is not None:
            return
        key = self.gate.ready(stamp, self.odometry, self.max_panorama_age)
        if key is None:
            return
        try:
            pose = pose_from_odometry(self.odometry)
        except ValueError as error:
            self.get_logger().error(f"odometry rejected: {error}", throttle_duration_sec=2.0)
            self.gate.decided(key)
            return
        self.gate.decided(key)
        if self.kind == "oracle":
            self.pending = {"pose": pose, "request_pose": self.odometry.pose.pose,
                            "attempts": 0, "sent": None}
            self.ask_oracle()
        else:
            self.publish(self.rule.decide(pose), pose)

    # ------------------------------------------------------------------------------ oracle
    def ask_oracle(self):
        pending = self.pending
        if not self.oracle.service_is_ready():
            self.get_logger().warning("waiting for /oracle_waypoint", throttle_duration_sec=5.0)
            return  # check_oracle asks again
        request = OracleWaypoint.Request(pose=pending["request_pose"], radius=float(self.spacing))
        pending["attempts"] += 1
        pending["sent"] = time.monotonic()
        future = self.oracle.call_async(request)
        future.add_done_callback(lambda f, question=pending: self.on_oracle_answer(question, f))

    def check_oracle(self):
        pending = self.pending
        if pending is None:
            return
        if pending["sent"] is None:
            self.ask_oracle()
        elif time.monotonic() - pending["sent"] > self.oracle_timeout:
            if pending["attempts"] >= ORACLE_ATTEMPTS:
                self.give_up(f"/oracle_waypoint did not answer {ORACLE_ATTEMPTS} times in "
                             f"{self.oracle_timeout:.1f} s")
            else:
                self.get_logger().warning("/oracle_waypoint timed out; asking again")
                self.ask_oracle()

    def on_oracle_answer(self, question, future):
        if self.pending is not question or not self.active:
            return  # an answer for an episode or a question that is over
        response = future.result()
        if response is None:
            self.give_up("/oracle_waypoint returned no response")
            return
        w = response.waypoint
        answer = OracleAnswer(bool(response.success), (w.x, w.y, w.z),
                              float(response.geodesic_distance), bool(response.stop),
                              response.message)
        try:
            decision = self.rule.decide(question["pose"], answer)
        except OracleFailedError as error:
            self.give_up(str(error))
            return
        self.pending = None
        self.publish(decision, question["pose"])

    def give_up(self, why):
        """Without the oracle the upper bound is undefined: stop, so that the episode ends (and
        counts as this agent's failure) instead of stalling the evaluation."""
        self.pending = None
        self.get_logger().error(f"{why}; stopping the episode")
        self.outputs.publish(pose_from_odometry(self.odometry), self.odometry.header.frame_id or "odom",
                             stop=True)
        self.active = False

    # ------------------------------------------------------------------------------ output
    def publish(self, decision, pose):
        self.decisions += 1
        self.outputs.publish(pose, self.odometry.header.frame_id or "odom", decision.stop,
                             decision.waypoint_world, decision.samples_world,
                             decision.predicted_distance)
        if decision.stop:
            self.active = False
            self.get_logger().info(f"stop after {self.decisions} decisions")
        else:
            self.get_logger().info(f"decision {self.decisions}: goal", throttle_duration_sec=1.0)


def main(argv=None):
    return run_node(BaselineNode, "baseline", (ValueError, ParameterException))


if __name__ == "__main__":
    sys.exit(main())
