"""Robot bags: fine-tuning data from bags that hold only a robot's standard topics.

A *robot bag* is a rosbag2 bag (mcap or sqlite3, read with `rosbags`) with no /episode topic
(so not one of this project's episode bags, data.bags) but with sensor_msgs/Image topics: what
`ros2 bag record` writes on a robot, or on the simulator's robot mode. It must also hold
sensor_msgs/CameraInfo and nav_msgs/Odometry; one without them is still detected, so that
reading it fails with an error that says what is missing rather than skipping it silently. `train --bags DIR --robot-rig RIG.yaml` reads such bags next to
episode bags (data.training_data.load_training_data) and turns each into one EpisodeRecord that
the feature cache and the samples consume unchanged.

What a robot bag must hold, and where each input comes from:

- the camera rig: a panorama_assembler params file (config/panorama_four_cameras.yaml or
  config/panorama_equirect.yaml: the same keys the node reads, with the node's defaults): the
  camera names, topics and poses on base_link, projection_distance, rgb_supersample, fill and
  slop.
  Precedence: a sidecar `rig.yaml` inside the bag directory, else `--robot-rig` (one rig for
  every robot bag of the run). The views are the policy's: num_views and max_depth of the
  policy's config (the file's width, height and hfov_deg set the view size and field of view);
- per camera: its Image topics and their CameraInfo (the first valid message of each info topic
  is used; a camera with `hfov_deg > 0` in the rig and no CameraInfo in the bag is taken as an
  ideal camera of that field of view, as the node does until CameraInfo arrives);
- odometry: nav_msgs/Odometry on /odom (or the bag's only Odometry topic; `--robot-odom TOPIC`
  picks one), its pose in the odometry frame, base_link its child frame;
- the instruction. Precedence: a sidecar `instruction.txt` inside the bag directory (whitespace
  stripped) wins over the bag's /instruction (std_msgs/String) messages, so an instruction can be
  written or corrected without rewriting the bag. A bag whose /instruction holds several
  different texts is refused (one episode per bag: split it, or write instruction.txt).
  Sidecars are inside the bag directory, so the feature cache's fingerprint of the bag covers
  them.

Timing: header stamps (the log time where a header stamp is 0). Camera images are synchronised
with the assembler's ApproximateTimeSync (every colour and depth stream of the rig, within the
rig's slop), as the panorama_assembler node does live.

Decision points and labels (spacing = the policy's waypoint_spacing, by default 0.5 m = n x
0.25 m with n = 2; `--robot-spacing` or TrainConfig.spacing change it):

- s is the arc length along the recorded odometry path (x, y, z polyline, as samples'
  path_distances), L its total. Decisions are taken where s = 0, spacing, 2 spacing, ... and at
  the end s = L (a regular point closer than spacing / 2 to the end is replaced by it);
- each takes the synchronised image set nearest in time to when the robot reached that s, and
  assembles it into the policy's panorama with robot.assembler (build_maps / assemble). The
  decision's pose is the odometry (interpolated) at that set's stamp, s_p its arc length there;
  two points whose nearest set is the same keep one decision (the later one at the end);
- expert_waypoint: the odometry position at arc length min(s_p + spacing, L), in the odometry
  frame (x, y, z), as dagger_expert stores the oracle's waypoint; samples.world_to_agent then
  expresses it in the robot frame of the decision's pose (x forward, y left), the same action
  convention as the expert labels of episode bags;
- expert_stop: true at the last decision only (the end of the path);
- expert_geodesic_distance (the distance head's target): the remaining path length L - s_p;
- the record's goal is the path's end, its reference_path the decision positions and the end.
"""

from __future__ import annotations

import logging
import math
import os
import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np
import yaml
from rosbags.rosbag2 import Reader

from ..robot.assembler import (
    DEFAULT_FILL,
    FILLS,
    AssemblerInputError,
    CameraPose,
    EquirectCamera,
    PinholeCamera,
    SourceCamera,
    SourceImage,
    ViewSpec,
    build_maps,
)
from ..robot.sync import ApproximateTimeSync
from .bags import BagError, get_episode_typestore
from .records import DecisionRecord, EpisodeRecord

log = logging.getLogger(__name__)

IMAGE_TYPE = "sensor_msgs/msg/Image"
INFO_TYPE = "sensor_msgs/msg/CameraInfo"
ODOM_TYPE = "nav_msgs/msg/Odometry"
STRING_TYPE = "std_msgs/msg/String"
INSTRUCTION_SIDECAR = "instruction.txt"
RIG_SIDECAR = "rig.yaml"
DEFAULT_ODOM_TOPIC = "/odom"
DEFAULT_INSTRUCTION_TOPIC = "/instruction"
END_MERGE_FRACTION = 0.5  # a regular decision closer than this x spacing to the end is dropped


class RobotBagError(BagError):
    """A robot bag (or its rig) that cannot be turned into training data; the message names the
    fix."""


# ----------------------------------------------------------------------------------------------
# The rig


@dataclass(frozen=True)
class RigCamera:
    name: str
    pose: CameraPose
    rgb_topic: str = ""
    rgb_info_topic: str = ""
    depth_topic: str = ""
    depth_info_topic: str = ""  # "" with a depth_topic: the colour CameraInfo (registered depth)
    hfov: float = 0.0  # > 0: an ideal camera of this HFOV [rad] when the bag has no CameraInfo
    equirect: bool = False


@dataclass(frozen=True)
class RobotRig:
    """A panorama_assembler params file, read without rclpy."""

    cameras: tuple[RigCamera, ...]
    view: ViewSpec
    projection_distance: float = 3.0
    rgb_supersample: int = 1
    slop: float = 0.05
    source: str = ""
    fill: str = DEFAULT_FILL

    def streams(self) -> list[tuple[int, str, str]]:
        """(camera index, kind, topic) of every image stream, in the rig's order."""
        out = []
        for i, cam in enumerate(self.cameras):
            if cam.rgb_topic:
                out.append((i, "rgb", cam.rgb_topic))
            if cam.depth_topic:
                out.append((i, "depth", cam.depth_topic))
        return out


def _number(params: dict, key: str, default: float, source: str) -> float:
    value = params.get(key, default)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise RobotBagError(f"rig {source}: {key} must be a finite number, got {value!r}")
    return float(value)


def _pose(params: dict, name: str, default_yaw_deg: float, source: str) -> CameraPose:
    sub = params.get(name) or {}
    if not isinstance(sub, dict):
        raise RobotBagError(f"rig {source}: {name} must be a mapping of its parameters")
    return CameraPose(
        x=_number(sub, "x", 0.0, source), y=_number(sub, "y", 0.0, source),
        z=_number(sub, "z", 0.0, source),
        yaw=math.radians(_number(sub, "yaw_deg", default_yaw_deg, source)),
        pitch=math.radians(_number(sub, "pitch_deg", 0.0, source)),
        roll=math.radians(_number(sub, "roll_deg", 0.0, source)))


def _flatten(params: dict) -> dict:
    """`a.b: v` keys (ROS's flat form) -> nested {a: {b: v}}, merged with nested mappings."""
    out: dict = {}
    for key, value in params.items():
        parts = str(key).split(".")
        node = out
        for part in parts[:-1]:
            node = node.setdefault(part, {})
        if isinstance(value, dict) and isinstance(node.get(parts[-1]), dict):
            node[parts[-1]].update(value)
        else:
            node[parts[-1]] = value
    return out


def load_rig(path: str | os.PathLike, num_views: int | None = None,
             max_depth: float | None = None) -> RobotRig:
    """The rig of a panorama_assembler params file (`panorama_assembler: ros__parameters: ...`,
    any node name, or the parameters at the top level); num_views / max_depth: the policy's,
    replacing the file's."""
    path = Path(path)
    source = str(path)
    try:
        data = yaml.safe_load(path.read_text())
    except FileNotFoundError:
        raise RobotBagError(f"rig file {path} does not exist: give a panorama_assembler params "
                            "file, e.g. --robot-rig config/panorama_four_cameras.yaml") from None
    except (OSError, yaml.YAMLError) as err:
        raise RobotBagError(f"rig file {path} does not read as YAML: {err}") from None
    if not isinstance(data, dict):
        raise RobotBagError(f"rig file {path} holds no parameters (expected panorama_assembler: "
                            "ros__parameters: ..., as config/panorama_four_cameras.yaml)")
    if "ros__parameters" not in data and len(data) == 1:
        only = next(iter(data.values()))
        if isinstance(only, dict) and "ros__parameters" in only:
            data = only
    params = _flatten(data.get("ros__parameters", data) or {})
    mode = params.get("mode", "cameras")
    if mode not in ("cameras", "equirect"):
        raise RobotBagError(f"rig {source}: mode must be cameras or equirect, got {mode!r}")
    file_views = int(_number(params, "num_views", 12, source))
    views = int(num_views) if num_views is not None else file_views
    if views != file_views:
        log.info("rig %s: num_views %d replaced by the policy's %d", source, file_views, views)
    depth_clip = float(max_depth) if max_depth is not None else _number(params, "max_depth", 10.0, source)
    try:
        view = ViewSpec(num_views=views, width=int(_number(params, "width", 64, source)),
                        height=int(_number(params, "height", 64, source)),
                        hfov=math.radians(_number(params, "hfov_deg", 90.0, source)),
                        max_depth=depth_clip)
    except ValueError as err:
        raise RobotBagError(f"rig {source}: {err}") from None
    cameras = []
    if mode == "equirect":
        sub = params.get("equirect") or {}
        rgb_topic = str(sub.get("rgb_topic", "/camera_360/image_raw") or "")
        if not rgb_topic:
            raise RobotBagError(f"rig {source}: equirect.rgb_topic is empty")
        cameras.append(RigCamera("equirect", _pose(params, "equirect", 0.0, source),
                                 rgb_topic=rgb_topic,
                                 depth_topic=str(sub.get("depth_topic", "/camera_360/depth/image_raw")
                                                 or ""), equirect=True))
    else:
        names = params.get("cameras", ["front", "left", "back", "right"])
        if not isinstance(names, list) or not names or len(set(map(str, names))) != len(names):
            raise RobotBagError(f"rig {source}: `cameras` must be a non-empty list of unique "
                                f"names, got {names!r}")
        for index, name in enumerate(map(str, names)):
            sub = params.get(name) or {}
            if not isinstance(sub, dict):
                raise RobotBagError(f"rig {source}: {name} must be a mapping of its parameters")
            rgb_topic = str(sub.get("rgb_topic", f"/camera_{name}/color/image_raw") or "")
            depth_topic = str(sub.get("depth_topic", f"/camera_{name}/depth/image_rect_raw") or "")
            if not rgb_topic and not depth_topic:
                raise RobotBagError(f"rig {source}: camera {name} has neither rgb_topic nor "
                                    "depth_topic")
            hfov_deg = _number(sub, "hfov_deg", 0.0, source)
            if not 0.0 <= hfov_deg < 180.0:
                raise RobotBagError(f"rig {source}: {name}.hfov_deg must be in [0, 180)")
            cameras.append(RigCamera(
                name, _pose(params, name, index * 360.0 / len(names), source),
                rgb_topic=rgb_topic,
                rgb_info_topic=str(sub.get("rgb_info_topic", f"/camera_{name}/color/camera_info") or ""),
                depth_topic=depth_topic,
                depth_info_topic=str(sub.get("depth_info_topic", f"/camera_{name}/depth/camera_info")
                                     or ""),
                hfov=math.radians(hfov_deg)))
    supersample = _number(params, "rgb_supersample", 1, source)
    if supersample < 1 or supersample != int(supersample):
        raise RobotBagError(f"rig {source}: rgb_supersample must be an integer >= 1")
    projection = _number(params, "projection_distance", 3.0, source)
    if projection < 0:
        raise RobotBagError(f"rig {source}: projection_distance must be >= 0 (0: infinity)")
    slop = _number(params, "slop", 0.05, source)
    if slop < 0:
        raise RobotBagError(f"rig {source}: slop must be >= 0 s")
    fill = str(params.get("fill", DEFAULT_FILL))
    if fill not in FILLS:
        raise RobotBagError(f"rig {source}: fill must be one of {', '.join(FILLS)}, got {fill!r}")
    return RobotRig(tuple(cameras), view, projection, int(supersample), slop, source, fill)


@dataclass(frozen=True)
class RobotBagOptions:
    """How robot bags are read (cli.train's --robot-* flags).

    rig: the panorama_assembler params file for bags without a rig.yaml sidecar; spacing: the
    distance between decision points and to the labelled waypoint [m] (None: the policy's
    waypoint_spacing); odom_topic: None = /odom, else the bag's only Odometry topic;
    instruction_topic: the std_msgs/String topic of the instruction."""

    rig: str | os.PathLike | None = None
    spacing: float | None = None
    odom_topic: str | None = None
    instruction_topic: str = DEFAULT_INSTRUCTION_TOPIC

    def resolved(self, spacing: float) -> RobotBagOptions:
        return RobotBagOptions(self.rig, self.spacing if self.spacing is not None else spacing,
                               self.odom_topic, self.instruction_topic)

    def cache_variant(self, bag: Path, num_views: int, max_depth: float) -> str:
        """What, besides the bag's own files, its panoramas and instruction depend on: the rig
        file's text (a rig.yaml sidecar is one of the bag's files) and the spacing."""
        rig_text = ""
        if not (Path(bag) / RIG_SIDECAR).is_file() and self.rig is not None:
            try:
                rig_text = Path(self.rig).read_text()
            except OSError:
                rig_text = str(self.rig)
        return repr(("robot-bag", 1, rig_text, self.spacing, self.odom_topic,
                     self.instruction_topic, int(num_views), float(max_depth)))


# ----------------------------------------------------------------------------------------------
# Detection


def _topics(bag: Path) -> dict[str, str]:
    with Reader(bag) as reader:
        return {c.topic: c.msgtype for c in reader.connections}


def robot_bag_problem(bag: str | os.PathLike) -> str | None:
    """None when `bag` is a robot bag (opens, no /episode, some Image topic), else why not."""
    try:
        topics = _topics(Path(bag))
    except Exception as err:
        return f"does not open ({type(err).__name__}: {err})"
    if "/episode" in topics:
        return "an episode bag (has /episode)"
    types = set(topics.values())
    if IMAGE_TYPE not in types:
        return f"no {IMAGE_TYPE} topic (neither an episode bag nor a robot bag)"
    return None


def is_robot_bag(bag: str | os.PathLike) -> bool:
    return robot_bag_problem(bag) is None


def list_robot_bags(dirs: Iterable[str | os.PathLike] | str | os.PathLike) -> list[Path]:
    """Robot bags under `dirs` (each a bag or searched recursively), sorted; episode bags and
    bags that are neither are left out (data.bags.list_episode_bags lists the episode bags)."""
    from .bags import PARTIAL_SUFFIX, is_bag_dir

    if isinstance(dirs, (str, os.PathLike)):
        dirs = [dirs]
    found = []
    for root in map(Path, dirs):
        if not root.exists():
            continue
        candidates = [root] if is_bag_dir(root) else []
        if not candidates:
            for dirpath, dirnames, _ in os.walk(root):
                here = Path(dirpath)
                candidates += [here / n for n in sorted(dirnames) if is_bag_dir(here / n)]
                dirnames[:] = [n for n in dirnames
                               if not n.endswith(PARTIAL_SUFFIX) and not is_bag_dir(here / n)]
        for bag in candidates:
            if not bag.name.endswith(PARTIAL_SUFFIX) and is_robot_bag(bag):
                found.append(bag)
    return sorted(set(found))


# ----------------------------------------------------------------------------------------------
# Reading


def header_stamp_ns(raw: bytes | memoryview) -> int:
    """The header stamp of a CDR message that starts with std_msgs/Header (Image, CameraInfo,
    Odometry), without decoding the rest (an image's pixels)."""
    little = raw[1] == 1  # CDR encapsulation: 0x0001 little-endian, 0x0000 big-endian
    sec, nanosec = struct.unpack_from("<iI" if little else ">iI", raw, 4)
    return int(sec) * 1_000_000_000 + int(nanosec)


def _yaw(q: Any) -> float:
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


@dataclass
class _Scan:
    odometry: list[tuple[int, float, float, float, float]] = field(default_factory=list)
    instructions: list[str] = field(default_factory=list)
    infos: dict[str, Any] = field(default_factory=dict)  # topic -> first valid CameraInfo
    first_image: dict[str, Any] = field(default_factory=dict)  # topic -> first decoded Image
    # topic -> (stamp, ordinal on the topic, message number in the bag's order)
    images: dict[str, list[tuple[int, int, int]]] = field(default_factory=dict)


def _choose_odom_topic(bag: Path, topics: dict[str, str], wanted: str | None) -> str:
    odoms = sorted(t for t, m in topics.items() if m == ODOM_TYPE)
    if wanted is not None:
        if topics.get(wanted) != ODOM_TYPE:
            raise RobotBagError(f"{bag}: no nav_msgs/Odometry on {wanted} (odometry topics: "
                                f"{odoms or 'none'}); fix --robot-odom")
        return wanted
    if not odoms:
        raise RobotBagError(f"{bag}: no nav_msgs/Odometry topic; record the robot's odometry "
                            "(e.g. ros2 bag record /odom ...)")
    if DEFAULT_ODOM_TOPIC in odoms:
        return DEFAULT_ODOM_TOPIC
    if len(odoms) == 1:
        return odoms[0]
    raise RobotBagError(f"{bag}: several odometry topics {odoms} and no /odom; pick one with "
                        "--robot-odom TOPIC")


def _rig_for(bag: Path, options: RobotBagOptions, num_views: int, max_depth: float) -> RobotRig:
    sidecar = bag / RIG_SIDECAR
    if sidecar.is_file():
        return load_rig(sidecar, num_views, max_depth)
    if options.rig is None:
        raise RobotBagError(f"{bag} is a robot bag (cameras and odometry, no /episode) but no rig "
                            f"is given: pass --robot-rig PARAMS.yaml (a panorama_assembler params "
                            f"file, e.g. config/panorama_four_cameras.yaml) or put it in the bag "
                            f"directory as {RIG_SIDECAR}")
    return load_rig(options.rig, num_views, max_depth)


def _check_topics(bag: Path, rig: RobotRig, topics: dict[str, str]) -> None:
    for cam in rig.cameras:
        for kind, topic in (("rgb", cam.rgb_topic), ("depth", cam.depth_topic)):
            if not topic:
                continue
            if topic not in topics:
                images = sorted(t for t, m in topics.items() if m == IMAGE_TYPE)
                extra = "" if kind == "rgb" else f", or set {cam.name}.depth_topic: \"\" for a colour-only camera"
                raise RobotBagError(
                    f"{bag}: the rig's camera {cam.name} ({rig.source}) reads {kind} images on "
                    f"{topic}, which the bag does not have (its Image topics: {images}); fix "
                    f"{cam.name}.{kind}_topic in the rig{extra}")
            if topics[topic] != IMAGE_TYPE:
                raise RobotBagError(f"{bag}: {topic} holds {topics[topic]}, not {IMAGE_TYPE}; fix "
                                    f"{cam.name}.{kind}_topic in the rig {rig.source}")


def _scan(bag: Path, rig: RobotRig, odom_topic: str, instruction_topic: str,
          topics: dict[str, str]) -> _Scan:
    store = get_episode_typestore()
    image_topics = {t for _, _, t in rig.streams()}
    info_topics = {c.rgb_info_topic for c in rig.cameras if c.rgb_topic and c.rgb_info_topic}
    info_topics |= {c.depth_info_topic or c.rgb_info_topic for c in rig.cameras
                    if c.depth_topic and (c.depth_info_topic or c.rgb_info_topic)}
    info_topics &= {t for t, m in topics.items() if m == INFO_TYPE}
    scan = _Scan(images={t: [] for t in image_topics})
    with Reader(bag) as reader:
        conns = [c for c in reader.connections
                 if c.topic in image_topics | info_topics | {odom_topic}
                 or (c.topic == instruction_topic and c.msgtype == STRING_TYPE)]
        for n, (conn, ts, raw) in enumerate(reader.messages(connections=conns)):
            topic = conn.topic
            if topic in image_topics:
                stamp = header_stamp_ns(raw) or int(ts)
                scan.images[topic].append((stamp, len(scan.images[topic]), n))
                if topic not in scan.first_image:
                    scan.first_image[topic] = store.deserialize_cdr(raw, conn.msgtype)
                continue
            msg = store.deserialize_cdr(raw, conn.msgtype)
            if topic == odom_topic:
                p = msg.pose.pose
                stamp = header_stamp_ns(raw) or int(ts)
                scan.odometry.append((stamp, float(p.position.x), float(p.position.y),
                                      float(p.position.z), _yaw(p.orientation)))
            elif topic in info_topics:
                if topic not in scan.infos and any(float(v) != 0.0 for v in msg.k):
                    scan.infos[topic] = msg
            elif topic == instruction_topic:
                scan.instructions.append(str(msg.data))
    return scan


def _camera_models(bag: Path, rig: RobotRig, scan: _Scan) -> list[SourceCamera]:
    cameras = []
    for cam in rig.cameras:
        models = {}
        for kind, topic, info_topic in (("rgb", cam.rgb_topic, cam.rgb_info_topic),
                                        ("depth", cam.depth_topic,
                                         cam.depth_info_topic or cam.rgb_info_topic)):
            if not topic:
                models[kind] = None
                continue
            first = scan.first_image.get(topic)
            if first is None:
                raise RobotBagError(f"{bag}: no message on {topic} (camera {cam.name})")
            if cam.equirect:
                models[kind] = EquirectCamera(int(first.width), int(first.height))
                continue
            info = scan.infos.get(info_topic) if info_topic else None
            try:
                if info is not None:
                    models[kind] = PinholeCamera.from_camera_info(info)
                elif cam.hfov > 0:
                    models[kind] = PinholeCamera.from_hfov(int(first.width), int(first.height), cam.hfov)
                else:
                    raise RobotBagError(
                        f"{bag}: no calibrated sensor_msgs/CameraInfo on "
                        f"{info_topic or '(no info topic in the rig)'} for camera {cam.name}'s "
                        f"{kind} images; record the CameraInfo topic with the images, fix "
                        f"{cam.name}.{kind}_info_topic in the rig {rig.source}, or set "
                        f"{cam.name}.hfov_deg to use an ideal camera of that field of view")
            except AssemblerInputError as err:
                raise RobotBagError(f"{bag}: camera {cam.name} {kind} ({info_topic}): {err}") from None
        cameras.append(SourceCamera(name=cam.name, pose=cam.pose, rgb=models["rgb"],
                                    depth=models["depth"]))
    return cameras


def _instruction(bag: Path, scan: _Scan, topic: str) -> str:
    sidecar = bag / INSTRUCTION_SIDECAR
    if sidecar.is_file():
        text = sidecar.read_text().strip()
        if not text:
            raise RobotBagError(f"{sidecar} is empty; write the instruction in it")
        return text
    texts = list(dict.fromkeys(t.strip() for t in scan.instructions if t.strip()))
    if not texts:
        raise RobotBagError(f"{bag}: no instruction: the bag has no std_msgs/String on {topic}; "
                            f"write it into {sidecar}")
    if len(texts) > 1:
        raise RobotBagError(f"{bag}: {topic} holds {len(texts)} different instructions (one "
                            f"episode per bag); split the bag or write the one that applies into "
                            f"{sidecar}")
    return texts[0]


def _sync_sets(rig: RobotRig, scan: _Scan) -> list[tuple[int, list[int]]]:
    """(stamp, ordinal on its topic per stream) of every synchronised set, in time order; the
    images are fed in the bag's order, as a live assembler receives them."""
    streams = rig.streams()
    events = sorted((n, index, stamp, k) for index, (_, _, topic) in enumerate(streams)
                    for stamp, k, n in scan.images[topic])
    sync = ApproximateTimeSync(len(streams), rig.slop, queue_size=max(10, 4 * len(streams)))
    sets = []
    for _, index, stamp, k in events:
        out = sync.add(index, stamp, k)
        if out is not None:
            sets.append(out)
    sets.sort(key=lambda s: s[0])
    return sets


def _arc_interp(cum: np.ndarray, values: np.ndarray, s: float) -> np.ndarray:
    """values (rows per odometry sample) at arc length s: on the first sample reaching it."""
    s = float(np.clip(s, 0.0, cum[-1]))
    i = int(np.searchsorted(cum, s, side="left"))
    if i == 0:
        return values[0]
    span = cum[i] - cum[i - 1]
    w = 0.0 if span <= 0 else (s - cum[i - 1]) / span
    return values[i - 1] + w * (values[i] - values[i - 1])


def _decision_arcs(length: float, spacing: float) -> list[float]:
    count = int(math.floor(length / spacing + 1e-9))
    arcs = [k * spacing for k in range(count + 1)]
    if len(arcs) > 1 and length - arcs[-1] < END_MERGE_FRACTION * spacing:
        arcs.pop()
    if length > 0 or not arcs:
        arcs.append(length)
    return arcs


def read_robot_bag(path: str | os.PathLike, options: RobotBagOptions | None = None,
                   images: bool = True, num_views: int = 12, max_depth: float = 10.0,
                   spacing: float = 0.5) -> EpisodeRecord:
    """A robot bag as an EpisodeRecord (see the module docstring for the decisions and labels).
    num_views / max_depth: the policy's views; spacing: used when options.spacing is None.
    images=False leaves rgb/depth None (when cached features replace them). RobotBagError, whose
    message names the fix, for anything missing."""
    bag = Path(path)
    options = (options or RobotBagOptions()).resolved(spacing)
    spacing = float(options.spacing)
    if not spacing > 0:
        raise RobotBagError(f"robot bag spacing must be > 0 m, got {spacing}")
    try:
        topics = _topics(bag)
    except Exception as err:
        raise RobotBagError(f"{bag}: cannot read bag ({type(err).__name__}: {err})") from None
    rig = _rig_for(bag, options, num_views, max_depth)
    odom_topic = _choose_odom_topic(bag, topics, options.odom_topic)
    _check_topics(bag, rig, topics)
    try:
        scan = _scan(bag, rig, odom_topic, options.instruction_topic, topics)
    except RobotBagError:
        raise
    except Exception as err:
        raise RobotBagError(f"{bag}: cannot read bag ({type(err).__name__}: {err})") from None
    instruction = _instruction(bag, scan, options.instruction_topic)
    if len(scan.odometry) < 2:
        raise RobotBagError(f"{bag}: {len(scan.odometry)} odometry message(s) on {odom_topic}; "
                            "record the robot's odometry while it drives the route")
    cameras = _camera_models(bag, rig, scan)
    sets = _sync_sets(rig, scan)
    if not sets:
        raise RobotBagError(f"{bag}: no set of images of every rig stream within slop "
                            f"{rig.slop:g} s; check the rig's topics or raise its slop")

    odom = np.array(sorted(scan.odometry), dtype=np.float64)
    t_odom = odom[:, 0]
    xyz = odom[:, 1:4]
    yaw = np.unwrap(odom[:, 4])
    cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(xyz, axis=0), axis=1))])
    length = float(cum[-1])
    set_stamps = np.array([s[0] for s in sets], dtype=np.float64)

    chosen: list[tuple[int, float]] = []  # (set index, arc target) per decision
    arcs = _decision_arcs(length, spacing)
    for k, arc in enumerate(arcs):
        t = float(_arc_interp(cum, t_odom[:, None], arc)[0])
        index = int(np.argmin(np.abs(set_stamps - t)))
        if chosen and chosen[-1][0] == index:
            if k == len(arcs) - 1:
                chosen[-1] = (index, arc)  # the end keeps its stop label
            continue
        chosen.append((index, arc))

    maps = None
    if images:
        maps = build_maps(rig.view, cameras, rig.projection_distance, rig.rgb_supersample, fill=rig.fill)
        frames = _read_frames(bag, rig, [sets[i][1] for i, _ in chosen])
    decisions = []
    headings = rig.view.headings()
    for step, (index, _) in enumerate(chosen):
        stamp = int(sets[index][0])
        t = float(np.clip(stamp, t_odom[0], t_odom[-1]))
        pose_xyz = np.array([np.interp(t, t_odom, xyz[:, j]) for j in range(3)])
        pose_yaw = float(np.interp(t, t_odom, yaw))
        pose_yaw = math.atan2(math.sin(pose_yaw), math.cos(pose_yaw))
        arc = float(np.interp(t, t_odom, cum))
        last = step == len(chosen) - 1
        waypoint = xyz[-1] if last else _arc_interp(cum, xyz, arc + spacing)
        rgb = depth = None
        if maps is not None:
            rgb, depth = _assemble(bag, maps, rig, frames[step])
        waypoint = np.asarray(waypoint, dtype=np.float64).copy()
        decisions.append(DecisionRecord(
            step=step, rgb=rgb, depth=depth, headings=headings,
            pose=(float(pose_xyz[0]), float(pose_xyz[1]), float(pose_xyz[2]), pose_yaw),
            label_valid=True, expert_waypoint=waypoint, expert_stop=last,
            expert_geodesic_distance=max(length - arc, 0.0) if not last else 0.0,
            expert_executed=True, executed_waypoint=waypoint.copy(), executed_stop=last,
            policy_waypoint=waypoint.copy(), policy_stop=last, policy_predicted_distance=0.0,
            hfov=rig.view.hfov, max_depth=rig.view.max_depth, stamp_ns=stamp,
            panorama_stamp_ns=stamp))
    first = decisions[0].pose
    reference = np.array([d.pose[:3] for d in decisions] + [list(xyz[-1])]).reshape(-1, 3)
    return EpisodeRecord(
        episode_id=bag.name, scene_id="robot", trajectory_id=bag.name, scene_category="robot",
        split="", instruction=instruction, start_pose=first, goal=xyz[-1].copy(),
        success_radius=3.0, geodesic_distance=length, reference_path=reference,
        max_steps=len(decisions), decisions=decisions, result=None, complete=True, path=bag)


def _read_frames(bag: Path, rig: RobotRig, wanted: Sequence[list[int]]) -> list[list[Any]]:
    """The decoded Image per stream of each wanted set (ordinals on each stream's topic)."""
    store = get_episode_typestore()
    streams = rig.streams()
    needed: dict[str, set[int]] = {}
    for frame in wanted:
        for (_, _, topic), k in zip(streams, frame):
            needed.setdefault(topic, set()).add(k)
    found: dict[tuple[str, int], Any] = {}
    counters = dict.fromkeys(needed, 0)
    with Reader(bag) as reader:
        conns = [c for c in reader.connections if c.topic in needed]
        for conn, _, raw in reader.messages(connections=conns):
            k = counters[conn.topic]
            counters[conn.topic] = k + 1
            if k in needed[conn.topic]:
                found[(conn.topic, k)] = store.deserialize_cdr(raw, conn.msgtype)
    return [[found[(topic, k)] for (_, _, topic), k in zip(streams, frame)] for frame in wanted]


def _assemble(bag: Path, maps, rig: RobotRig, frame: list[Any]) -> tuple[np.ndarray, np.ndarray]:
    n = len(rig.cameras)
    rgb: list[SourceImage | None] = [None] * n
    depth: list[SourceImage | None] = [None] * n
    for (camera, kind, topic), msg in zip(rig.streams(), frame):
        try:
            image = SourceImage.from_message(msg, kind)
        except AssemblerInputError as err:
            raise RobotBagError(f"{bag}: {topic}: {err}") from None
        (rgb if kind == "rgb" else depth)[camera] = image
    try:
        out_rgb, out_depth, _ = maps.assemble(rgb, depth)
    except AssemblerInputError as err:
        raise RobotBagError(f"{bag}: {err}; record CameraInfo that matches the images") from None
    return out_rgb, out_depth
