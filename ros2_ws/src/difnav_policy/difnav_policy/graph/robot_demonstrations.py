"""Robot bags of the geodesic expert driving the robot-mode simulator, standard topics only.

Test and fine-tuning data for `train --bags --robot-rig` (data.robot_bags), recorded as a robot
user records theirs: the simulator in robot mode (four_cameras rig) and waypoint_follower run as
processes; this process starts each episode, publishes its instruction, then asks the
simulator's /oracle_waypoint for the next waypoint (0.5 m ahead along the reference path),
sends it to the follower on /waypoint_goal and waits for arrival, until the oracle says stop.
Meanwhile it records, one bag per episode (rosbag2, mcap), exactly what a robot's `ros2 bag
record` would hold: each camera's Image and CameraInfo, /odom and /instruction, as the
serialized messages they arrived as (nothing of this project's own message types). Camera
frames are kept at `frame_rate` Hz of simulated time (the simulator streams 10 Hz), which is
plenty for decisions 0.5 m apart at the follower's 0.5 m/s. Each bag holds the rig's params
file as its `rig.yaml` sidecar, so `train --bags DIR` needs no --robot-rig for it.
"""

from __future__ import annotations

import math
import shutil
import time
from dataclasses import dataclass
from pathlib import Path

from tqdm import tqdm

from difnav_policy.data.robot_bags import header_stamp_ns

CAMERAS = ("front", "left", "back", "right")
ARRIVAL_TOLERANCE = 0.25  # [m], the navigator's and the follower's


def rig_topics(cameras=CAMERAS) -> dict[str, str]:
    """topic -> message type of the four_cameras rig (config/panorama_four_cameras.yaml)."""
    topics = {}
    for name in cameras:
        topics[f"/camera_{name}/color/image_raw"] = "sensor_msgs/msg/Image"
        topics[f"/camera_{name}/color/camera_info"] = "sensor_msgs/msg/CameraInfo"
        topics[f"/camera_{name}/depth/image_rect_raw"] = "sensor_msgs/msg/Image"
        topics[f"/camera_{name}/depth/camera_info"] = "sensor_msgs/msg/CameraInfo"
    return topics


def stamp_ns(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def keep_frame(stamp_ns: int, frame_rate: float) -> bool:
    """Whether a camera frame stamped stamp_ns (on the simulator's 10 Hz grid) is recorded."""
    period_ns = round(1e9 / frame_rate)
    return (stamp_ns + period_ns // 10) % period_ns < period_ns // 5


@dataclass
class DemonstrationStats:
    episodes: int = 0
    waypoints: int = 0
    failures: int = 0
    wall_s: float = 0.0


class Recorder:
    """Raw subscriptions of the rig, odometry and instruction topics into one bag at a time."""

    def __init__(self, node, frame_rate: float):
        from rclpy.qos import qos_profile_sensor_data

        from difnav_common.qos import COMMAND_QOS
        from difnav_policy.data.bags import get_episode_typestore

        self.node, self.frame_rate = node, frame_rate
        self.typestore = get_episode_typestore()
        self.topics = {**rig_topics(), "/odom": "nav_msgs/msg/Odometry",
                       "/instruction": "std_msgs/msg/String"}
        self.writer = None
        self.connections = {}
        self.since_ns = 0
        self.messages = 0
        for topic, msgtype in self.topics.items():
            cls = self._message_class(msgtype)
            qos = COMMAND_QOS if topic == "/instruction" else qos_profile_sensor_data
            node.create_subscription(cls, topic, lambda data, t=topic: self._on_message(t, data),
                                     qos, raw=True)

    @staticmethod
    def _message_class(msgtype: str):
        import importlib

        package, _, name = msgtype.split("/")
        return getattr(importlib.import_module(f"{package}.msg"), name)

    def open(self, path: Path, since_ns: int) -> None:
        from rosbags.rosbag2 import Writer
        from rosbags.rosbag2.enums import StoragePlugin

        self.writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
        self.writer.open()
        self.connections = {topic: self.writer.add_connection(topic, msgtype, typestore=self.typestore)
                            for topic, msgtype in self.topics.items()}
        self.since_ns = since_ns

    def close(self) -> None:
        if self.writer is not None:
            self.writer.close()
        self.writer = None

    def _on_message(self, topic: str, data: bytes) -> None:
        if self.writer is None:
            return
        if topic == "/instruction":
            stamp = self.since_ns
        else:
            stamp = header_stamp_ns(data)
            if stamp < self.since_ns:
                return  # before the episode's start (the robot was elsewhere)
            if "camera" in topic and not keep_frame(stamp, self.frame_rate):
                return
        self.writer.write(self.connections[topic], stamp, bytes(data))
        self.messages += 1


def record(dataset: Path, split: str, episode_ids: list[str], out: Path, frame_rate: float = 2.0,
           seed: int = 0, timeout: float = 300.0, waypoint_timeout: float = 15.0) -> DemonstrationStats:
    """One robot bag per episode under out/<episode id>/ (an existing complete bag is kept)."""
    import rclpy
    from geometry_msgs.msg import PoseStamped
    from nav_msgs.msg import Odometry
    from rclpy.node import Node
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import String

    from difnav_common.qos import COMMAND_QOS, ROBOT_SENSOR_QOS, sensor_reader_qos
    from difnav_msgs.msg import EpisodeResult, StopDecision
    from difnav_msgs.srv import OracleWaypoint, StartEpisode
    from difnav_policy.graph.stack import Stack, config_file, params_file_args

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    stats = DemonstrationStats()
    began = time.monotonic()
    with Stack(out / "logs", private_domain=True) as stack:
        stack.start("simulator", "difnav_sim", "simulator",
                    extra_args=params_file_args(config_file("difnav_sim", "simulator_robot.yaml")),
                    params={"mode": "robot", "dataset": str(dataset), "split": split,
                            "auto_start": False, "seed": seed, "max_steps": 200,
                            "max_episode_time": timeout})
        stack.start("waypoint_follower", "difnav_policy", "waypoint_follower",
                    extra_args=params_file_args(config_file("difnav_policy", "waypoint_follower.yaml")),
                    params={"use_sim_time": True})
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor

        context = Context()
        rclpy.init(context=context, domain_id=stack.domain_id)
        node = Node("difnav_robot_demonstrations", context=context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        state = {"odom": None, "clock_ns": 0, "results": []}
        node.create_subscription(Odometry, "/odom", lambda m: state.__setitem__("odom", m), sensor_reader_qos())
        node.create_subscription(Clock, "/clock", lambda m: state.__setitem__(
            "clock_ns", m.clock.sec * 1_000_000_000 + m.clock.nanosec), ROBOT_SENSOR_QOS)
        node.create_subscription(EpisodeResult, "episode_result", state["results"].append, COMMAND_QOS)
        goal_pub = node.create_publisher(PoseStamped, "waypoint_goal", COMMAND_QOS)
        stop_pub = node.create_publisher(StopDecision, "stop", COMMAND_QOS)
        instruction_pub = node.create_publisher(String, "instruction", COMMAND_QOS)
        start = node.create_client(StartEpisode, "start_episode")
        oracle = node.create_client(OracleWaypoint, "oracle_waypoint")
        recorder = Recorder(node, frame_rate)

        def spin_until(predicate, seconds):
            deadline = time.monotonic() + seconds
            while not predicate() and time.monotonic() < deadline:
                stack.check()
                executor.spin_once(timeout_sec=0.05)
            return predicate()

        def call(client, request, seconds=10.0):
            future = client.call_async(request)
            if not spin_until(future.done, seconds):
                client.remove_pending_request(future)
                raise TimeoutError(f"{client.srv_name} did not answer in {seconds:.0f} s")
            return future.result()

        def distance_to(goal):
            p = state["odom"].pose.pose.position
            return math.hypot(p.x - goal.x, p.y - goal.y)

        try:
            if not spin_until(lambda: start.service_is_ready() and oracle.service_is_ready()
                              and goal_pub.get_subscription_count() > 0, 180):
                raise TimeoutError("the robot-mode simulator and the follower did not come up in 180 s")
            for episode_id in tqdm(episode_ids, desc=f"robot demonstrations {split}", unit="episode"):
                bag = out / f"episode_{episode_id}"
                if (bag / "metadata.yaml").exists():
                    continue
                response = call(start, StartEpisode.Request(episode_id=str(episode_id), split=split))
                if not response.success:
                    tqdm.write(f"episode {episode_id}: {response.message}")
                    stats.failures += 1
                    continue
                started_ns = state["clock_ns"]
                # odometry of the episode's start (the simulator streams once an episode runs)
                if not spin_until(lambda: state["odom"] is not None and state["clock_ns"] > started_ns
                                  and stamp_ns(state["odom"]) > started_ns, 30):
                    raise TimeoutError(f"episode {episode_id}: no odometry after its start")
                state["results"].clear()
                recorder.open(bag, state["clock_ns"])
                try:
                    instruction_pub.publish(String(data=response.episode.instruction))
                    for _ in range(200):
                        answer = call(oracle, OracleWaypoint.Request(pose=state["odom"].pose.pose, radius=0.5))
                        if not answer.success:
                            raise RuntimeError(f"episode {episode_id}: oracle: {answer.message}")
                        if answer.stop:
                            break
                        goal = PoseStamped()
                        goal.header.frame_id = "odom"
                        goal.header.stamp.sec, goal.header.stamp.nanosec = divmod(state["clock_ns"], 1_000_000_000)
                        goal.pose.position = answer.waypoint
                        goal.pose.orientation.w = 1.0
                        goal_pub.publish(goal)
                        stats.waypoints += 1
                        spin_until(lambda: distance_to(answer.waypoint) <= ARRIVAL_TOLERANCE, waypoint_timeout)
                    stop = StopDecision(stop=True)
                    stop.header.frame_id = "odom"
                    stop_pub.publish(stop)
                    spin_until(lambda: bool(state["results"]), 20)
                    spin_until(lambda: False, 0.5)  # the last frames at the goal
                finally:
                    recorder.close()
                shutil.copy(config_file("difnav_policy", "panorama_four_cameras.yaml"), bag / "rig.yaml")
                stats.episodes += 1
        finally:
            executor.remove_node(node)
            node.destroy_node()
            context.try_shutdown()
    stats.wall_s = time.monotonic() - began
    return stats
