"""panorama_assembler: a robot's standard cameras -> difnav_msgs/Panorama on /panorama.

Thin ROS wrapper around difnav_policy.robot.assembler (the geometry, the precomputed maps, the
fill and coverage conventions) and difnav_policy.robot.sync (an approximate-time synchroniser in
plain Python: message_filters is not in the pip wheels). Imports no difnav_sim: a robot installs
difnav_msgs, difnav_common and difnav_policy only.

Modes (parameter `mode`):
- cameras: N pinhole cameras named by `cameras`; each has a colour stream, an optional depth
  stream and their CameraInfo topics, and a pose on base_link (`<name>.yaw_deg`, ...).
  Parameter files: config/panorama_four_cameras.yaml.
- equirect: one equirectangular 360 camera (`equirect.rgb_topic`, optional `equirect.depth_topic`
  whose values are ranges); no CameraInfo needed. Parameter file: config/panorama_equirect.yaml.
- rotate: one camera (`cameras: [front]`) on a robot that turns in place before each decision
  (difnav_policy.robot.rotate): after an /instruction, and after each /waypoint_goal once the
  robot has arrived and stands still, the node commands a full turn on /cmd_vel
  (`rotate.angular_velocity`), takes each view from the frame that looked closest to its heading
  by /odom yaw, and publishes the panorama at the end of the turn. Nothing after a /stop until
  the next instruction. Parameter file: config/panorama_rotate.yaml; run waypoint_follower with
  publish_zero_when_idle:=false so that the two do not both command an idle robot.

Every image stream (colour and depth of every camera) is synchronised by header stamp within
`slop`; the Panorama's header stamp is the mean of the set's stamps, its frame `frame_id`
(base_link). The maps are rebuilt whenever a calibration (or, for equirect and hfov fallbacks,
an image size) changes; each build logs the per-view coverage and publishes it on ~/coverage
(std_msgs/Float32MultiArray, one value per view in heading order, transient local).

QoS: image and CameraInfo subscriptions are best effort and volatile (they match reliable and
best-effort camera drivers alike); /panorama is published reliable and transient local with
depth 1, which matches both of the navigator's readers (its default reliable / transient-local
one and its sensor_qos best-effort one).

Robustness: an image with an unknown encoding, inconsistent fields or a size that differs from
its CameraInfo, an uncalibrated CameraInfo (K = 0), a missing CameraInfo, NaN depth and stamps
that jump back each give a clear throttled log line and drop what they concern; the node keeps
running. SIGINT / SIGTERM stop it cleanly (exit status 0) after the running callback.
"""

from __future__ import annotations

import array
import bisect
import collections
import math
import re
import time
import traceback

import numpy as np
from geometry_msgs.msg import PoseStamped, Twist
from nav_msgs.msg import Odometry
from rclpy.exceptions import ParameterException
from rclpy.node import Node
from sensor_msgs.msg import CameraInfo, Image
from std_msgs.msg import Float32MultiArray, MultiArrayDimension, String

from difnav_common.observation import yaw_from_quaternion
from difnav_common.parameters import declare
from difnav_common.qos import (CAMERA_QOS, CMD_VEL_PUBLISHER_QOS, COMMAND_QOS, PANORAMA_QOS,
                              STATUS_QOS, sensor_reader_qos)
from difnav_common.signals import run_node
from difnav_msgs.msg import Panorama, StopDecision
from difnav_policy.robot.assembler import (DEFAULT_FILL, FILLS, AssemblerInputError, CameraPose,
                                           EquirectCamera, PinholeCamera, SourceCamera,
                                           SourceImage, ViewSpec, build_maps)
from difnav_policy.robot.rotate import RotateCapture, RotateConfig, wrap
from difnav_policy.robot.sync import ApproximateTimeSync

LOG_PERIOD = 5.0  # seconds between two log lines of one kind
MODES = ("cameras", "equirect", "rotate")
ODOMETRY_HISTORY = 500  # rotate: odometry yaws kept to date the frames (10 s at 50 Hz)
NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")


class _Throttle:
    """One log line per key and period (wall time: a simulated clock may jump)."""

    def __init__(self, logger, period: float = LOG_PERIOD):
        self.logger, self.period, self.last = logger, period, {}

    def __call__(self, key, text: str, level: str = "warning") -> None:
        now = time.monotonic()
        if now - self.last.get(key, -math.inf) >= self.period:
            self.last[key] = now
            getattr(self.logger, level)(text)


class _Stream:
    """One image stream: a camera's colour or depth images (and their CameraInfo)."""

    def __init__(self, index: int, camera: int, name: str, kind: str, topic: str,
                 info_topic: str | None, fallback_hfov: float):
        self.index, self.camera, self.name, self.kind = index, camera, name, kind
        self.topic, self.info_topic, self.fallback_hfov = topic, info_topic, fallback_hfov
        self.calibration: PinholeCamera | None = None
        self.image_size: tuple[int, int] | None = None
        self.images = 0

    @property
    def label(self) -> str:
        return f"{self.name} {self.kind} ({self.topic})"

    def model(self, equirect: bool):
        if equirect:
            return None if self.image_size is None else EquirectCamera(*self.image_size)
        if self.calibration is not None:
            return self.calibration
        if self.fallback_hfov > 0 and self.image_size is not None:
            return PinholeCamera.from_hfov(*self.image_size, self.fallback_hfov)
        return None


def stamp_ns(header) -> int:
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


class PanoramaAssemblerNode(Node):
    def __init__(self, **kwargs):
        super().__init__("panorama_assembler", **kwargs)
        self.throttle = _Throttle(self.get_logger())
        p = self._declare
        mode = p("mode", "cameras", "cameras: N pinhole cameras (`cameras`); equirect: one "
                 "equirectangular 360 camera (`equirect.*`); rotate: one camera, the robot "
                 "turning in place before each decision (`rotate.*`)")
        num_views = p("num_views", 12, "views of the panorama, at headings i * 360 / num_views "
                      "deg counter-clockwise from base_link +x (the checkpoint's)")
        hfov_deg = p("hfov_deg", 90.0, "horizontal (and, square pixels, vertical per pixel) "
                     "field of view of every view [deg] (the checkpoint's: 90)")
        width = p("width", 64, "view width [px] (the checkpoint's rgb_hw)")
        height = p("height", 64, "view height [px] (the checkpoint's rgb_hw)")
        max_depth = p("max_depth", 10.0, "depth is clipped to this [m]; uncovered pixels and "
                      "invalid depth read as max_depth (the checkpoint's max_depth)")
        self.slop = p("slop", 0.05, "the stamps of one synchronised set of images (every colour "
                      "and depth stream) span at most this [s]")
        queue_size = p("queue_size", 10, "images kept per stream while waiting for a match")
        self.projection_distance = p(
            "projection_distance", 3.0, "camera offsets: rays are matched as if the scene were a "
            "sphere of this radius [m] around the panorama origin (base_link x, y at the cameras' "
            "mean height); 0: at infinity (offsets ignored for sampling, still used for depth)")
        self.rgb_supersample = p("rgb_supersample", 1, "colour samples per pixel and axis, "
                                 "averaged (1: nearest neighbour, like the renderer's one ray "
                                 "per pixel); depth is always nearest")
        self.fill = p("fill", DEFAULT_FILL, "what pixels no camera covers read: nearest (the "
                      "nearest covered pixel of the same view: the top and bottom bands of 4:3 "
                      "cameras continue the ceiling and floor) or miss (rgb 0, depth max_depth, "
                      "as a ray that hits nothing in the simulator)")
        self.frame_id = p("frame_id", "base_link", "frame_id of the published panorama")
        if self.fill not in FILLS:
            raise ValueError(f"fill must be one of {', '.join(FILLS)}, got {self.fill!r}")
        if mode not in MODES:
            raise ValueError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")
        if self.rgb_supersample < 1:
            raise ValueError(f"rgb_supersample must be >= 1, got {self.rgb_supersample}")
        self.view = ViewSpec(num_views=num_views, width=width, height=height,
                             hfov=math.radians(hfov_deg), max_depth=max_depth)
        self.equirect = mode == "equirect"
        self.cameras, self.streams = (self._equirect_streams() if self.equirect
                                      else self._camera_streams(["front"] if mode == "rotate" else None))
        self.rotate = self._rotate_capture() if mode == "rotate" else None
        self.sync = ApproximateTimeSync(len(self.streams), self.slop, queue_size,
                                        on_jump=self._on_jump)
        self.maps = None
        self.maps_key = None
        self.published = 0
        self.last_published = time.monotonic()
        self.started = time.monotonic()

        self.publisher = self.create_publisher(Panorama, "panorama", PANORAMA_QOS)
        self.coverage_publisher = self.create_publisher(
            Float32MultiArray, "~/coverage", STATUS_QOS)
        for stream in self.streams:
            self.create_subscription(Image, stream.topic,
                                     lambda msg, s=stream: self._guarded(self._on_image, s, msg),
                                     CAMERA_QOS)
            if stream.info_topic:
                self.create_subscription(
                    CameraInfo, stream.info_topic,
                    lambda msg, s=stream: self._guarded(self._on_info, s, msg), CAMERA_QOS)
        if self.rotate is not None:
            self.yaws = collections.deque(maxlen=ODOMETRY_HISTORY)
            self.cmd_vel = self.create_publisher(Twist, "cmd_vel", CMD_VEL_PUBLISHER_QOS)
            self.create_subscription(Odometry, "odom", lambda msg: self._guarded(self._on_odometry, None, msg),
                                     sensor_reader_qos())
            self.create_subscription(String, "instruction", lambda msg: self.rotate.instruction(
                self._now()), COMMAND_QOS)
            self.create_subscription(PoseStamped, "waypoint_goal", lambda msg: self.rotate.waypoint(
                (msg.pose.position.x, msg.pose.position.y), self._now()), COMMAND_QOS)
            self.create_subscription(StopDecision, "stop", lambda msg: msg.stop and self.rotate.stopped(),
                                     COMMAND_QOS)
        self.create_timer(LOG_PERIOD, lambda: self._guarded(self._report, None, None))
        lines = [f"{s.label}" + (f", CameraInfo {s.info_topic}" if s.info_topic else "")
                 for s in self.streams]
        self.get_logger().info(
            f"assembling {num_views} views of {width}x{height}, hfov {hfov_deg:g} deg, "
            f"max_depth {max_depth:g} m from {len(self.cameras)} camera(s), slop {self.slop:g} s: "
            + "; ".join(lines))

    # --- parameters --------------------------------------------------------------------------
    def _declare(self, name, default, description):
        return declare(self, name, default, description)

    def _pose(self, prefix: str, default_yaw_deg: float) -> CameraPose:
        p = self._declare
        return CameraPose(
            x=p(f"{prefix}.x", 0.0, "position on base_link [m] (forward)"),
            y=p(f"{prefix}.y", 0.0, "position on base_link [m] (left)"),
            z=p(f"{prefix}.z", 0.0, "position on base_link [m] (up)"),
            yaw=math.radians(p(f"{prefix}.yaw_deg", float(default_yaw_deg),
                               "heading of the optical axis on base_link [deg], counter-clockwise "
                               "from +x (0 front, 90 left)")),
            pitch=math.radians(p(f"{prefix}.pitch_deg", 0.0,
                                 "tilt [deg], positive looks down (REP 103)")),
            roll=math.radians(p(f"{prefix}.roll_deg", 0.0, "roll about the optical axis [deg]")))

    def _rotate_capture(self) -> RotateCapture:
        if len(self.cameras) != 1:
            raise ValueError(f"mode rotate turns one camera; `cameras` names {len(self.cameras)}")
        p = self._declare
        defaults = RotateConfig()
        return RotateCapture(RotateConfig(
            num_views=self.view.num_views,
            angular_velocity=p("rotate.angular_velocity", defaults.angular_velocity,
                               "turning speed of a capture [rad/s], counter-clockwise"),
            tolerance=p("rotate.tolerance", defaults.tolerance, "a waypoint counts as reached "
                        "this close [m] (the navigator's arrival_tolerance)"),
            stall_time=p("rotate.stall_time", defaults.stall_time, "seconds after a waypoint "
                         "after which the robot counts as arrived wherever it is, once still"),
            settle_time=p("rotate.settle_time", defaults.settle_time, "seconds the robot stands "
                          "still before it turns")))

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds / 1e9

    def _on_odometry(self, _stream, msg) -> None:
        pose = msg.pose.pose
        yaw = yaw_from_quaternion(pose.orientation)
        t = stamp_ns(msg.header) / 1e9
        if not all(math.isfinite(v) for v in (pose.position.x, pose.position.y, yaw)):
            self.throttle("odom", "odometry with a non-finite pose ignored")
            return
        if self.yaws and t < self.yaws[-1][0]:
            self.yaws.clear()  # the clock went back: a restarted simulator or bag
        self.yaws.append((t, yaw))
        command = self.rotate.odometry(pose.position.x, pose.position.y, yaw, t)
        if command is not None:
            twist = Twist()
            twist.angular.z = float(command)
            self.cmd_vel.publish(twist)
        chosen = self.rotate.take()
        if chosen is not None:
            self._publish_turn(chosen, stamp_ns(msg.header))

    def _yaw_at(self, t: float) -> float:
        """Odometry yaw at time t, interpolated (nan outside the history)."""
        if not self.yaws or t < self.yaws[0][0] or t > self.yaws[-1][0]:
            return math.nan
        times = [s for s, _ in self.yaws]
        k = bisect.bisect_left(times, t)
        if times[k] == t or k == 0:
            return self.yaws[k][1]
        (t0, y0), (t1, y1) = self.yaws[k - 1], self.yaws[k]
        return y0 + wrap(y1 - y0) * (t - t0) / (t1 - t0)

    def _publish_turn(self, chosen, stamp: int) -> None:
        """The views of a finished turn -> one panorama (each frame a camera at its yaw)."""
        started = time.perf_counter()
        name, pose = self.cameras[0]
        cameras, rgb, depth = [], [], []
        for index, ((models, images), yaw) in enumerate(chosen):
            kinds = {s.kind: (m, im) for s, m, im in zip(self.streams, models, images)}
            turned = CameraPose(pose.x, pose.y, pose.z, pose.yaw + yaw, pose.pitch, pose.roll)
            cameras.append(SourceCamera(name=f"{name}_{index}", pose=turned,
                                        rgb=kinds.get("rgb", (None, None))[0],
                                        depth=kinds.get("depth", (None, None))[0]))
            rgb.append(kinds.get("rgb", (None, None))[1])
            depth.append(kinds.get("depth", (None, None))[1])
        try:
            maps = build_maps(self.view, cameras, self.projection_distance, self.rgb_supersample,
                              fill=self.fill)
            rgb_views, depth_views, _ = maps.assemble(rgb, depth)
        except (AssemblerInputError, ValueError) as error:
            self.throttle("assemble", f"dropping a turn's panorama: {error}")
            return
        self.publisher.publish(self._panorama(stamp, rgb_views, depth_views))
        self.published += 1
        self.last_published = time.monotonic()
        self.get_logger().info(
            f"turn {self.rotate.captures}: {self.rotate.turn_time:.1f} s turning, "
            f"{(time.perf_counter() - started) * 1e3:.0f} ms assembling; coverage "
            f"{maps.coverage.mean():.2f}", throttle_duration_sec=10.0)

    def _camera_streams(self, default_names=None):
        names = list(self._declare(
            "cameras", default_names or ["front", "left", "back", "right"],
            "camera names; each has the parameters <name>.rgb_topic, .rgb_info_topic, "
            ".depth_topic, .depth_info_topic, .x, .y, .z, .yaw_deg (default: listed "
            "counter-clockwise from the front, evenly spaced), .pitch_deg, .roll_deg, .hfov_deg"))
        if not names:
            raise ValueError("no cameras: set the `cameras` parameter (see "
                             "config/panorama_four_cameras.yaml)")
        if len(set(names)) != len(names) or not all(NAME.match(n) for n in names) \
                or "equirect" in names:
            raise ValueError(f"camera names must be unique identifiers (letters, digits, _), "
                             f"other than 'equirect'; got {names}")
        cameras, streams = [], []
        for index, name in enumerate(names):
            p = self._declare
            rgb_topic = p(f"{name}.rgb_topic", f"/camera_{name}/color/image_raw",
                          "colour images (rgb8, bgr8, rgba8, bgra8, mono8); empty: none")
            rgb_info = p(f"{name}.rgb_info_topic", f"/camera_{name}/color/camera_info",
                         "CameraInfo of the colour images")
            depth_topic = p(f"{name}.depth_topic", f"/camera_{name}/depth/image_rect_raw",
                            "depth images (32FC1 m or 16UC1 mm, z-depth, sharing the colour "
                            "camera's pose); empty: a colour-only camera")
            depth_info = p(f"{name}.depth_info_topic", f"/camera_{name}/depth/camera_info",
                           "CameraInfo of the depth images; empty: the colour CameraInfo "
                           "(depth registered to colour)")
            pose = self._pose(name, index * 360.0 / len(names))
            hfov = p(f"{name}.hfov_deg", 0.0, "used only while no valid CameraInfo has arrived: "
                     "an ideal camera of this horizontal field of view [deg] (centred principal "
                     "point, square pixels, no distortion); 0: wait for CameraInfo")
            if not 0.0 <= hfov < 180.0:
                raise ValueError(f"{name}.hfov_deg must be in [0, 180), got {hfov}")
            if not rgb_topic and not depth_topic:
                raise ValueError(f"camera {name} has neither rgb_topic nor depth_topic")
            cameras.append((name, pose))
            if rgb_topic:
                streams.append(_Stream(len(streams), index, name, "rgb", rgb_topic,
                                       rgb_info or None, math.radians(hfov)))
            if depth_topic:
                info = depth_info or rgb_info
                if not info and hfov <= 0:
                    raise ValueError(f"camera {name}: depth needs a CameraInfo topic or hfov_deg")
                streams.append(_Stream(len(streams), index, name, "depth", depth_topic,
                                       info or None, math.radians(hfov)))
            if rgb_topic and not rgb_info and hfov <= 0:
                raise ValueError(f"camera {name}: rgb_info_topic is empty and hfov_deg is 0")
        return cameras, streams

    def _equirect_streams(self):
        p = self._declare
        rgb_topic = p("equirect.rgb_topic", "/camera_360/image_raw",
                      "equirectangular colour images (360 x 180 deg, centre column forward)")
        depth_topic = p("equirect.depth_topic", "/camera_360/depth/image_raw",
                        "equirectangular depth images of the same layout, values are ranges "
                        "(distance from the camera centre; 32FC1 m or 16UC1 mm); empty: none")
        pose = self._pose("equirect", 0.0)
        if not rgb_topic:
            raise ValueError("equirect.rgb_topic is empty")
        streams = [_Stream(0, 0, "equirect", "rgb", rgb_topic, None, 0.0)]
        if depth_topic:
            streams.append(_Stream(1, 0, "equirect", "depth", depth_topic, None, 0.0))
        return [("equirect", pose)], streams

    # --- callbacks ---------------------------------------------------------------------------
    def _guarded(self, callback, stream, msg):
        """Nothing a message does may stop the node: an unexpected error is a throttled line."""
        try:
            callback(stream, msg)
        except Exception as error:  # noqa: BLE001
            where = callback.__name__ if stream is None else f"{callback.__name__} {stream.label}"
            self.throttle(("error", where), f"{where}: unexpected {type(error).__name__}: {error}"
                          f"\n{traceback.format_exc(limit=4)}", "error")

    def _on_info(self, stream: _Stream, msg) -> None:
        try:
            calibration = PinholeCamera.from_camera_info(msg)
        except (AssemblerInputError, ValueError, TypeError) as error:
            self.throttle(("info", stream.index), f"CameraInfo on {stream.info_topic} is unusable "
                          f"({error}); {stream.label} waits for a valid one"
                          + (" (or uses hfov_deg)" if stream.fallback_hfov > 0 else ""))
            return
        if calibration != stream.calibration:
            if calibration.distortion_ignored:
                self.get_logger().warning(
                    f"CameraInfo on {stream.info_topic}: distortion model "
                    f"'{calibration.distortion_model}' is not handled (plumb_bob, "
                    "rational_polynomial, equidistant are); its distortion is ignored")
            stream.calibration = calibration

    def _on_image(self, stream: _Stream, msg) -> None:
        try:
            image = SourceImage.from_message(msg, stream.kind)
        except AssemblerInputError as error:
            self.throttle(("image", stream.index), f"dropping images on {stream.topic}: {error}")
            return
        stream.images += 1
        stream.image_size = (image.width, image.height)
        result = self.sync.add(stream.index, stamp_ns(msg.header), image)
        if result is not None:
            self._on_set(*result)

    def _on_jump(self, stream_index: int, seconds: float) -> None:
        stream = self.streams[stream_index]
        self.throttle("jump", f"stamps on {stream.topic} jumped back by {seconds:.3f} s (clock "
                      "reset, bag loop or simulator restart): the synchroniser starts over")

    def _on_set(self, stamp: int, images) -> None:
        models = [s.model(self.equirect) for s in self.streams]
        missing = [s for s, m in zip(self.streams, models) if m is None]
        if missing:
            topics = dict.fromkeys(s.info_topic or s.label for s in missing)
            self.throttle("calibration", "no CameraInfo yet on " + ", ".join(topics)
                          + ": frames are dropped until it arrives (or set <camera>.hfov_deg for "
                          "an uncalibrated camera)")
            return
        for stream, model, image in zip(self.streams, models, images):
            if (image.width, image.height) != (model.width, model.height):
                self.throttle(("size", stream.index), f"dropping a frame: {stream.label} image is "
                              f"{image.width}x{image.height}, its CameraInfo "
                              f"({stream.info_topic}) says {model.width}x{model.height}")
                return
        if self.rotate is not None:
            self.rotate.frame((models, images), self._yaw_at(stamp / 1e9))
            return
        if self.maps is None or models != self.maps_key:
            self._build(models)
        rgb = [None] * len(self.cameras)
        depth = [None] * len(self.cameras)
        for stream, image in zip(self.streams, images):
            (rgb if stream.kind == "rgb" else depth)[stream.camera] = image
        try:
            rgb_views, depth_views, _ = self.maps.assemble(rgb, depth)
        except AssemblerInputError as error:
            self.throttle("assemble", f"dropping a frame: {error}")
            return
        self.publisher.publish(self._panorama(stamp, rgb_views, depth_views))
        self.published += 1
        self.last_published = time.monotonic()
        if self.published == 1:
            self.get_logger().info("first panorama published")

    def _build(self, models) -> None:
        cameras = []
        for index, (name, pose) in enumerate(self.cameras):
            kinds = {s.kind: m for s, m in zip(self.streams, models) if s.camera == index}
            cameras.append(SourceCamera(name=name, pose=pose, rgb=kinds.get("rgb"),
                                        depth=kinds.get("depth")))
        started = time.perf_counter()
        self.maps = build_maps(self.view, cameras, self.projection_distance, self.rgb_supersample,
                               fill=self.fill)
        self.maps_key = models
        elapsed = time.perf_counter() - started
        coverage = self.maps.coverage
        text = " ".join(f"{c:.2f}" for c in coverage)
        self.get_logger().info(
            f"maps built in {elapsed * 1e3:.0f} ms; coverage per view (heading order, rgb and "
            f"depth): {text} (mean {coverage.mean():.3f}); uncovered pixels read "
            + ("the nearest covered pixel of their view" if self.fill == "nearest"
               else "rgb 0, depth max_depth"))
        if coverage.min() < 1.0:
            self.get_logger().warning(
                f"{(1.0 - coverage.mean()) * 100:.1f}% of the panorama is seen by no camera "
                f"(views below 1.0: {[i for i, c in enumerate(coverage) if c < 1.0]})")
        msg = Float32MultiArray()
        msg.layout.dim.append(MultiArrayDimension(label="view", size=len(coverage), stride=1))
        msg.data = [float(c) for c in coverage]
        self.coverage_publisher.publish(msg)

    def _panorama(self, stamp: int, rgb_views: np.ndarray, depth_views: np.ndarray) -> Panorama:
        msg = Panorama()
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(stamp), 1_000_000_000)
        msg.header.frame_id = self.frame_id
        msg.hfov = float(self.view.hfov)
        msg.max_depth = float(self.view.max_depth)
        msg.headings = [float(h) for h in self.view.headings()]
        h, w = self.view.height, self.view.width
        depth_views = np.ascontiguousarray(depth_views, dtype="<f4")
        for kind, views, encoding, step in (("rgb", rgb_views, "rgb8", w * 3),
                                            ("depth", depth_views, "32FC1", w * 4)):
            images = []
            for view in views:
                image = Image(height=h, width=w, encoding=encoding, is_bigendian=0, step=step)
                image.header = msg.header
                buffer = array.array("B")
                buffer.frombytes(np.ascontiguousarray(view).reshape(-1).view(np.uint8))
                image.data = buffer
                images.append(image)
            setattr(msg, kind, images)
        return msg

    def _report(self, _stream, _msg) -> None:
        """Every LOG_PERIOD without a panorama: say what is missing."""
        if time.monotonic() - self.last_published < LOG_PERIOD:
            return
        silent = [s.topic for s in self.streams if s.images == 0]
        if silent:
            self.throttle("silent", "no images yet on " + ", ".join(silent))
            return
        uncalibrated = [s.info_topic or s.label for s in self.streams
                        if s.model(self.equirect) is None]
        if uncalibrated:
            self.throttle("calibration", "no CameraInfo yet on "
                          + ", ".join(dict.fromkeys(uncalibrated))
                          + ": frames are dropped until it arrives")
            return
        newest = [q[-1][0] for q in self.sync.queues if q]
        if len(newest) == len(self.streams) and self.rotate is None:
            spread = (max(newest) - min(newest)) / 1e9
            self.throttle("nosync", f"no panorama for {time.monotonic() - self.last_published:.0f}"
                          f" s: the newest images' stamps span {spread:.3f} s, more than slop "
                          f"{self.slop:g} s?")


def main(argv=None) -> int:
    def log_total(node):
        node.get_logger().info(f"stopping: {node.published} panoramas published")
    return run_node(PanoramaAssemblerNode, "panorama_assembler",
                    (ValueError, AssemblerInputError, ParameterException), on_exit=log_total, argv=argv)


if __name__ == "__main__":
    raise SystemExit(main())
