"""`ros2 run difnav_policy dagger_expert`: DAgger's expert in the loop, and the episode recorder.

Wiring (README.md, "Training"): the navigator's outputs are remapped to /policy/waypoint_goal
and /policy/stop. For every policy decision this node asks /oracle_waypoint for the expert label,
lets difnav_policy.dagger.mixing choose (the expert with probability alpha), publishes the
executed action on /waypoint_goal or /stop, and records the whole episode (observations,
instruction, episode info, policy decision, expert label, executed action, result) as one
rosbag2 bag.
"""

import math
import os
import sys
import time
from pathlib import Path

from geometry_msgs.msg import Point, PoseStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from rclpy.serialization import deserialize_message, serialize_message
from std_msgs.msg import String

from difnav_msgs.msg import DaggerDecision, EpisodeInfo, EpisodeResult, Panorama, StopDecision
from difnav_msgs.srv import OracleWaypoint
from difnav_policy.dagger.mixing import Action, DaggerMixer
from difnav_policy.data.bags import EPISODE_TOPICS, EpisodeBagWriter
from difnav_policy.nodes.conversions import pose_from_odometry, set_yaw
from difnav_policy.nodes.outputs import run_node
from difnav_policy.nodes.qos import COMMAND_QOS, EPISODE_QOS, ODOM_QOS, PANORAMA_QOS

TYPES = EPISODE_TOPICS


def stamp_ns(header) -> int:
    return header.stamp.sec * 1_000_000_000 + header.stamp.nanosec


def describe(text):
    return ParameterDescriptor(description=text)


class DaggerExpertNode(Node):
    def __init__(self):
        super().__init__("dagger_expert")
        self.declare_parameter("alpha", 1.0, describe(
            "probability of executing the expert's action at a decision (1: demonstrations, "
            "0: pure policy rollouts with expert labels)"))
        self.declare_parameter("oracle_radius", 0.5, describe(
            "radius of the oracle's waypoint = waypoint spacing of the data [m]"))
        self.declare_parameter("oracle_timeout", 5.0, describe(
            "seconds to wait for /oracle_waypoint before the label is marked missing"))
        default_dir = Path(os.environ.get("DIFNAV_DATA_DIR", Path.home() / ".cache" / "difnav"))
        self.declare_parameter("bag_dir", str(default_dir / "bags"), describe(
            "directory receiving one bag per episode"))
        self.declare_parameter("storage", "mcap", describe("rosbag2 storage: mcap or sqlite3"))
        self.declare_parameter("seed", 0, describe("seed of the alpha draws"))
        self.declare_parameter("expert_only", False, describe(
            "act on every new panorama without a policy (no navigator running); needs alpha 1. "
            "This is how the first demonstrations are recorded before any checkpoint exists"))
        self.declare_parameter("watchdog", 30.0, describe(
            "seconds without a panorama after an executed goal before the episode is considered "
            "lost (simulator died): the bag is closed"))

        self.mixer = DaggerMixer(self.get_parameter("alpha").value, self.get_parameter("seed").value)
        self.expert_only = self.get_parameter("expert_only").value
        if self.expert_only and self.mixer.alpha != 1.0:
            raise ValueError(f"expert_only needs alpha 1 (got {self.mixer.alpha}): without a "
                             "policy there is no other action to execute")
        self.bag_dir = Path(self.get_parameter("bag_dir").value)
        self.storage = self.get_parameter("storage").value
        if self.storage not in ("mcap", "sqlite3"):
            raise ValueError(f"storage must be mcap or sqlite3, got '{self.storage}'")
        self.bag_dir.mkdir(parents=True, exist_ok=True)

        self.goal_pub = self.create_publisher(PoseStamped, "waypoint_goal", COMMAND_QOS)
        self.stop_pub = self.create_publisher(StopDecision, "stop", COMMAND_QOS)
        self.decision_pub = self.create_publisher(DaggerDecision, "dagger/decision", COMMAND_QOS)
        self.oracle = self.create_client(OracleWaypoint, "oracle_waypoint")
        self.create_subscription(EpisodeInfo, "episode", self.on_episode, EPISODE_QOS)
        self.create_subscription(EpisodeResult, "episode_result", self.on_result, COMMAND_QOS)
        self.create_subscription(Panorama, "panorama", self.on_panorama, PANORAMA_QOS, raw=True)
        self.create_subscription(Odometry, "odom", self.on_odometry, ODOM_QOS)
        self.create_subscription(String, "instruction", self.on_instruction, COMMAND_QOS)
        self.create_subscription(PoseStamped, "policy/waypoint_goal", self.on_policy_goal, COMMAND_QOS)
        self.create_subscription(StopDecision, "policy/stop", self.on_policy_stop, COMMAND_QOS)
        self.create_timer(1.0, self.check_watchdog)

        self.writer = None
        self.episode = None
        self.in_episode = False
        self.panorama_stamp = -1
        self.odometry = None
        self.step = 0
        self.pending = {}
        self.waiting_since = None
        self.bags_written = 0
        self.get_logger().info(f"alpha {self.mixer.alpha}, bags -> {self.bag_dir} ({self.storage})")

    # ------------------------------------------------------------------------------ recording
    def record(self, topic, msg):
        if self.writer is None:
            return
        data = msg if isinstance(msg, bytes) else serialize_message(msg)
        try:
            self.writer.write(topic, TYPES[topic], data, time.time_ns())
        except OSError as error:
            self.get_logger().error(
                f"cannot write bag {self.writer.path}: {error}; recording stops for this episode "
                "(earlier bags are complete and intact)")
            self.writer.abort()
            self.writer = None

    def close_bag(self, reason):
        if self.writer is None:
            return
        try:
            path = self.writer.close()
            self.bags_written += 1
            self.get_logger().info(f"bag {path} closed ({reason}); expert fraction so far "
                                   f"{self.mixer.expert_fraction:.2f}")
        except OSError as error:
            self.get_logger().error(f"cannot close bag: {error}")
        self.writer = None

    def on_episode(self, msg: EpisodeInfo):
        if self.episode is not None and msg.episode_id == self.episode.episode_id and \
                msg.header.stamp == self.episode.header.stamp:
            return
        self.close_bag("next episode started")
        self.episode, self.step, self.pending = msg, 0, {}
        self.in_episode = True
        if self.expert_only and self.panorama_stamp >= stamp_ns(msg.header):
            self.act_as_policy()  # the episode's first panorama came in before /episode
        name = f"{msg.split or 'episode'}_{msg.episode_id}_{time.strftime('%Y%m%d-%H%M%S')}_{os.getpid()}"
        try:
            self.writer = EpisodeBagWriter(self.bag_dir / name, storage=self.storage).open()
        except OSError as error:
            self.get_logger().error(f"cannot create a bag in {self.bag_dir}: {error}")
            self.writer = None
        self.record("/episode", msg)

    def on_result(self, msg: EpisodeResult):
        if self.episode is None or msg.episode_id != self.episode.episode_id or not self.in_episode:
            return  # the end of an episode this node did not record
        self.record("/episode_result", msg)
        self.in_episode = False
        self.close_bag(f"episode ended: {msg.end_reason}")
        self.waiting_since = None

    def on_panorama(self, data: bytes):
        self.record("/panorama", data)
        self.waiting_since = None
        self.panorama_stamp = stamp_ns(deserialize_message(data, Panorama).header)
        if self.expert_only and self.in_episode:
            self.act_as_policy()

    def act_as_policy(self):
        """expert_only: stand in for the policy with an empty proposal (stop false)."""
        stop = StopDecision(stop=False, predicted_distance=float("nan"), threshold=float("nan"))
        stop.header.stamp = self.get_clock().now().to_msg()
        key = self.key(stop.header)
        self.pending[key] = {"stop": stop, "goal": None}
        self.maybe_decide(key)

    def on_odometry(self, msg: Odometry):
        self.odometry = msg
        self.record("/odom", msg)
        for key in [k for k, entry in self.pending.items() if not entry.get("asked")]:
            self.maybe_decide(key)

    def on_instruction(self, msg: String):
        self.record("/instruction", msg)

    def check_watchdog(self):
        limit = self.get_parameter("watchdog").value
        if self.waiting_since is not None and time.monotonic() - self.waiting_since > limit:
            self.get_logger().error(f"no panorama {limit:.0f} s after the executed action: "
                                    "simulator lost; closing the episode bag")
            self.close_bag("simulator lost")
            self.waiting_since = None

    # ------------------------------------------------------------------------------ decisions
    def on_policy_stop(self, msg: StopDecision):
        self.record("/policy/stop", msg)
        entry = self.pending.setdefault(self.key(msg.header), {})
        entry["stop"] = msg
        self.maybe_decide(self.key(msg.header))

    def on_policy_goal(self, msg: PoseStamped):
        self.record("/policy/waypoint_goal", msg)
        entry = self.pending.setdefault(self.key(msg.header), {})
        entry["goal"] = msg
        self.maybe_decide(self.key(msg.header))

    @staticmethod
    def key(header):
        return header.stamp.sec, header.stamp.nanosec

    def maybe_decide(self, key):
        entry = self.pending.get(key, {})
        stop = entry.get("stop")
        if stop is None or (not stop.stop and "goal" not in entry) or entry.get("asked"):
            return
        if self.episode is None:
            self.get_logger().warning("policy decision before any episode: ignored")
            self.pending.pop(key, None)
            return
        if self.odometry is None or stamp_ns(self.odometry.header) < self.panorama_stamp:
            return  # the odometry of the latest panorama is not in yet: on_odometry retries
        entry["asked"] = True
        goal = entry.get("goal")
        waypoint = (goal.pose.position.x, goal.pose.position.y, goal.pose.position.z) if goal else \
            tuple(pose_from_odometry(self.odometry)[:3])
        entry["policy"] = Action(waypoint, bool(stop.stop))
        entry["pose"] = pose_from_odometry(self.odometry)
        if not self.oracle.service_is_ready():
            self.get_logger().warning("oracle not available: label missing, policy action runs")
            self.execute(key, None)
            return
        request = OracleWaypoint.Request(radius=float(self.get_parameter("oracle_radius").value))
        request.pose = self.odometry.pose.pose
        future = self.oracle.call_async(request)
        entry["future"] = future
        future.add_done_callback(lambda f, k=key: self.on_oracle_answer(k, f))
        entry["timer"] = self.create_timer(self.get_parameter("oracle_timeout").value,
                                           lambda k=key: self.on_oracle_timeout(k))

    def on_oracle_answer(self, key, future):
        entry = self.pending.get(key)
        if entry is None or entry.get("done"):
            return
        response = future.result()
        if response is None or not response.success:
            why = response.message if response is not None else "no response"
            self.get_logger().warning(f"oracle failed ({why}): label missing, policy action runs")
            self.execute(key, None)
            return
        w = response.waypoint
        expert = Action((w.x, w.y, w.z), bool(response.stop))
        self.execute(key, expert, response.geodesic_distance)

    def on_oracle_timeout(self, key):
        entry = self.pending.get(key)
        if entry is None or entry.get("done"):
            return
        self.get_logger().warning("oracle timed out: label marked missing, policy action runs")
        self.execute(key, None)

    def execute(self, key, expert, geodesic_distance=float("nan")):
        entry = self.pending.pop(key)
        entry["done"] = True
        if "timer" in entry:
            self.destroy_timer(entry["timer"])
        policy, pose = entry["policy"], entry["pose"]
        mixed = self.mixer.mix(policy, expert)
        executed = mixed.executed
        now = self.get_clock().now().to_msg()
        frame = self.odometry.header.frame_id or "odom"

        decision = DaggerDecision(step=self.step, policy_stop=policy.stop,
                                  policy_predicted_distance=float(entry["stop"].predicted_distance),
                                  label_valid=mixed.label_valid,
                                  expert_executed=mixed.expert_executed,
                                  executed_stop=executed.stop)
        decision.header.stamp, decision.header.frame_id = now, frame
        decision.agent_pose = self.odometry.pose.pose
        decision.policy_waypoint = Point(x=policy.waypoint[0], y=policy.waypoint[1], z=policy.waypoint[2])
        if expert is not None:
            decision.expert_waypoint = Point(x=expert.waypoint[0], y=expert.waypoint[1],
                                             z=expert.waypoint[2])
            decision.expert_stop = expert.stop
            decision.expert_geodesic_distance = float(geodesic_distance)
        decision.executed_waypoint = Point(x=executed.waypoint[0], y=executed.waypoint[1],
                                           z=executed.waypoint[2])
        self.record("/dagger/decision", decision)
        self.decision_pub.publish(decision)
        self.step += 1

        if executed.stop:
            stop = StopDecision(stop=True, predicted_distance=float(entry["stop"].predicted_distance),
                                threshold=float(entry["stop"].threshold))
            stop.header.stamp, stop.header.frame_id = now, frame
            self.record("/stop", stop)
            self.stop_pub.publish(stop)
        else:
            goal = PoseStamped()
            goal.header.stamp, goal.header.frame_id = now, frame
            goal.pose.position = decision.executed_waypoint
            if mixed.expert_executed or entry.get("goal") is None:
                set_yaw(goal.pose.orientation, math.atan2(executed.waypoint[1] - pose[1],
                                                          executed.waypoint[0] - pose[0]))
            else:  # the policy's goal as it was sent: its heading may be a turn in place
                goal.pose.orientation = entry["goal"].pose.orientation
            self.record("/waypoint_goal", goal)
            self.goal_pub.publish(goal)
            self.waiting_since = time.monotonic()


def main(argv=None):
    return run_node(DaggerExpertNode, "dagger_expert", (ValueError, OSError),
                    on_exit=lambda node: node.close_bag("shutdown"))


if __name__ == "__main__":
    sys.exit(main())
