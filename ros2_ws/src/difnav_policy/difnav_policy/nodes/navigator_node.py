"""`ros2 run difnav_policy navigator`: the DifNav policy as a ROS 2 node.

Subscribes /panorama, /odom and /instruction. After an instruction it decides on each new
panorama (the newest only) and publishes /waypoint_goal (PoseStamped in the odometry frame),
/stop (StopDecision, every decision) and /candidate_waypoints (every diffusion sample). A new
instruction resets the history and starts a new episode; after a stop the node waits for the
next instruction. All names are remappable. The decision logic is difnav_policy.agent.

Panoramas and odometry are read best effort and volatile with depth 1 by default, which matches
every publisher (reliable or best effort, volatile or transient local; parameters
sensor_reliability and sensor_durability, difnav_common.qos); a publisher that a chosen QoS
cannot match is reported in one error line naming the fix. A decision runs on the newest
panorama only, each once (a re-published panorama, the same stamp, is a repeat and ignored): a
stream faster than the decisions is thinned, never queued (`python -m difnav_policy.graph.bench
flood` measures it). With `--log-level navigator:=debug`
every received panorama and every decision (the stamp and age of the panorama it used) is
logged; on exit the node logs how many
panoramas it received and how many decisions it made.

Decision modes (parameter decision_mode): `lockstep` (default) decides on every new panorama, as
the simulator serves one per executed waypoint. `async`, for a robot streaming its cameras
(config/navigator_robot.yaml): after a waypoint the node waits until odometry is within
arrival_tolerance of it, or it made no progress for no_progress_timeout, or arrival_timeout
passed (difnav_policy.robot.arrival), then decides on the first panorama stamped after the
arrival. Remapping `waypoint_goal:=goal_pose` hands each waypoint to Nav2's bt_navigator;
without Nav2, waypoint_follower drives to it. A stop is published and nothing after it.
"""

import sys

from nav_msgs.msg import Odometry
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from rclpy.time import Time
from std_msgs.msg import String

from difnav_msgs.msg import EpisodeResult, Panorama
from difnav_policy.agent import InvalidObservationError, NavigatorAgent, episode_seed
from difnav_policy.checkpoint import CheckpointError, load_checkpoint
from difnav_policy.nodes.conversions import (InvalidPanoramaError, panorama_to_arrays,
                                             pose_from_odometry)
from difnav_common.signals import run_node
from difnav_policy.nodes.outputs import DecisionPublishers
from difnav_policy.nodes.pairing import PanoramaGate
from difnav_policy.resources import default_checkpoint_path
from difnav_policy.robot.arrival import ArrivalConfig, ArrivalGate
from difnav_common.qos import COMMAND_QOS, declare_sensor_qos, incompatible_qos_callbacks


DECISION_MODES = ("lockstep", "async")


class NavigatorNode(Node):
    def __init__(self):
        super().__init__("navigator")
        self.declare_parameter("checkpoint", str(default_checkpoint_path()), ParameterDescriptor(
            description="DifNav checkpoint (.pt) written by `difnav_policy train`"))
        self.declare_parameter("device", "cpu", ParameterDescriptor(
            description="torch device: cpu or cuda"))
        self.declare_parameter("num_samples", 0, ParameterDescriptor(
            description="diffusion samples drawn per decision (all published on candidate_waypoints; "
                        "the medoid is executed); 0: the checkpoint's num_samples"))
        self.declare_parameter("seed", -1, ParameterDescriptor(
            description="seed of the diffusion sampler, reseeded per instruction so that an "
                        "episode does not depend on the ones before; -1: nondeterministic"))
        self.declare_parameter("max_panorama_age", 30.0, ParameterDescriptor(
            description="panoramas older than this [s] (by header stamp) are dropped once newer "
                        "odometry is in (the robot moved since); 0 disables"))
        self.declare_parameter("max_instruction_chars", 2000, ParameterDescriptor(
            description="longer instructions are truncated (the tokenizer keeps 80 tokens anyway)"))
        sensor_qos = declare_sensor_qos(self, lambda text: ParameterDescriptor(description=text))
        self.declare_parameter("decision_mode", "lockstep", ParameterDescriptor(
            description="lockstep: decide on every new panorama (the simulator's one per "
                        "waypoint); async: after a waypoint wait for arrival (tolerance, no "
                        "progress or timeout), then decide on the first panorama stamped after it"))
        defaults = ArrivalConfig()
        self.declare_parameter("arrival_tolerance", defaults.tolerance, ParameterDescriptor(
            description="async: odometry this close to the waypoint [m] counts as arrived"))
        self.declare_parameter("arrival_timeout", defaults.timeout, ParameterDescriptor(
            description="async: seconds after a waypoint after which the robot counts as arrived"))
        self.declare_parameter("no_progress_timeout", defaults.no_progress_timeout,
                               ParameterDescriptor(
            description="async: seconds without getting min_progress closer to the waypoint "
                        "after which the robot counts as arrived"))
        self.declare_parameter("idle_after_stop", True, ParameterDescriptor(
            description="go idle after deciding to stop until the next instruction; false: keep "
                        "deciding on later panoramas until /episode_result (DAgger, where the "
                        "expert may override the stop and the episode goes on)"))

        mode = self.get_parameter("decision_mode").value
        if mode not in DECISION_MODES:
            raise ValueError(f"parameter 'decision_mode' must be one of {', '.join(DECISION_MODES)}, "
                             f"got {mode!r}")
        self.arrival = None if mode == "lockstep" else ArrivalGate(ArrivalConfig(
            tolerance=self.get_parameter("arrival_tolerance").value,
            timeout=self.get_parameter("arrival_timeout").value,
            no_progress_timeout=self.get_parameter("no_progress_timeout").value,
            min_progress=defaults.min_progress))
        if self.arrival is not None:
            c = self.arrival.config
            self.get_logger().info(f"asynchronous decisions: a waypoint is reached within "
                                   f"{c.tolerance:.2f} m, after {c.no_progress_timeout:.1f} s without "
                                   f"progress, or after {c.timeout:.1f} s")

        path = self.get_parameter("checkpoint").value
        device = self.get_parameter("device").value
        # A checkpoint of a research lever or diagnosis control is refused here (CheckpointError).
        policy, extra = load_checkpoint(path, map_location=device)
        seed = self.get_parameter("seed").value
        self.agent = NavigatorAgent(policy, device=device,
                                    num_samples=self.get_parameter("num_samples").value or None,
                                    seed=None if seed < 0 else seed, logger=self.get_logger())
        self.get_logger().info(f"loaded checkpoint {path} ({extra.get('description', 'DifNav')}) "
                               f"on {device}")

        self.outputs = DecisionPublishers(self)
        for msg_type, topic, callback in ((Panorama, "panorama", self.on_panorama),
                                          (Odometry, "odom", self.on_odometry)):
            self.create_subscription(msg_type, topic, callback, sensor_qos,
                                     event_callbacks=incompatible_qos_callbacks(self, topic,
                                                                                sensor_qos))
        self.create_subscription(String, "instruction", self.on_instruction, COMMAND_QOS)
        # A simulator that ends the episode itself (max steps) says so here; the navigator then
        # waits for the next instruction instead of acting on the next episode's panorama.
        self.create_subscription(EpisodeResult, "episode_result", self.on_episode_result,
                                 COMMAND_QOS)

        self.odometry = None
        self.panorama = None
        self.gate = PanoramaGate(self)
        self.active = False
        self.instruction_time = None
        self.decisions = 0
        self.decisions_total = 0
        self.panoramas_received = 0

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
        seed = self.get_parameter("seed").value
        self.instruction_time = self.get_clock().now()
        self.agent.reset(text, seed=None if seed < 0 else episode_seed(seed, text))
        if self.arrival is not None:
            self.arrival.reset(self.instruction_time.nanoseconds / 1e9)
        self.active = True
        self.decisions = 0
        self.get_logger().info(f"new instruction, new episode: {text[:120]!r}")
        self.decide()

    def on_episode_result(self, msg: EpisodeResult):
        # The result of the previous episode may arrive after the next instruction (two
        # publishers, no order between them): it must not end the new episode.
        stamp = Time.from_msg(msg.header.stamp)
        if self.instruction_time is not None and 0 < stamp.nanoseconds < self.instruction_time.nanoseconds:
            return
        if self.active:
            self.get_logger().info(f"episode {msg.episode_id} ended by the simulator "
                                   f"({msg.end_reason}); waiting for the next instruction")
        self.active = False

    def on_odometry(self, msg: Odometry):
        self.odometry = msg
        self.gate.observe(msg)
        if self.arrival is not None and self.active:
            pose = pose_from_odometry(msg)
            reason = self.arrival.update(pose[:2], Time.from_msg(msg.header.stamp).nanoseconds / 1e9)
            if reason is not None:
                self.get_logger().info(f"waypoint {self.decisions}: {reason} after "
                                       f"{self.arrival.waited:.1f} s; deciding on the next panorama")
        self.decide()

    def on_panorama(self, msg: Panorama):
        if self.panorama is not None and self.panorama.header.stamp == msg.header.stamp:
            return  # a re-publication of the panorama at hand (the simulator's, for late joiners)
        self.panorama = msg
        self.panoramas_received += 1
        self.get_logger().debug(f"panorama_trace stamp={msg.header.stamp.sec}."
                                f"{msg.header.stamp.nanosec:09d} received={self.panoramas_received}")
        self.decide()

    def decide(self):
        panorama = self.panorama
        if not self.active or panorama is None:
            return
        stamp = self.gate.ready(panorama.header.stamp, self.odometry,
                                self.get_parameter("max_panorama_age").value)
        if stamp is None:
            return
        if self.arrival is not None and not self.arrival_accepts(panorama):
            return  # driving to the last waypoint, or a panorama taken before arriving
        age_s = (self.get_clock().now() - Time.from_msg(panorama.header.stamp)).nanoseconds / 1e9
        try:
            rgb, depth, headings, _ = panorama_to_arrays(panorama, self.agent.observation)
            pose = pose_from_odometry(self.odometry)
            decision = self.agent.decide(rgb, depth, headings, pose)
        except (InvalidPanoramaError, InvalidObservationError, ValueError) as error:
            self.get_logger().error(f"panorama rejected: {error}", throttle_duration_sec=2.0)
            self.gate.decided(stamp)
            return
        self.gate.decided(stamp)
        self.decisions += 1
        self.decisions_total += 1
        self.publish(decision, pose, age_s)
        # One line per decision, key=value (graph.bench parses it): which panorama, how old it
        # was when the decision began, how long the decision took.
        self.get_logger().debug(
            f"decision_trace n={self.decisions_total} stamp={stamp[0]}.{stamp[1]:09d} "
            f"age_ms={age_s * 1000:.1f} latency_ms={decision.latency_s * 1000:.1f} "
            f"received={self.panoramas_received}")

    def arrival_accepts(self, panorama) -> bool:
        stamp = Time.from_msg(panorama.header.stamp).nanoseconds / 1e9
        if self.arrival.accepts(stamp):
            return True
        behind = self.arrival.arrived_at - stamp
        if not self.arrival.waiting and behind > 10.0:
            self.get_logger().warning(
                f"panoramas are stamped {behind:.0f} s before the instruction or the last arrival "
                "by this node's clock, so none is decided on: do the cameras and this node share "
                "a clock (use_sim_time:=true with a simulator)?", throttle_duration_sec=5.0)
        return False

    def publish(self, decision, pose, age_s: float = float("nan")):
        self.outputs.publish(pose, self.odometry.header.frame_id or "odom", decision.stop,
                             decision.waypoint_world, decision.samples_world,
                             decision.predicted_distance, decision.threshold, decision.heading_world)
        if self.arrival is not None and not decision.stop:
            self.arrival.goal_sent(decision.waypoint_world[:2],
                                   Time.from_msg(self.odometry.header.stamp).nanoseconds / 1e9)
        if decision.stop:
            self.active = not self.get_parameter("idle_after_stop").value
            self.get_logger().info(f"stop after {self.decisions} decisions "
                                   f"(predicted {decision.predicted_distance:.3f} < "
                                   f"{decision.threshold:.3f})")
        self.get_logger().info(
            f"decision {self.decisions}: {'STOP' if decision.stop else 'goal'} "
            f"latency {decision.latency_s * 1000:.0f} ms on a panorama {age_s * 1000:.0f} ms old",
            throttle_duration_sec=1.0)


def log_totals(node: NavigatorNode) -> None:
    node.get_logger().info(f"totals: {node.panoramas_received} panoramas received, "
                           f"{node.decisions_total} decisions")


def main(argv=None):
    return run_node(NavigatorNode, "navigator", (CheckpointError, ValueError), on_exit=log_totals)


if __name__ == "__main__":
    sys.exit(main())
