"""Episode bags: rosbag2 bags (mcap or sqlite3) written and read with `rosbags`, without rclpy.

A bag is the one format between data collection (dagger_expert records an episode per bag, expert
demonstrations are bags recorded with alpha = 1) and training. Topics of an episode bag:

    /episode                difnav_msgs/msg/EpisodeInfo
    /instruction            std_msgs/msg/String
    /panorama               difnav_msgs/msg/Panorama
    /odom                   nav_msgs/msg/Odometry
    /dagger/decision        difnav_msgs/msg/DaggerDecision
    /policy/waypoint_goal   geometry_msgs/msg/PoseStamped
    /policy/stop            difnav_msgs/msg/StopDecision
    /waypoint_goal          geometry_msgs/msg/PoseStamped (executed)
    /stop                   difnav_msgs/msg/StopDecision (executed)
    /episode_result         difnav_msgs/msg/EpisodeResult
    /bag_complete           std_msgs/msg/Empty, written by EpisodeBagWriter.close()

A writer works in `<path>.partial/` and renames the finished bag to `<path>` only after it closed
it and wrote the /bag_complete marker, so a bag whose process was killed is left as a `.partial`
directory that `list_episode_bags` skips.

Compression (new bags are compressed by default; `compression="none"` writes them as before):

- mcap (the default storage): zstd *chunk* compression, level DEFAULT_ZSTD_LEVEL. This is the
  mcap format's own compression (each ~1 MiB chunk of records is compressed; the summary,
  schemas and message indexes stay plain), so every mcap reader decodes it transparently:
  rosbags' Reader (read_episode_bag), the mcap tools and libraries, and `ros2 bag` through the
  rosbag2 mcap storage plugin (it is what `ros2 bag record -s mcap
  --storage-preset-profile zstd_*` writes). metadata.yaml then names no rosbag2 compression
  (compression_mode ''), as rosbag2 itself writes it for storage-side compression.
- sqlite3: rosbag2 per-message zstd compression (compression_mode 'message', format 'zstd'),
  which rosbags' Reader and `ros2 bag` (rosbag2_compression) decompress; its level is rosbags'
  fixed zstd default (3).

Why chunk compression and not a smaller depth encoding: the simulator's renderings compress
very well, losslessly. Expert episodes of in_process collect (12 views, `python -m
difnav_policy.bench_bags`): 1.38 MB per decision uncompressed at 128 px -> 0.074 MB at zstd
level 9 (19x; 14x at level 3), 0.35 -> 0.028 MB at 64 px (13x; 11x at level 3), for about
9 ms (128 px; 3 ms at 64 px) more per decision to write and under 1 ms more to read. 16UC1
millimetre depth would take another 15-18% off, but it quantises depth and loses NaN/inf (the
codec writes them as 0 mm, "no return", which reads back as NaN), and the ROS
recorder stores the simulator's 32FC1 bytes as they are. So bags stay 32FC1, bit-exact; write_episode_record has 16UC1 as an opt-in
(depth_encoding="16UC1": within 0.5 mm, refusing depth that is not finite, below 0.5 mm or beyond
65.535 m).
Bags written before (uncompressed mcap or sqlite3) read as they did.
"""

from __future__ import annotations

import logging
import os
import sys
from collections.abc import Iterable
from functools import lru_cache, partial
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.rosbag2 import Reader, Writer
from rosbags.rosbag2.enums import CompressionFormat, CompressionMode, StoragePlugin
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Nodetype, Typestore

# The observation codec's names stay importable from here (PanoramaArrays, yaw_from_quaternion).
from difnav_common.observation import (  # noqa: F401
    PanoramaArrays,
    decode_panorama,
    encode_panorama,
    pose_to_tuple,
    quaternion_from_yaw,
    yaw_from_quaternion,
)

from ..resources import package_share_file
from .records import DecisionRecord, EpisodeRecord

if sys.version_info >= (3, 14):  # the zstd module rosbags writes with
    from compression import zstd as _zstd
else:
    from backports import zstd as _zstd

log = logging.getLogger(__name__)

PARTIAL_SUFFIX = ".partial"
COMPLETE_TOPIC = "/bag_complete"
COMPLETE_MSGTYPE = "std_msgs/msg/Empty"

EPISODE_TOPICS = {
    "/episode": "difnav_msgs/msg/EpisodeInfo",
    "/instruction": "std_msgs/msg/String",
    "/panorama": "difnav_msgs/msg/Panorama",
    "/odom": "nav_msgs/msg/Odometry",
    "/dagger/decision": "difnav_msgs/msg/DaggerDecision",
    "/policy/waypoint_goal": "geometry_msgs/msg/PoseStamped",
    "/policy/stop": "difnav_msgs/msg/StopDecision",
    "/waypoint_goal": "geometry_msgs/msg/PoseStamped",
    "/stop": "difnav_msgs/msg/StopDecision",
    "/episode_result": "difnav_msgs/msg/EpisodeResult",
}

STORAGES = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}
BAG_VERSION = 9  # rosbag2 format of Jazzy

# Compression of new bags (see the module docstring): "zstd" (mcap: chunk compression;
# sqlite3: per-message) or "none" (the bags of before).
COMPRESSIONS = ("zstd", "none")
DEFAULT_COMPRESSION = "zstd"
# zstd level of mcap chunks: 9 makes bags of the simulator's panoramas 1.36x (128 px) / 1.19x
# (64 px) smaller than zstd's default 3 for ~7 ms more per 128 px decision; decompression is as
# fast at any level.
DEFAULT_ZSTD_LEVEL = 9
ZSTD_LEVELS = range(1, 23)
COMPRESSION_KEY = "difnav_compression"  # custom_data of metadata.yaml: what the writer used
# Depth encodings write_episode_record writes: 32FC1 metres (exact, the default, what the
# simulator publishes) or 16UC1 millimetres (rounded; finite depth of 0.5 mm to 65.535 m only).
WRITTEN_DEPTH_ENCODINGS = ("32FC1", "16UC1")

RESULT_FIELDS = (
    "episode_id", "scene_id", "scene_category", "end_reason", "success", "oracle_success",
    "trajectory_length", "navigation_error", "spl", "ndtw", "sdtw", "collisions", "steps",
    "rejected_goals", "clipped_goals",
)


class BagError(ValueError):
    """An episode bag that cannot be read: partial, corrupt, or missing what an episode needs."""


# ----------------------------------------------------------------------------------------------
# Type store


def difnav_msgs_dir() -> Path:
    """Directory of difnav_msgs' .msg files: the installed share dir, else the source tree
    (resources.package_share_file)."""
    msg_dir = package_share_file("msg", package="difnav_msgs")
    if msg_dir.is_dir():
        return msg_dir
    raise FileNotFoundError(
        "difnav_msgs .msg files not found: neither the ament index (AMENT_PREFIX_PATH) nor the "
        f"source tree ({msg_dir}) has them"
    )


@lru_cache(maxsize=1)
def get_episode_typestore() -> Typestore:
    """Stores.ROS2_JAZZY plus the difnav_msgs message types, registered from their .msg text."""
    store = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    msg_dir = difnav_msgs_dir()
    for msg_file in sorted(msg_dir.glob("*.msg")):
        types.update(get_types_from_msg(msg_file.read_text(), f"difnav_msgs/msg/{msg_file.stem}"))
    if not types:
        raise FileNotFoundError(f"no .msg files in {msg_dir}")
    store.register(types)
    return store


_NUMPY_TYPES = {
    "float64": np.float64, "float32": np.float32, "int8": np.int8, "uint8": np.uint8,
    "int16": np.int16, "uint16": np.uint16, "int32": np.int32, "uint32": np.uint32,
    "int64": np.int64, "uint64": np.uint64, "byte": np.uint8, "char": np.uint8,
}


def _default_value(store: Typestore, node: tuple) -> Any:
    kind, detail = node
    if kind == Nodetype.BASE:
        name = detail[0]
        if name == "string":
            return ""
        if name == "bool":
            return False
        if name in ("float32", "float64"):
            return 0.0
        return 0
    if kind == Nodetype.NAME:
        return default_message(detail, store)
    sub, length = detail
    if sub[0] == Nodetype.BASE and sub[1][0] in _NUMPY_TYPES:
        return np.zeros(length if kind == Nodetype.ARRAY else 0, dtype=_NUMPY_TYPES[sub[1][0]])
    return [_default_value(store, sub) for _ in range(length if kind == Nodetype.ARRAY else 0)]


def default_message(msgtype: str, store: Typestore | None = None, **fields: Any) -> Any:
    """A `msgtype` message with every field zero/empty, except the keyword `fields` given."""
    store = store or get_episode_typestore()
    if msgtype not in store.fielddefs:
        raise ValueError(f"unknown message type {msgtype!r}")
    _, fielddefs = store.fielddefs[msgtype]
    names = {name for name, _ in fielddefs}
    unknown = set(fields) - names
    if unknown:
        raise ValueError(f"{msgtype} has no field(s) {sorted(unknown)}")
    values = {
        name: fields[name] if name in fields else _default_value(store, node)
        for name, node in fielddefs
    }
    return store.types[msgtype](**values)


# ----------------------------------------------------------------------------------------------
# Small message helpers


def header(stamp_ns: int, frame_id: str, store: Typestore | None = None) -> Any:
    store = store or get_episode_typestore()
    stamp = store.types["builtin_interfaces/msg/Time"](
        sec=int(stamp_ns // 1_000_000_000), nanosec=int(stamp_ns % 1_000_000_000)
    )
    return store.types["std_msgs/msg/Header"](stamp=stamp, frame_id=frame_id)


def stamp_to_ns(stamp: Any) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def point_msg(xyz: Iterable[float], store: Typestore | None = None) -> Any:
    store = store or get_episode_typestore()
    x, y, z = (float(v) for v in xyz)
    return store.types["geometry_msgs/msg/Point"](x=x, y=y, z=z)


def point_to_numpy(point: Any) -> np.ndarray:
    return np.array([point.x, point.y, point.z], dtype=np.float64)


def pose_msg(pose: Iterable[float], store: Typestore | None = None) -> Any:
    """geometry_msgs/Pose of an (x, y, z, yaw) pose."""
    store = store or get_episode_typestore()
    x, y, z, yaw = (float(v) for v in pose)
    qx, qy, qz, qw = quaternion_from_yaw(yaw)
    orientation = store.types["geometry_msgs/msg/Quaternion"](x=qx, y=qy, z=qz, w=qw)
    return store.types["geometry_msgs/msg/Pose"](position=point_msg((x, y, z), store),
                                                 orientation=orientation)


# ----------------------------------------------------------------------------------------------
# Panorama <-> numpy


# PanoramaArrays, the decoder and the encoder are difnav_common.observation's, shared with the
# simulator and the policy nodes: a bag holds exactly what the nodes publish and accept.


def panorama_to_numpy(msg: Any, images: bool = True) -> PanoramaArrays:
    """Decode a difnav_msgs/Panorama (rgb8/bgr8 and 32FC1/16UC1 views, see
    difnav_common.observation.decode_panorama); ValueError on any inconsistency."""
    return decode_panorama(msg, images=images)


def _check_written_depth(depth: np.ndarray, depth_encoding: str) -> None:
    """ValueError for an encoding the writer does not write, or depth 16UC1 cannot hold."""
    if depth_encoding not in WRITTEN_DEPTH_ENCODINGS:
        raise ValueError(f"depth_encoding {depth_encoding!r}: expected one of "
                         f"{list(WRITTEN_DEPTH_ENCODINGS)}")
    if depth_encoding == "16UC1":
        values = np.asarray(depth)
        if not np.all(np.isfinite(values)):
            raise ValueError("16UC1 depth cannot hold NaN or inf (the codec would write 0 mm); "
                             "write such depth as 32FC1")
        if values.size and (float(values.min()) < 0.0005 or float(values.max()) > 65.535):
            raise ValueError(f"16UC1 depth holds 0.0005-65.535 m (0 mm means no return), got "
                             f"{float(values.min()):g}-{float(values.max()):g} m; write it as 32FC1")


def numpy_to_panorama(rgb: np.ndarray, depth: np.ndarray, headings: np.ndarray, hfov: float,
                      max_depth: float, stamp_ns: int = 0, frame_id: str = "base_link",
                      store: Typestore | None = None, depth_encoding: str = "32FC1") -> Any:
    """A difnav_msgs/Panorama of rgb [V,H,W,3] uint8 and depth [V,H,W] (metres) arrays, encoded
    as the simulator publishes it (rgb8, 32FC1), or with 16UC1 millimetre depth
    (depth_encoding="16UC1": rounded to the millimetre; ValueError unless every depth is finite
    and within 0-65.535 m, since the codec would write NaN/inf and larger depths as 0 / 65535)."""
    store = store or get_episode_typestore()
    _check_written_depth(depth, depth_encoding)
    return encode_panorama(rgb, depth, headings, hfov, max_depth, header=header(stamp_ns, frame_id, store),
                           make_panorama=store.types["difnav_msgs/msg/Panorama"],
                           make_image=store.types["sensor_msgs/msg/Image"],
                           depth_encoding=depth_encoding)


# ----------------------------------------------------------------------------------------------
# Writing


class EpisodeBagWriter:
    """Writes one episode bag; a context manager. Messages are rosbags objects or raw CDR bytes.

    The bag is written to `<path>.partial/<name>` and renamed to `<path>` after close() wrote
    the /bag_complete marker; an exception inside the `with` block leaves the `.partial` dir.

    compression: "zstd" (the default: mcap chunk compression, or per-message compression for
    sqlite3; see the module docstring) or "none" (uncompressed, as bags were before).
    compression_level: zstd level 1-22 of mcap chunks (default DEFAULT_ZSTD_LEVEL); sqlite3's
    per-message compression always uses rosbags' level 3.
    """

    def __init__(self, path: str | os.PathLike, storage: str = "mcap",
                 compression: str = DEFAULT_COMPRESSION, compression_level: int | None = None):
        if storage not in STORAGES:
            raise ValueError(f"storage {storage!r}: expected one of {sorted(STORAGES)}")
        if compression not in COMPRESSIONS:
            raise ValueError(f"compression {compression!r}: expected one of {list(COMPRESSIONS)}")
        if compression_level is None:
            compression_level = DEFAULT_ZSTD_LEVEL
        if isinstance(compression_level, bool) or not isinstance(compression_level, int) \
                or compression_level not in ZSTD_LEVELS:
            raise ValueError(f"compression_level {compression_level!r}: expected an integer "
                             f"{ZSTD_LEVELS.start}-{ZSTD_LEVELS.stop - 1}")
        self.path = Path(path)
        self.storage = storage
        self.compression = compression
        self.compression_level = int(compression_level)
        self.partial_dir = self.path.with_name(self.path.name + PARTIAL_SUFFIX)
        self.store = get_episode_typestore()
        self._writer: Writer | None = None
        self._connections: dict[tuple[str, str], Any] = {}
        self._last_ns = 0
        self._level_applied = True

    @property
    def compression_description(self) -> str:
        """What the bag's data is compressed with, as recorded in its custom_data."""
        if self.compression == "none":
            return "none"
        if self.storage == "mcap":
            level = self.compression_level if self._level_applied else "default"
            return f"zstd level {level} mcap chunks"
        return "zstd rosbag2 messages"

    def open(self) -> EpisodeBagWriter:
        if self.path.exists():
            raise FileExistsError(f"episode bag {self.path} exists already")
        if self.partial_dir.exists():
            raise FileExistsError(f"{self.partial_dir} exists: a partial bag of an earlier writer; "
                                  "remove it or choose another path")
        self.partial_dir.mkdir(parents=True)
        writer = Writer(self.partial_dir / self.path.name, version=BAG_VERSION,
                        storage_plugin=STORAGES[self.storage])
        if self.compression == "zstd":
            mode = CompressionMode.STORAGE if self.storage == "mcap" else CompressionMode.MESSAGE
            writer.set_compression(mode, CompressionFormat.ZSTD)
        writer.open()
        if self.compression == "zstd" and self.storage == "mcap" \
                and not _set_chunk_zstd_level(writer, self.compression_level):
            self._level_applied = False
        self._writer = writer
        return self

    def __enter__(self) -> EpisodeBagWriter:
        return self.open()

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()

    def write(self, topic: str, msgtype: str, msg: Any, timestamp_ns: int) -> None:
        """Write a message object or its CDR bytes (as rclpy's serialize_message gives)."""
        if self._writer is None:
            raise RuntimeError(f"episode bag {self.path} is not open")
        if msgtype not in self.store.types:
            raise ValueError(f"unknown message type {msgtype!r} for topic {topic}")
        if isinstance(msg, (bytes, bytearray, memoryview)):
            data = bytes(msg)
            if len(data) < 4 or data[0] != 0 or data[1] not in (0, 1):
                raise ValueError(f"{topic}: bytes are not a CDR message (bad encapsulation header)")
        else:
            if getattr(msg, "__msgtype__", None) != msgtype:
                raise ValueError(f"{topic}: message is a {getattr(msg, '__msgtype__', type(msg))}, "
                                 f"expected {msgtype}")
            data = self.store.serialize_cdr(msg, msgtype)
        key = (topic, msgtype)
        if key not in self._connections:
            self._connections[key] = self._writer.add_connection(topic, msgtype, typestore=self.store)
        timestamp_ns = int(timestamp_ns)
        if timestamp_ns < 0:
            raise ValueError(f"{topic}: negative timestamp {timestamp_ns}")
        self._writer.write(self._connections[key], timestamp_ns, data)
        self._last_ns = max(self._last_ns, timestamp_ns)

    def close(self) -> Path:
        """Mark the bag complete, finish it and move it to its final path; returns that path."""
        if self._writer is None:
            raise RuntimeError(f"episode bag {self.path} is not open")
        self.write(COMPLETE_TOPIC, COMPLETE_MSGTYPE, default_message(COMPLETE_MSGTYPE, self.store),
                   self._last_ns)
        self._writer.set_custom_data("difnav_episode_bag", "complete")
        self._writer.set_custom_data(COMPRESSION_KEY, self.compression_description)
        writer, self._writer = self._writer, None
        writer.close()
        (self.partial_dir / self.path.name).rename(self.path)
        self.partial_dir.rmdir()
        return self.path

    def abort(self) -> None:
        """Stop writing; what was written stays in the `.partial` directory, marked unfinished."""
        writer, self._writer = self._writer, None
        if writer is not None:
            writer.abort()


def _set_chunk_zstd_level(writer: Writer, level: int) -> bool:
    """Make rosbags' mcap storage compress its chunks at zstd `level`.

    rosbags (0.11) compresses mcap chunks with its zstd module's default level and has no
    argument for it; its storage writer calls `compressor(bytes)` per chunk, so that callable is
    replaced. Should a rosbags version not have it, the chunks keep rosbags' level (the bag is
    as valid, only larger), a warning says so and False is returned.
    """
    storage = getattr(writer, "storage", None)
    if getattr(storage, "compression", None) == "zstd" and callable(getattr(storage, "compressor", None)):
        storage.compressor = partial(_zstd.compress, level=level)
        return True
    log.warning("this rosbags version's mcap writer takes no zstd level; its chunks use "
                "rosbags' default level instead of %d", level)
    return False


def write_episode_record(path: str | os.PathLike, record: EpisodeRecord, storage: str = "mcap",
                         start_ns: int = 1_000_000_000, step_ns: int = 100_000_000,
                         compression: str = DEFAULT_COMPRESSION,
                         compression_level: int | None = None,
                         depth_encoding: str = "32FC1") -> Path:
    """Write an EpisodeRecord as an episode bag (synthetic data, converted demonstrations,
    in-process collection). compression / compression_level: as EpisodeBagWriter's (default
    zstd chunks). depth_encoding: "32FC1" (exact, the default) or "16UC1" (millimetres; see
    numpy_to_panorama)."""
    for d in record.decisions:  # before the bag is opened: a refusal leaves no partial bag
        _check_written_depth(d.depth, depth_encoding)
    store = get_episode_typestore()
    T = store.types
    info = default_message(
        "difnav_msgs/msg/EpisodeInfo", store,
        header=header(start_ns, "odom", store), episode_id=str(record.episode_id),
        trajectory_id=str(record.trajectory_id), scene_id=record.scene_id,
        scene_category=record.scene_category, split=record.split, instruction=record.instruction,
        start=pose_msg(record.start_pose, store), goal=point_msg(record.goal, store),
        success_radius=float(record.success_radius),
        geodesic_distance=float(record.geodesic_distance),
        reference_path=[point_msg(p, store) for p in np.asarray(record.reference_path).reshape(-1, 3)],
        max_steps=int(record.max_steps),
    )
    with EpisodeBagWriter(path, storage, compression, compression_level) as bag:
        bag.write("/episode", "difnav_msgs/msg/EpisodeInfo", info, start_ns)
        bag.write("/instruction", "std_msgs/msg/String", T["std_msgs/msg/String"](data=record.instruction),
                  start_ns)
        t = start_ns
        for d in record.decisions:
            t += step_ns
            pano = numpy_to_panorama(d.rgb, d.depth, d.headings, d.hfov, d.max_depth, t, store=store,
                                     depth_encoding=depth_encoding)
            bag.write("/panorama", "difnav_msgs/msg/Panorama", pano, t)
            odom = default_message(
                "nav_msgs/msg/Odometry", store, header=header(t, "odom", store),
                child_frame_id="base_link",
                pose=default_message("geometry_msgs/msg/PoseWithCovariance", store,
                                     pose=pose_msg(d.pose, store)),
            )
            bag.write("/odom", "nav_msgs/msg/Odometry", odom, t)
            td = t + step_ns // 2
            decision = T["difnav_msgs/msg/DaggerDecision"](
                header=header(td, "odom", store), step=int(d.step), agent_pose=pose_msg(d.pose, store),
                policy_waypoint=point_msg(d.policy_waypoint, store), policy_stop=bool(d.policy_stop),
                policy_predicted_distance=float(d.policy_predicted_distance),
                label_valid=bool(d.label_valid), expert_waypoint=point_msg(d.expert_waypoint, store),
                expert_stop=bool(d.expert_stop),
                expert_geodesic_distance=float(d.expert_geodesic_distance),
                expert_executed=bool(d.expert_executed),
                executed_waypoint=point_msg(d.executed_waypoint, store),
                executed_stop=bool(d.executed_stop),
            )
            for topic, wp, stop in (("/policy", d.policy_waypoint, d.policy_stop),
                                    ("", d.executed_waypoint, d.executed_stop)):
                goal = T["geometry_msgs/msg/PoseStamped"](
                    header=header(td, "odom", store),
                    pose=pose_msg((*np.asarray(wp, dtype=float)[:3], d.pose[3]), store))
                bag.write(f"{topic}/waypoint_goal", "geometry_msgs/msg/PoseStamped", goal, td)
                stop_msg = T["difnav_msgs/msg/StopDecision"](
                    header=header(td, "odom", store), stop=bool(stop),
                    predicted_distance=float(d.policy_predicted_distance), threshold=0.0)
                bag.write(f"{topic}/stop", "difnav_msgs/msg/StopDecision", stop_msg, td)
            bag.write("/dagger/decision", "difnav_msgs/msg/DaggerDecision", decision, td)
        if record.result is not None:
            t += step_ns
            fields = {k: record.result[k] for k in RESULT_FIELDS if k in record.result}
            for k in ("episode_id", "scene_id", "scene_category", "end_reason"):
                fields[k] = str(fields.get(k, ""))
            traj = np.asarray(record.result.get("trajectory", np.zeros((0, 3)))).reshape(-1, 3)
            result = default_message("difnav_msgs/msg/EpisodeResult", store,
                                     header=header(t, "odom", store),
                                     trajectory=[point_msg(p, store) for p in traj], **fields)
            bag.write("/episode_result", "difnav_msgs/msg/EpisodeResult", result, t)
    return Path(path)


# ----------------------------------------------------------------------------------------------
# Reading


def _result_to_dict(msg: Any) -> dict:
    out = {k: getattr(msg, k) for k in RESULT_FIELDS}
    for k in ("success", "oracle_success"):
        out[k] = bool(out[k])
    for k in ("trajectory_length", "navigation_error", "spl", "ndtw", "sdtw"):
        out[k] = float(out[k])
    for k in ("collisions", "steps", "rejected_goals", "clipped_goals"):
        out[k] = int(out[k])
    out["trajectory"] = np.array([point_to_numpy(p) for p in msg.trajectory]).reshape(-1, 3)
    return out


def read_episode_bag(path: str | os.PathLike, images: bool = True) -> EpisodeRecord:
    """Decode an episode bag. Each /dagger/decision is paired with the latest /panorama logged at
    or before it (the lock-step simulator publishes one panorama per executed goal).
    images=False leaves DecisionRecord.rgb/depth None (when cached features replace them).

    Raises BagError for a partial bag, a bag that does not open, or one without /episode.
    """
    path = Path(path)
    if path.name.endswith(PARTIAL_SUFFIX):
        raise BagError(f"{path} is a partial bag: its writer never finished it")
    store = get_episode_typestore()
    wanted = {"/episode", "/instruction", "/panorama", "/dagger/decision", "/episode_result",
              COMPLETE_TOPIC}
    try:
        with Reader(path) as reader:
            conns = [c for c in reader.connections if c.topic in wanted]
            # Equal log times: the panorama comes first so that its decision pairs with it.
            order = {"/episode": 0, "/instruction": 1, "/panorama": 2}
            messages = sorted(
                ((ts, order.get(c.topic, 3), i, c, raw)
                 for i, (c, ts, raw) in enumerate(reader.messages(connections=conns))),
                key=lambda m: m[:3],
            )
    except BagError:
        raise
    except Exception as err:  # rosbags raises several error types for broken files
        raise BagError(f"{path}: cannot read bag ({type(err).__name__}: {err})") from err

    info = None
    instruction = None
    result = None
    complete = False
    panorama: PanoramaArrays | None = None
    panorama_raw: tuple[int, Any] | None = None
    decisions: list[DecisionRecord] = []
    unpaired = 0
    for ts, _, _, conn, raw in messages:
        topic = conn.topic
        if topic == COMPLETE_TOPIC:
            complete = True
            continue
        try:
            msg = store.deserialize_cdr(raw, conn.msgtype)
        except Exception as err:
            raise BagError(f"{path}: cannot decode a {conn.msgtype} on {topic} at {ts}: {err}") from err
        if topic == "/episode":
            info = msg
        elif topic == "/instruction":
            instruction = msg.data
        elif topic == "/panorama":
            panorama_raw = (ts, msg)
            panorama = None  # decoded lazily: only panoramas that precede a decision are used
        elif topic == "/dagger/decision":
            if panorama_raw is None:
                unpaired += 1
                log.warning("%s: decision %d has no panorama before it; skipped", path, msg.step)
                continue
            if panorama is None:
                try:
                    panorama = panorama_to_numpy(panorama_raw[1], images=images)
                except ValueError as err:
                    raise BagError(f"{path}: panorama at {panorama_raw[0]}: {err}") from err
            decisions.append(DecisionRecord(
                step=int(msg.step), rgb=panorama.rgb, depth=panorama.depth,
                headings=panorama.headings, pose=pose_to_tuple(msg.agent_pose),
                label_valid=bool(msg.label_valid),
                expert_waypoint=point_to_numpy(msg.expert_waypoint),
                expert_stop=bool(msg.expert_stop),
                expert_geodesic_distance=float(msg.expert_geodesic_distance),
                expert_executed=bool(msg.expert_executed),
                executed_waypoint=point_to_numpy(msg.executed_waypoint),
                executed_stop=bool(msg.executed_stop),
                policy_waypoint=point_to_numpy(msg.policy_waypoint),
                policy_stop=bool(msg.policy_stop),
                policy_predicted_distance=float(msg.policy_predicted_distance),
                hfov=panorama.hfov, max_depth=panorama.max_depth, stamp_ns=int(ts),
                panorama_stamp_ns=int(panorama_raw[0]),
            ))
        elif topic == "/episode_result":
            result = _result_to_dict(msg)
    if info is None:
        raise BagError(f"{path}: no /episode message; not an episode bag")
    return EpisodeRecord(
        episode_id=info.episode_id, scene_id=info.scene_id, trajectory_id=info.trajectory_id,
        scene_category=info.scene_category, split=info.split,
        instruction=instruction if instruction is not None else info.instruction,
        start_pose=pose_to_tuple(info.start), goal=point_to_numpy(info.goal),
        success_radius=float(info.success_radius), geodesic_distance=float(info.geodesic_distance),
        reference_path=np.array([point_to_numpy(p) for p in info.reference_path]).reshape(-1, 3),
        max_steps=int(info.max_steps), decisions=decisions, result=result, complete=complete,
        unpaired_decisions=unpaired, path=path,
    )


def is_bag_dir(path: Path) -> bool:
    return path.is_dir() and (path / "metadata.yaml").is_file()


def list_episode_bags(dirs: Iterable[str | os.PathLike] | str | os.PathLike,
                      require_complete: bool = True) -> list[Path]:
    """Bags under `dirs` (each a bag or a directory searched recursively), sorted, that open and
    hold an /episode; partial, corrupt and (when require_complete) unmarked bags are skipped with
    a logged warning."""
    if isinstance(dirs, (str, os.PathLike)):
        dirs = [dirs]
    found: list[Path] = []
    for root in map(Path, dirs):
        if not root.exists():
            log.warning("bag directory %s does not exist; skipped", root)
            continue
        candidates = [root] if is_bag_dir(root) or root.name.endswith(PARTIAL_SUFFIX) else []
        if not candidates:
            for dirpath, dirnames, _ in os.walk(root):
                here = Path(dirpath)
                for name in sorted(dirnames):
                    sub = here / name
                    if name.endswith(PARTIAL_SUFFIX) or is_bag_dir(sub):
                        candidates.append(sub)
                dirnames[:] = [n for n in dirnames
                               if not n.endswith(PARTIAL_SUFFIX) and not is_bag_dir(here / n)]
        for bag in candidates:
            if bag.name.endswith(PARTIAL_SUFFIX):
                log.warning("skipping partial bag %s (its writer never finished)", bag)
                continue
            problem = _bag_problem(bag, require_complete)
            if problem:
                log.warning("skipping bag %s: %s", bag, problem)
                continue
            found.append(bag)
    return sorted(set(found))


def _bag_problem(bag: Path, require_complete: bool) -> str | None:
    try:
        with Reader(bag) as reader:
            topics = reader.topics
    except Exception as err:
        return f"does not open ({type(err).__name__}: {err})"
    if "/episode" not in topics:
        return "no /episode topic (not an episode bag)"
    if require_complete and COMPLETE_TOPIC not in topics:
        return f"no {COMPLETE_TOPIC} marker (not closed by EpisodeBagWriter)"
    return None
