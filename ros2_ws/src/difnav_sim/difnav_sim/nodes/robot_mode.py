"""The simulator node's robot mode (`mode:=robot`): the streams of a robot instead of lock-step.

The core is difnav_sim.robot_mode (RobotSim, Pacer: plain Python); this module declares its
parameters, translates messages and runs the loop. With mode robot the simulator node
- subscribes cmd_vel (geometry_msgs/Twist: linear.x, angular.z; best effort, so it matches any
  publisher) and integrates it in simulated time through the lock-step collision model;
- publishes /clock (rosgraph_msgs/Clock) every physics step: it is the time source of every
  node run with use_sim_time:=true, and every message it sends is stamped with simulated time;
- publishes odom (nav_msgs/Odometry, frame `frame_id`, child base_link, 50 Hz of simulated time;
  the twist is the motion actually made) and, per camera of the rig, sensor_msgs/Image (rgb8,
  depth 32FC1 in metres) and sensor_msgs/CameraInfo (K of the ideal pinhole, plumb_bob with zero
  distortion) at 10 Hz of simulated time, on the topics of difnav_policy's
  config/panorama_four_cameras.yaml (or panorama_equirect.yaml), all cameras of a frame with
  one stamp;
- serves /start_episode, /oracle_waypoint, /episode, /episode_result and /instruction exactly as
  lock-step; /stop (stop=true) ends and scores the episode; the navigator's /waypoint_goal is
  not executed (the waypoint_follower turns goals into cmd_vel), only counted as decisions;
- publishes no /panorama (the panorama_assembler builds it from the cameras).

Timing: the loop runs on a steady wall-clock timer; each call runs the physics ticks that are
due so that simulated time goes at most real_time_factor x real time (Pacer), and each tick
publishes /clock first, then odometry and camera frames when due. A machine too slow for the
factor makes the simulation slower, never jumpy; the achieved factor and rates are logged every
LOG_PERIOD seconds. The physics, the sensor stamps and rates are exact in simulated time whatever
the load; what the load can still change is how much simulated time passes while another node
computes (its wall-clock latency x the achieved factor): a factor below 1 gives slow nodes (the
navigator's decisions) more simulated time. Measured on a loaded 2-core machine with the default
rig (four 160x120 cameras, about 8 ms per frame) and the panorama_assembler running: factor 1.00,
odom 50 Hz, cameras 10 Hz; real_time_factor 0 (unlimited): about 3.5 x real time.
"""

from __future__ import annotations

import math
import time

from geometry_msgs.msg import PoseStamped, Twist
from nav_msgs.msg import Odometry
from rclpy.clock import Clock, ClockType
from rclpy.time import Time
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import CameraInfo, Image
from std_msgs.msg import Header

from difnav_sim.nodes import messages
from difnav_common.parameters import declare
from difnav_common.qos import COMMAND_QOS, CMD_VEL_READER_QOS, ROBOT_SENSOR_QOS
from difnav_sim.rendering.cameras import CAMERA_HEIGHT, CameraSpec
from difnav_sim.robot_mode import NS, SECONDS_PER_DECISION, Pacer, RobotConfig, RobotSim

RIGS = ("cameras", "rotate", "equirect")
FOUR_CAMERAS = ["front", "left", "back", "right"]
LOG_PERIOD = 10.0  # wall seconds between two rate reports
# Camera streams and /clock: keep the newest only; reliable publishers match reliable and
# best-effort readers alike (the panorama_assembler reads best effort).


def stamp(time_ns: int):
    """builtin_interfaces/Time of a simulated time [ns]."""
    return Time(nanoseconds=int(time_ns)).to_msg()


class _Camera:
    """A camera of the rig with its publishers and constant CameraInfo."""

    def __init__(self, spec: CameraSpec, frame_id: str, topics: dict, node):
        self.spec, self.frame_id = spec, frame_id
        self.publishers = {}
        for kind, topic in topics.items():
            if topic:
                message = CameraInfo if kind.endswith("info") else Image
                self.publishers[kind] = node.create_publisher(message, topic, ROBOT_SENSOR_QOS)
        self.topics = {k: t for k, t in topics.items() if t}
        self.info = None
        if spec.model == "pinhole":
            fx, fy, cx, cy = spec.intrinsics()
            info = CameraInfo(width=spec.width, height=spec.height, distortion_model="plumb_bob")
            info.d = [0.0] * 5
            info.k = [fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0]
            info.r = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
            info.p = [fx, 0.0, cx, 0.0, 0.0, fy, cy, 0.0, 0.0, 0.0, 1.0, 0.0]
            self.info = info

    def publish(self, frame, time_ns: int) -> None:
        header = Header(stamp=stamp(time_ns), frame_id=self.frame_id)
        pubs = self.publishers
        if self.info is not None:  # first: a reader then has the calibration of the images
            self.info.header = header
            for kind in ("rgb_info", "depth_info"):
                if kind in pubs:
                    pubs[kind].publish(self.info)
        if "rgb" in pubs:
            pubs["rgb"].publish(messages.image(Image, frame.rgb, "rgb8", header))
        if "depth" in pubs:
            pubs["depth"].publish(messages.image(Image, frame.depth, "32FC1", header))


class RobotMode:
    """Robot mode of a SimulatorNode (see the module docstring)."""

    def __init__(self, node):
        self.node = node
        log = node.get_logger()
        p = self._declare
        self.rig = p("rig", "cameras", "robot mode's camera rig: cameras (the pinhole cameras named "
                     "by `cameras`, by default four at 0, 90, 180, 270 deg: difnav_policy's "
                     "config/panorama_four_cameras.yaml), rotate (one forward camera, `cameras` "
                     "defaults to [front]) or equirect (one 360 camera, `equirect.*`: "
                     "config/panorama_equirect.yaml)")
        if self.rig not in RIGS:
            raise ValueError(f"rig must be one of {', '.join(RIGS)}, got {self.rig!r}")
        config = RobotConfig(
            physics_step=p("physics_step", 0.02, "simulated seconds per physics tick; each tick "
                           "integrates cmd_vel through the collision model and publishes /clock"),
            odom_rate=p("odom_rate", 50.0, "odometry rate [Hz of simulated time], rounded to "
                        "whole physics ticks"),
            camera_rate=p("camera_rate", 10.0, "camera frame rate [Hz of simulated time], "
                          "rounded to whole physics ticks"),
            command_timeout=p("cmd_vel_timeout", 0.5, "a cmd_vel older than this [s of simulated "
                              "time] (or none yet) means zero velocity"),
            max_linear_velocity=p("max_linear_velocity", 1.0, "the base's |linear.x| limit "
                                  "[m/s]; commands beyond it are clipped"),
            max_angular_velocity=p("max_angular_velocity", 2.0, "the base's |angular.z| limit "
                                   "[rad/s]; commands beyond it are clipped"),
            camera_height=p("camera_height", CAMERA_HEIGHT, "height of the rig's reference "
                            "point above the floor [m]; a camera's z adds to it (1.25: the "
                            "lock-step panorama's camera)"),
            max_depth=float(node.get_parameter("max_depth").value),
            trajectory_spacing=p("trajectory_spacing", 0.25, "a trajectory point is recorded "
                                 "each time the robot is this far [m] from the last one (VLN-CE's "
                                 "0.25 m step); path length, nDTW and OSR are computed from them"),
            collision_gap=p("collision_gap", 0.5, "contacts with walls less than this apart [s "
                            "of simulated time] count as one collision"),
            max_episode_time=p("max_episode_time", 0.0, "an episode ends (end_reason max_time) "
                               "after this long [s of simulated time]; 0: max_steps x "
                               f"{SECONDS_PER_DECISION:g} s"))
        factor = p("real_time_factor", 1.0, "simulated time runs at most this many times as fast "
                   "as the wall clock (slower when the machine cannot keep up); <= 0: as fast as "
                   "possible (then results depend on how fast the other nodes are)")
        self.cameras = self._cameras()
        self.sim = RobotSim(node.env, [c.spec for c in self.cameras], config)
        self.pacer = Pacer(config.physics_step, factor)
        self.frame_id = node.frame_id
        self.clock_pub = node.create_publisher(ClockMsg, "/clock", ROBOT_SENSOR_QOS)
        node.create_subscription(Twist, "cmd_vel", self.on_cmd_vel, CMD_VEL_READER_QOS)
        node.create_subscription(PoseStamped, "waypoint_goal", self.on_goal, COMMAND_QOS)
        if node.get_parameter("use_sim_time").value:
            log.warning("use_sim_time is true, but in robot mode the simulator is the clock: its "
                        "loop runs on the wall clock and it stamps everything with its own time")
        self.steady = Clock(clock_type=ClockType.STEADY_TIME)
        period = config.physics_step / factor / 2 if factor > 0 else 0.0
        self.timer = node.create_timer(max(period, 0.001) if factor > 0 else 0.0, self.on_timer,
                                       clock=self.steady)
        self.stats = {"wall": time.monotonic(), "sim": 0, "odom": 0, "frames": 0, "ticks": 0,
                      "render": 0.0}
        self.last_bad_log = -math.inf
        self.odometry_count = self.frame_count = 0
        rig = "; ".join(f"{c.spec.name}: {c.spec.model} {c.spec.width}x{c.spec.height}"
                        + (f" hfov {math.degrees(c.spec.hfov):g} deg" if c.spec.model == "pinhole" else "")
                        + f" yaw {math.degrees(c.spec.yaw):g} deg on " + ", ".join(c.topics.values())
                        for c in self.cameras)
        budget = (f"{config.max_episode_time:g} s" if config.max_episode_time
                  else f"max_steps x {SECONDS_PER_DECISION:g} s")
        pace = f"at most {factor:g} x real time" if factor > 0 else "as fast as possible"
        log.info(f"robot mode: cmd_vel -> physics every {config.physics_step * 1e3:g} ms, odom at "
                 f"{1.0 / (config.odom_every * config.physics_step):g} Hz, cameras at "
                 f"{1.0 / (config.camera_every * config.physics_step):g} Hz of simulated time on "
                 f"/clock, {pace}; rig {self.rig}: {rig}; episodes end on /stop, after max_steps "
                 f"decisions or {budget} of simulated time")

    # ----------------------------------------------------------------------------- parameters
    def _declare(self, name, default, description):
        return declare(self.node, name, default, description)

    def _pose(self, prefix, default_yaw_deg):
        p = self._declare
        return dict(
            x=p(f"{prefix}.x", 0.0, "position on base_link [m] (forward)"),
            y=p(f"{prefix}.y", 0.0, "position on base_link [m] (left)"),
            z=p(f"{prefix}.z", 0.0, "height above the rig's reference (camera_height) [m]"),
            yaw=math.radians(p(f"{prefix}.yaw_deg", float(default_yaw_deg), "heading of the "
                               "optical axis on base_link [deg], counter-clockwise from +x")),
            pitch=math.radians(p(f"{prefix}.pitch_deg", 0.0, "tilt [deg], positive looks down")),
            roll=math.radians(p(f"{prefix}.roll_deg", 0.0, "roll about the optical axis [deg]")))

    def _cameras(self) -> list[_Camera]:
        p = self._declare
        if self.rig == "equirect":
            rgb = p("equirect.rgb_topic", "/camera_360/image_raw", "equirectangular colour images "
                    "(360 x 180 deg, centre column forward, rgb8); empty: none")
            depth = p("equirect.depth_topic", "/camera_360/depth/image_raw", "equirectangular "
                      "depth images, ranges in metres (32FC1); empty: none")
            spec = CameraSpec("equirect", model="equirect",
                              width=p("equirect.width", 256, "image width [px] (360 deg)"),
                              height=p("equirect.height", 128, "image height [px] (180 deg)"),
                              rgb=bool(rgb), depth=bool(depth), **self._pose("equirect", 0.0))
            return [_Camera(spec, "camera_360_link", {"rgb": rgb, "depth": depth}, self.node)]
        default = ["front"] if self.rig == "rotate" else FOUR_CAMERAS
        names = list(p("cameras", default, "camera names (rig cameras or rotate); each has "
                       "<name>.rgb_topic, .rgb_info_topic, .depth_topic, .depth_info_topic, .x, "
                       ".y, .z, .yaw_deg (default: evenly spaced counter-clockwise from the "
                       "front), .pitch_deg, .roll_deg, .hfov_deg, .width, .height"))
        if not names or len(set(names)) != len(names) or "equirect" in names:
            raise ValueError(f"cameras must be unique names other than 'equirect', got {names}")
        cameras = []
        for index, name in enumerate(names):
            topics = {
                "rgb": p(f"{name}.rgb_topic", f"/camera_{name}/color/image_raw",
                         "colour images (rgb8); empty: none"),
                "rgb_info": p(f"{name}.rgb_info_topic", f"/camera_{name}/color/camera_info",
                              "CameraInfo of the colour images; empty: none"),
                "depth": p(f"{name}.depth_topic", f"/camera_{name}/depth/image_rect_raw",
                           "depth images (32FC1, z-depth in metres, registered to colour); "
                           "empty: none"),
                "depth_info": p(f"{name}.depth_info_topic", f"/camera_{name}/depth/camera_info",
                                "CameraInfo of the depth images; empty: none"),
            }
            spec = CameraSpec(
                name, width=p(f"{name}.width", 160, "image width [px]"),
                height=p(f"{name}.height", 120, "image height [px]"),
                hfov=math.radians(p(f"{name}.hfov_deg", 90.0, "horizontal field of view [deg] "
                                    "(square pixels, centred principal point, no distortion)")),
                rgb=bool(topics["rgb"]), depth=bool(topics["depth"]),
                **self._pose(name, index * 360.0 / len(names)))
            cameras.append(_Camera(spec, f"camera_{name}_optical_frame", topics, self.node))
        return cameras

    # ----------------------------------------------------------------------------- inputs
    def on_cmd_vel(self, msg: Twist) -> None:
        if not self.sim.command(msg.linear.x, msg.angular.z):
            now = time.monotonic()
            if now - self.last_bad_log >= 5.0:
                self.last_bad_log = now
                self.node.get_logger().warning(
                    f"cmd_vel ignored: not finite (linear.x {msg.linear.x}, angular.z "
                    f"{msg.angular.z}); the last valid command stands until cmd_vel_timeout")

    def on_goal(self, msg: PoseStamped) -> None:
        """A decision of the navigator: counted (steps, max_steps), not executed."""
        node = self.node
        if not node.running:
            return
        p, q = msg.pose.position, msg.pose.orientation
        finite = all(math.isfinite(v) for v in (p.x, p.y, p.z, q.x, q.y, q.z, q.w))
        if msg.header.frame_id not in ("", node.frame_id) or not finite:
            node.env.reject_goal("robot mode")
            return
        if self.sim.count_decision():
            node.finish("max_steps")

    # ----------------------------------------------------------------------------- episodes
    def episode_started(self) -> None:
        self.sim.episode_started()
        odometry = self.sim.odometry()
        if odometry is not None:
            self.publish_odometry(odometry, self.sim.time_ns)

    def before_end(self) -> None:
        self.sim.finish_trajectory()

    def header(self) -> Header:
        return Header(stamp=stamp(self.sim.time_ns), frame_id=self.frame_id)

    # ----------------------------------------------------------------------------- the loop
    def on_timer(self) -> None:
        wall = time.monotonic()
        for _ in range(self.pacer.due(wall, self.sim.time)):
            self.step()
        self.report(wall)

    def step(self) -> None:
        node = self.node
        tick = self.sim.tick()
        self.clock_pub.publish(ClockMsg(clock=stamp(tick.time_ns)))
        if tick.odometry is not None:
            self.publish_odometry(tick.odometry, tick.time_ns)
        if tick.frames is not None:
            for camera, frame in zip(self.cameras, tick.frames):
                camera.publish(frame, tick.time_ns)
            self.frame_count += 1
            node.observation_stamp = stamp(tick.time_ns)
        if tick.timed_out and node.running:
            node.get_logger().info(f"episode {node.env.episode.episode_id}: time budget of "
                                   f"{self.sim.time_budget():g} s reached")
            node.finish("max_time")

    def publish_odometry(self, odometry, time_ns: int) -> None:
        msg = Odometry(header=Header(stamp=stamp(time_ns), frame_id=self.frame_id),
                       child_frame_id="base_link")
        messages.fill_pose(msg.pose.pose, odometry.pose)
        msg.twist.twist.linear.x, msg.twist.twist.linear.y = (float(v) for v in odometry.linear)
        msg.twist.twist.angular.z = float(odometry.angular)
        self.node.odom_pub.publish(msg)
        self.odometry_count += 1

    def report(self, wall: float) -> None:
        s = self.stats
        elapsed = wall - s["wall"]
        if elapsed < LOG_PERIOD:
            return
        sim = (self.sim.time_ns - s["sim"]) / NS
        frames = self.frame_count - s["frames"]
        render = self.sim.render_seconds - s["render"]
        self.node.get_logger().info(
            f"robot mode: real-time factor {sim / elapsed:.2f} (asked {self.pacer.factor:g}); "
            f"per wall second: odom {(self.odometry_count - s['odom']) / elapsed:.1f}, camera "
            f"frames {frames / elapsed:.1f} (render {render / max(frames, 1) * 1e3:.1f} ms each); "
            f"simulated time {self.sim.time:.1f} s")
        self.stats = {"wall": wall, "sim": self.sim.time_ns, "odom": self.odometry_count,
                      "frames": self.frame_count, "render": self.sim.render_seconds}
