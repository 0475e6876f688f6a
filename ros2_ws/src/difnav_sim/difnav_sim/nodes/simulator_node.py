"""`ros2 run difnav_sim simulator`: the VLN-CE simulator as a ROS 2 node.

Lock-step: exactly one observation (/odom + /panorama, one stamp) after an episode starts and
after each executed /waypoint_goal, so that training and evaluation are reproducible whatever
the machine's speed; both are transient local, and while waiting for the next goal the node
re-publishes that observation with its stamp (republish_period, difnav_sim.nodes.republish), so
a node that starts mid-episode still gets the current pair, with a volatile reader too.
The agent walks to a goal's position and faces the way it walked; a goal at its own position
turns it in place to the goal's orientation (discrete TURN actions).
/stop (stop=true) ends the episode; every episode end publishes an EpisodeResult. Serves
/start_episode and /oracle_waypoint. The environment itself is difnav_sim.tasks.env.VLNCEEnv.

Which instruction is scored. An episode of the dataset is scored (SR, SPL, NE...) against its
goal for its own instruction: the one evaluate and dagger send on /instruction right after
/start_episode, and the start of each episode says so in the log. Any other instruction on
/instruction (a user's, e.g. `instruct "TEXT"`) starts a free episode instead (parameter
free_episodes): same scene, from where the agent stands (an episode that took no decision yet
is replaced before its first step, from its start pose), no goal and nothing scored; its end
logs the path length, decisions, collisions and where the agent stopped. For a free episode:
  /episode        episode_id "free-<n>", the user's instruction, goal NaN, success_radius 0,
                  geodesic_distance NaN, empty reference_path, split and trajectory_id empty;
  /episode_result the same id, success and oracle_success false, navigation_error, spl, ndtw
                  and sdtw NaN; trajectory_length, collisions, steps and trajectory as usual;
  /oracle_waypoint answers success false (no goal).
The /instruction subscription is made with the first episode (before it there is nothing to
compare an instruction with), so that a driver waiting for a reader of /instruction
(graph.runner) still waits for the agent, not for the simulator.

Robot mode (parameter mode:=robot, params file config/simulator_robot.yaml): instead of the
lock-step /panorama and /waypoint_goal, the streams of a robot: cmd_vel in, /clock, odom and a
camera rig's Image + CameraInfo out, in simulated time; episodes, services and scoring as above.
See difnav_sim.nodes.robot_mode (the node side) and difnav_sim.robot_mode (the core).
"""

import math
import sys

import rclpy
from geometry_msgs.msg import Point, PoseStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import Image
from std_msgs.msg import Header, String

from difnav_msgs.msg import EpisodeInfo, EpisodeResult, Panorama, StopDecision
from difnav_msgs.srv import OracleWaypoint, StartEpisode
from difnav_sim.nodes import messages
from difnav_common.qos import COMMAND_QOS, EPISODE_QOS, ODOM_QOS, PANORAMA_QOS
from difnav_sim.nodes.republish import ObservationRepeater
from difnav_common.signals import StopSignals
from difnav_common.observation import DEFAULT_SPEC, ObservationSpec
from difnav_sim.tasks.env import DEFAULT_MAX_STEPS as MAX_DECISIONS
from difnav_sim.tasks.env import (FREE_EPISODE_PREFIX, EpisodeNotFoundError, InvalidGoalError,
                                  NoGoalError, VLNCEEnv)

RESULT_ACK_TIMEOUT_S = 2.0  # longest wait at shutdown for readers to acknowledge the last result


def describe(text):
    return ParameterDescriptor(description=text)


def same_instruction(a: str, b: str) -> bool:
    """Equal up to case and whitespace (the navigator's tokenizer ignores both)."""
    return " ".join(a.split()).casefold() == " ".join(b.split()).casefold()


def xyz(p) -> str:
    return "(" + ", ".join(f"{float(v):.2f}" for v in p) + ")"


def plural(n: int, word: str) -> str:
    return f"{n} {word}{'' if n == 1 else 's'}"


class SimulatorNode(Node):
    def __init__(self):
        super().__init__("simulator")
        self.declare_parameter("dataset", "", describe(
            "R2R-CE episode file ({split}.json.gz) or dataset directory (episodes/{split}/...); "
            "empty: the procedural default dataset, generated on first use"))
        self.declare_parameter("scenes_dir", "", describe(
            "directory the episodes' scene_id paths are relative to; empty: beside the dataset"))
        self.declare_parameter("split", "val_seen", describe(
            "dataset split to serve (with scene and no dataset: always 'scene')"))
        self.declare_parameter("scene", "", describe(
            "a mesh file (.glb/.gltf/.ply/.obj, annotations <stem>.json optional); with an empty "
            "dataset, episodes on it are generated once into $DIFNAV_DATA_DIR/scenes_cache/"))
        # dynamic: the command line's YAML reads up_axis:=y as the boolean true
        self.declare_parameter("up_axis", "auto", ParameterDescriptor(
            description="up axis of the scene mesh: auto, z or y", dynamic_typing=True))
        self.declare_parameter("scene_episodes", 20, describe("routes generated on the scene mesh"))
        default = DEFAULT_SPEC  # the observation (ObservationSpec) the parameters describe
        self.declare_parameter("width", default.width, describe("width of each view [px]"))
        self.declare_parameter("height", default.height, describe("height of each view [px]"))
        self.declare_parameter("num_views", default.num_views, describe(
            "views per panorama, evenly spaced"))
        self.declare_parameter("hfov_deg", default.hfov_deg, describe(
            "horizontal field of view per view [deg]"))
        self.declare_parameter("max_depth", default.max_depth, describe("depth clip range [m]"))
        self.declare_parameter("render_workers", 1, describe(
            "renderer processes (embreex holds the GIL, so 2 halves a panorama's time on 2 cores)"))
        self.declare_parameter("max_steps", MAX_DECISIONS, describe(
            "waypoint decisions before an episode ends without a stop; 0 also means "
            f"{MAX_DECISIONS}, DifNav's limit (VLN-CE's 500 counts low-level 0.25 m actions)"))
        self.declare_parameter("max_step_length", 0.75, describe(
            "waypoint goals farther than this [m] are clipped (and counted)"))
        self.declare_parameter("seed", 0, describe("seed of everything random in the simulator"))
        self.declare_parameter("frame_id", "odom", describe("frame of odometry and accepted goals"))
        self.declare_parameter("auto_start", True, describe(
            "start the first episode as soon as something subscribes to the panoramas (robot "
            "mode: at once)"))
        self.declare_parameter("auto_advance", False, describe(
            "start the next episode of the split when one ends (stop or max_steps)"))
        self.declare_parameter("mode", "lockstep", describe(
            "lockstep: one /odom + /panorama per executed /waypoint_goal (training, evaluation); "
            "robot: a robot's continuous streams in simulated time (cmd_vel in; /clock, odom, "
            "camera Image + CameraInfo out; see config/simulator_robot.yaml)"))
        self.declare_parameter("free_episodes", True, describe(
            "an instruction on /instruction that is not the running episode's own (a user's; "
            "evaluate and dagger send the episode's) starts a free episode where the agent "
            "stands: no goal, not scored; its end logs path length, decisions, collisions and the "
            "stop position. false: /instruction is not read and the dataset episode is scored "
            "whatever the navigator was told"))

        p = {name: self.get_parameter(name).value for name in (
            "dataset", "scenes_dir", "split", "scene", "up_axis", "scene_episodes", "width", "height",
            "num_views", "hfov_deg", "max_depth", "render_workers", "max_steps", "max_step_length", "seed", "frame_id")}
        self.frame_id = p["frame_id"]
        self.observation = ObservationSpec.from_simulator_parameters(p)  # ValueError if invalid
        dataset = p["dataset"]
        if not dataset and p["scene"]:
            from difnav_sim.tasks.dataset import SCENE_SPLIT, ensure_scene_dataset
            self.get_logger().info(f"episodes on the mesh {p['scene']} (built on first use)")
            up = "y" if p["up_axis"] is True else str(p["up_axis"])
            dataset = str(ensure_scene_dataset(p["scene"], episodes=p["scene_episodes"], seed=p["seed"], up=up))
            p["split"] = SCENE_SPLIT
        elif p["scene"]:
            self.get_logger().warning("both dataset and scene given: serving the dataset, scene ignored")
        if not dataset:
            from difnav_sim.tasks.dataset import ensure_default_dataset
            self.get_logger().info("no dataset given: using the procedural default dataset")
            dataset = str(ensure_default_dataset())
        self.env = VLNCEEnv(
            dataset, split=p["split"], scenes_dir=p["scenes_dir"] or None,
            width=self.observation.width, height=self.observation.height,
            num_views=self.observation.num_views, hfov=self.observation.hfov,
            max_depth=self.observation.max_depth,
            max_steps=p["max_steps"] or MAX_DECISIONS, max_step_length=p["max_step_length"],
            seed=p["seed"], render_workers=p["render_workers"])
        self.get_logger().info(f"serving {len(self.env.episode_ids)} episodes of split "
                               f"'{p['split']}' from {dataset}")
        mode = self.get_parameter("mode").value
        if mode not in ("lockstep", "robot"):
            raise ValueError(f"mode must be lockstep or robot, got {mode!r}")

        self.robot = None  # robot mode (difnav_sim.nodes.robot_mode.RobotMode)
        self.odom_pub = self.create_publisher(Odometry, "odom", ODOM_QOS)
        self.episode_pub = self.create_publisher(EpisodeInfo, "episode", EPISODE_QOS)
        self.result_pub = self.create_publisher(EpisodeResult, "episode_result", COMMAND_QOS)
        if mode == "lockstep":
            self.panorama_pub = self.create_publisher(Panorama, "panorama", PANORAMA_QOS)
            self.create_subscription(PoseStamped, "waypoint_goal", self.on_goal, COMMAND_QOS)
        self.create_subscription(StopDecision, "stop", self.on_stop, COMMAND_QOS)
        self.create_service(StartEpisode, "start_episode", self.on_start_episode)
        self.create_service(OracleWaypoint, "oracle_waypoint", self.on_oracle)
        self.running = False
        self.free_episodes = bool(self.get_parameter("free_episodes").value)
        self.instruction_sub = None  # made with the first episode (see the module docstring)
        self.free_count = 0
        self.observation_stamp = None  # header stamp of the last published observation
        self.repeater = ObservationRepeater(self)  # republish_period (lock-step)
        self.auto_start_timer = None
        if mode == "robot":
            from difnav_sim.nodes.robot_mode import RobotMode
            self.robot = RobotMode(self)
        if self.get_parameter("auto_start").value:
            # Lock-step: the first panorama is published once, so wait for its reader. Robot
            # mode streams continuously: the first episode starts at once.
            self.auto_start_timer = self.create_timer(0.2, self.start_when_subscribed)

    def start_when_subscribed(self):
        if self.robot is None and self.panorama_pub.get_subscription_count() == 0:
            return
        self.destroy_timer(self.auto_start_timer)
        self.auto_start_timer = None
        if not self.running:
            self.start("")

    # ----------------------------------------------------------------------------- episodes
    def start(self, episode_id: str, split: str = ""):
        if self.running:
            self.finish("new_episode")
        observation = self.env.reset(episode_id or None, split=split or None,
                                     observe=self.robot is None)
        self.running = True
        info = self.episode_info()
        self.episode_pub.publish(info)
        if self.free_episodes:
            others = "any other instruction on /instruction starts a free episode (no goal, not scored)"
        else:
            others = "other instructions are not read (free_episodes false): this goal scores the path"
        self.get_logger().info(
            f"episode {info.episode_id} in {info.scene_id}: SR and SPL score where the agent "
            f"ends against its goal {xyz((info.goal.x, info.goal.y, info.goal.z))} (success radius "
            f"{info.success_radius:.2f} m, {info.geodesic_distance:.2f} m from the start) for its "
            f"own instruction {info.instruction[:100]!r}; {others}")
        if self.robot is None:
            self.publish_observation(observation)
        else:
            self.robot.episode_started()
        if self.free_episodes and self.instruction_sub is None:
            self.instruction_sub = self.create_subscription(
                String, "instruction", self.on_instruction, COMMAND_QOS)
        return info

    def finish(self, end_reason: str, stamp=None):
        """End the running episode: publish its EpisodeResult (stamped `stamp`, default now) and
        log it. With auto_advance, an episode that ended by itself (stop, max_steps) is followed
        by the next one of the split."""
        if self.robot is not None:
            self.robot.before_end()
        metrics = self.env.end(end_reason) if not self.env.done else self.env.result(end_reason)
        self.running = False
        self.result_pub.publish(self.result_message(metrics, end_reason, stamp))
        episode = self.env.episode
        if self.env.free:
            pose = self.env.pose
            where = "stopped at" if end_reason == "stop" else "ended at"
            why = (f"max_steps: {self.env.max_steps} decisions without a stop"
                   if end_reason == "max_steps" else end_reason)
            self.get_logger().info(
                f"free episode {episode.episode_id} ended ({why}) for the instruction "
                f"{episode.instruction[:100]!r}: {plural(metrics.steps, 'decision')}, path "
                f"{metrics.trajectory_length:.2f} m, {plural(metrics.collisions, 'collision')}, "
                f"{where} {xyz(pose[:3])} facing {math.degrees(pose[3]):.0f} deg; a free episode "
                f"has no goal, so there is no success, SPL or navigation error")
        else:
            self.get_logger().info(
                f"episode {episode.episode_id} ended ({end_reason}): "
                f"SR {metrics.success:.0f} SPL {metrics.spl:.2f} NE {metrics.navigation_error:.2f} m "
                f"TL {metrics.trajectory_length:.2f} m collisions {metrics.collisions}")
        if self.get_parameter("auto_advance").value and end_reason in ("stop", "max_steps", "max_time"):
            self.start("")

    def on_instruction(self, msg: String):
        """The running episode's own instruction: scored as it is. Any other: a free episode."""
        text = msg.data.strip()
        episode = self.env.episode
        if not text or episode is None:
            return
        if self.running and not self.env.free and same_instruction(text, episode.instruction):
            if self.env.steps == 0:
                self.get_logger().info(f"instruction received: episode {episode.episode_id}'s own, "
                                       "so it is scored against its goal")
            else:
                self.get_logger().info(f"episode {episode.episode_id}'s own instruction again "
                                       f"after {plural(self.env.steps, 'decision')}: the episode "
                                       "goes on, scored against its goal")
            return
        self.start_free(text)

    def start_free(self, text: str):
        """A free episode for the instruction text, where the agent stands (see the docstring)."""
        episode = self.env.episode
        log = self.get_logger()
        republish = not self.running  # the agent's last panorama was decided on (stop) or is
        # older than its pose (max_steps): the navigator needs a new one to act on
        if self.running and not self.env.free and self.env.steps == 0:
            # Nothing was done in this episode: it is replaced, not scored (no result).
            self.env.end("new_episode")
            self.running = False
            log.info(f"instruction {text[:100]!r} is not the one episode {episode.episode_id} is "
                     f"scored for ({episode.instruction[:60]!r}): episode {episode.episode_id} is "
                     "not run, and not scored")
        elif self.running:
            if not self.env.free:
                log.info(f"instruction {text[:100]!r} is not the one episode "
                         f"{episode.episode_id} is scored for: it ends here")
            # Stamped with the last observation, before the instruction: a navigator that took
            # the instruction reads it as the end of the previous episode, not of this one.
            self.finish("new_episode", stamp=self.observation_stamp)
        else:
            log.info(f"new instruction {text[:100]!r} after episode {episode.episode_id} ended")
        self.free_count += 1
        free = self.env.start_free(text, f"{FREE_EPISODE_PREFIX}{self.free_count}")
        self.running = True
        self.episode_pub.publish(self.episode_info())
        log.info(f"free episode {free.episode_id} in {free.scene_id} for the instruction "
                 f"{text[:100]!r}: from where the agent stands {xyz(free.start_position)}, no goal, "
                 "nothing is scored; its end logs the path length, decisions, collisions and the "
                 "stop position")
        if self.robot is not None:
            self.robot.episode_started()  # the robot goes on from where it is; new time budget
        elif republish:
            self.publish_observation(self.env.observation())

    # ------------------------------------------------------------------------------ streams
    def header(self):
        if self.robot is not None:  # simulated time
            return self.robot.header()
        return Header(stamp=self.get_clock().now().to_msg(), frame_id=self.frame_id)

    def publish_observation(self, observation):
        frame, pose = observation.frame, observation.pose
        header = self.header()
        self.observation_stamp = header.stamp
        odom = Odometry(header=header, child_frame_id="base_link")
        messages.fill_pose(odom.pose.pose, pose)
        self.odom_pub.publish(odom)
        body = Header(stamp=header.stamp, frame_id="base_link")
        panorama = messages.panorama(Panorama, Image, frame, body)
        self.panorama_pub.publish(panorama)
        self.repeater.published(odom, panorama)

    def on_goal(self, msg: PoseStamped):
        if not self.running:
            self.get_logger().warning("waypoint goal without a running episode ignored",
                                      throttle_duration_sec=5.0)
            return
        if msg.header.frame_id not in ("", self.frame_id):
            self.env.reject_goal(f"unknown frame '{msg.header.frame_id}'")
            self.get_logger().warning(f"goal in unknown frame '{msg.header.frame_id}' rejected "
                                      f"(expected '{self.frame_id}')")
            self.publish_observation(self.env.observation())
            return
        goal = (msg.pose.position.x, msg.pose.position.y, msg.pose.position.z)
        q = msg.pose.orientation
        # An all-zero quaternion carries no heading; any other gives the yaw of a turn in place.
        yaw = messages.yaw_from_quaternion(q) if any((q.x, q.y, q.z, q.w)) else None
        try:
            outcome = self.env.step(goal, yaw)
        except InvalidGoalError as error:
            self.get_logger().warning(f"goal rejected: {error}")
            self.publish_observation(self.env.observation())
            return
        if outcome.clipped:
            self.get_logger().warning("goal beyond the step length clipped",
                                      throttle_duration_sec=5.0)
        if outcome.done:
            self.finish("max_steps")
        else:
            self.publish_observation(outcome.observation)

    def on_stop(self, msg: StopDecision):
        if msg.stop and self.running:
            self.finish("stop")

    # ----------------------------------------------------------------------------- services
    def on_start_episode(self, request, response):
        try:
            response.episode = self.start(request.episode_id, request.split)
            response.success, response.message = True, f"episode {response.episode.episode_id} started"
        except (EpisodeNotFoundError, KeyError, ValueError, OSError) as error:
            response.success, response.message = False, f"cannot start episode: {error}"
            self.get_logger().error(response.message)
        return response

    def on_oracle(self, request, response):
        if not self.running:
            response.success, response.message = False, "no episode is running"
            return response
        p, q = request.pose.position, request.pose.orientation
        given = any(abs(v) > 0 for v in (p.x, p.y, p.z, q.x, q.y, q.z, q.w))
        pose = (p.x, p.y, p.z, messages.yaw_from_quaternion(q)) if given else None
        radius = request.radius if request.radius > 0 else 0.5
        try:
            answer = self.env.oracle(pose, radius)
        except NoGoalError as error:
            response.success, response.message = False, f"no oracle in a free episode: {error}"
            return response
        except ValueError as error:
            response.success, response.message = False, f"oracle failed: {error}"
            return response
        response.success, response.message = True, "ok"
        response.waypoint = messages.point(Point, answer.waypoint)
        response.geodesic_distance = float(answer.geodesic_distance)
        response.stop = bool(answer.stop)
        return response

    # ----------------------------------------------------------------------------- messages
    def episode_info(self) -> EpisodeInfo:
        episode = self.env.episode
        info = EpisodeInfo(header=self.header())
        info.episode_id = str(episode.episode_id)
        info.trajectory_id = str(episode.trajectory_id)
        info.scene_id = str(episode.scene_id)
        info.scene_category = episode.scene_category or ""
        info.split = "" if self.env.free else self.env.split
        info.instruction = episode.instruction
        messages.fill_pose(info.start, (*episode.start_position, episode.start_yaw))
        info.goal = messages.point(Point, episode.goal_position)
        info.success_radius = float(episode.success_radius)
        info.geodesic_distance = float(episode.geodesic_distance)
        info.reference_path = [messages.point(Point, p) for p in episode.reference_path]
        info.max_steps = int(self.env.max_steps)
        return info

    def result_message(self, metrics, end_reason: str, stamp=None) -> EpisodeResult:
        episode = self.env.episode
        msg = EpisodeResult(header=self.header())
        if stamp is not None:
            msg.header.stamp = stamp
        msg.episode_id = str(episode.episode_id)
        msg.scene_id = str(episode.scene_id)
        msg.scene_category = episode.scene_category or ""
        msg.end_reason = end_reason
        msg.success = bool(metrics.success)
        msg.oracle_success = bool(metrics.oracle_success)
        msg.trajectory_length = float(metrics.trajectory_length)
        msg.navigation_error = float(metrics.navigation_error)
        msg.spl = float(metrics.spl)
        msg.ndtw = float(metrics.ndtw)
        msg.sdtw = float(metrics.sdtw)
        msg.collisions = int(metrics.collisions)
        msg.steps = int(metrics.steps)
        msg.rejected_goals = int(metrics.rejected_goals)
        msg.clipped_goals = int(metrics.clipped_goals)
        msg.trajectory = [messages.point(Point, p) for p in self.env.trajectory]
        return msg


def main(argv=None):
    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    signals = StopSignals()
    try:
        node = SimulatorNode()
    except KeyboardInterrupt:
        signals.restore()
        rclpy.try_shutdown()
        return 0
    except Exception as error:  # startup errors (dataset, mesh) end the process with a clear line
        signals.restore()
        print(f"simulator: cannot start: {type(error).__name__}: {error}", file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    try:
        signals.spin(node)
    finally:
        # After a signal the context is still valid: the running episode's result goes out.
        if node.running and rclpy.ok():
            node.finish("shutdown")
            # The process exits next: let reliable readers acknowledge the result first, else
            # DDS may drop it with the participant (seen under load).
            node.result_pub.wait_for_all_acked(Duration(seconds=RESULT_ACK_TIMEOUT_S))
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
