"""`ros2 run difnav_policy navigator`: the DifNav policy as a ROS 2 node.

Subscribes /panorama, /odom and /instruction. After an instruction it decides on each new
panorama (the newest only) and publishes /waypoint_goal (PoseStamped in the odometry frame),
/stop (StopDecision, every decision) and /candidate_waypoints (every diffusion sample). A new
instruction resets the history and starts a new episode; after a stop the node waits for the
next instruction. All names are remappable. The decision logic is difnav_policy.agent.
"""

import math
import sys

import rclpy
from geometry_msgs.msg import Pose, PoseArray, PoseStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.time import Time
from std_msgs.msg import String

from difnav_msgs.msg import EpisodeResult, Panorama, StopDecision
from difnav_policy.agent import InvalidObservationError, NavigatorAgent
from difnav_policy.checkpoint import CheckpointError, load_checkpoint
from difnav_policy.nodes.conversions import (InvalidPanoramaError, panorama_to_arrays,
                                             pose_from_odometry, set_yaw)
from difnav_policy.resources import default_checkpoint_path
from difnav_policy.nodes.qos import COMMAND_QOS, ODOM_QOS, PANORAMA_QOS, PANORAMA_SENSOR_QOS


class NavigatorNode(Node):
    def __init__(self):
        super().__init__("navigator")
        self.declare_parameter("checkpoint", str(default_checkpoint_path()), ParameterDescriptor(
            description="DifNav checkpoint (.pt) written by `difnav_policy train`"))
        self.declare_parameter("device", "cpu", ParameterDescriptor(
            description="torch device: cpu or cuda"))
        self.declare_parameter("num_samples", 8, ParameterDescriptor(
            description="diffusion samples drawn per decision (all published on candidate_waypoints)"))
        self.declare_parameter("seed", -1, ParameterDescriptor(
            description="seed of the diffusion sampler; -1: nondeterministic"))
        self.declare_parameter("max_panorama_age", 30.0, ParameterDescriptor(
            description="panoramas older than this [s] (by header stamp) are dropped; 0 disables"))
        self.declare_parameter("max_instruction_chars", 2000, ParameterDescriptor(
            description="longer instructions are truncated (the tokenizer keeps 80 tokens anyway)"))
        self.declare_parameter("sensor_qos", False, ParameterDescriptor(
            description="subscribe panoramas with sensor-data (best effort) QoS, for robots"))

        path = self.get_parameter("checkpoint").value
        device = self.get_parameter("device").value
        policy, extra = load_checkpoint(path, map_location=device)
        seed = self.get_parameter("seed").value
        self.agent = NavigatorAgent(policy, device=device,
                                    num_samples=self.get_parameter("num_samples").value,
                                    seed=None if seed < 0 else seed)
        self.get_logger().info(f"loaded checkpoint {path} ({extra.get('description', 'DifNav')}) "
                               f"on {device}")

        self.goal_pub = self.create_publisher(PoseStamped, "waypoint_goal", COMMAND_QOS)
        self.stop_pub = self.create_publisher(StopDecision, "stop", COMMAND_QOS)
        self.samples_pub = self.create_publisher(PoseArray, "candidate_waypoints", COMMAND_QOS)
        qos = PANORAMA_SENSOR_QOS if self.get_parameter("sensor_qos").value else PANORAMA_QOS
        self.create_subscription(Panorama, "panorama", self.on_panorama, qos)
        self.create_subscription(Odometry, "odom", self.on_odometry, ODOM_QOS)
        self.create_subscription(String, "instruction", self.on_instruction, COMMAND_QOS)
        # A simulator that ends the episode itself (max steps) says so here; the navigator then
        # waits for the next instruction instead of acting on the next episode's panorama.
        self.create_subscription(EpisodeResult, "episode_result", self.on_episode_result,
                                 COMMAND_QOS)

        self.odometry = None
        self.panorama = None
        self.last_decided_stamp = None
        self.active = False
        self.decisions = 0

    # Callbacks only store the newest message; decide() runs when everything it needs is there.
    def on_instruction(self, msg: String):
        text = msg.data.strip()
        limit = self.get_parameter("max_instruction_chars").value
        if not text:
            self.get_logger().warning("empty instruction ignored; the navigator stays idle")
            return
        if len(text) > limit:
            self.get_logger().warning(f"instruction of {len(text)} characters truncated to {limit}")
            text = text[:limit]
        self.agent.reset(text)
        self.active = True
        self.decisions = 0
        self.get_logger().info(f"new instruction, new episode: {text[:120]!r}")
        self.decide()

    def on_episode_result(self, msg: EpisodeResult):
        if self.active:
            self.get_logger().info(f"episode {msg.episode_id} ended by the simulator "
                                   f"({msg.end_reason}); waiting for the next instruction")
        self.active = False

    def on_odometry(self, msg: Odometry):
        self.odometry = msg
        self.decide()

    def on_panorama(self, msg: Panorama):
        self.panorama = msg
        self.decide()

    def decide(self):
        panorama = self.panorama
        if not self.active or panorama is None:
            return
        stamp = (panorama.header.stamp.sec, panorama.header.stamp.nanosec)
        if stamp == self.last_decided_stamp:
            return
        max_age = self.get_parameter("max_panorama_age").value
        age = (self.get_clock().now() - Time.from_msg(panorama.header.stamp)).nanoseconds / 1e9
        if max_age > 0 and age > max_age:
            self.get_logger().warning(f"dropping a stale panorama ({age:.1f} s old)",
                                      throttle_duration_sec=5.0)
            self.last_decided_stamp = stamp
            return
        if self.odometry is None:
            self.get_logger().warning("no odometry yet; waiting before deciding",
                                      throttle_duration_sec=5.0)
            return
        if Time.from_msg(self.odometry.header.stamp) < Time.from_msg(panorama.header.stamp):
            return  # the pose of this panorama is not in yet; on_odometry decides again
        try:
            rgb, depth, headings, _ = panorama_to_arrays(panorama)
            pose = pose_from_odometry(self.odometry)
            decision = self.agent.decide(rgb, depth, headings, pose)
        except (InvalidPanoramaError, InvalidObservationError, ValueError) as error:
            self.get_logger().error(f"panorama rejected: {error}", throttle_duration_sec=2.0)
            self.last_decided_stamp = stamp
            return
        self.last_decided_stamp = stamp
        self.decisions += 1
        self.publish(decision, pose)

    def publish(self, decision, pose):
        frame = self.odometry.header.frame_id or "odom"
        now = self.get_clock().now().to_msg()

        samples = PoseArray()
        samples.header.stamp, samples.header.frame_id = now, frame
        for x, y, z in decision.samples_world:
            sample = Pose()
            sample.position.x, sample.position.y, sample.position.z = float(x), float(y), float(z)
            set_yaw(sample.orientation, math.atan2(y - pose[1], x - pose[0]))
            samples.poses.append(sample)
        self.samples_pub.publish(samples)

        stop = StopDecision(stop=bool(decision.stop),
                            predicted_distance=float(decision.predicted_distance),
                            threshold=float(decision.threshold))
        stop.header.stamp, stop.header.frame_id = now, frame
        self.stop_pub.publish(stop)
        if decision.stop:
            self.active = False
            self.get_logger().info(f"stop after {self.decisions} decisions "
                                   f"(predicted {decision.predicted_distance:.3f} < "
                                   f"{decision.threshold:.3f})")
        else:
            goal = PoseStamped()
            goal.header.stamp, goal.header.frame_id = now, frame
            x, y, z = map(float, decision.waypoint_world)
            goal.pose.position.x, goal.pose.position.y, goal.pose.position.z = x, y, z
            set_yaw(goal.pose.orientation, math.atan2(y - pose[1], x - pose[0]))
            self.goal_pub.publish(goal)
        self.get_logger().info(
            f"decision {self.decisions}: {'STOP' if decision.stop else 'goal'} "
            f"latency {decision.latency_s * 1000:.0f} ms", throttle_duration_sec=1.0)


def main(argv=None):
    rclpy.init(args=argv)
    try:
        node = NavigatorNode()
    except CheckpointError as error:
        print(f"navigator: {error}", file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
