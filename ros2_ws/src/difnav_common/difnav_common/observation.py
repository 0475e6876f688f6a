"""The observation contract: what a panorama is (ObservationSpec) and how it travels (the codec).

One home for everything both ends of /panorama and /odom must agree on, kept free of rclpy and
rosbags so that the simulator node, the policy nodes, the bag writer and the bag reader share it:

- ObservationSpec: views, view size, horizontal field of view, depth range and the image
  encodings a reader accepts. The simulator renders one; a checkpoint expects one
  (difnav_policy.checkpoint.observation_spec builds it from a DifNavConfig).
- decode_panorama / encode_panorama: difnav_msgs/Panorama <-> numpy. Messages are duck-typed:
  anything with the Panorama and sensor_msgs/Image field names works (rclpy messages,
  rosbags typestore messages, SimpleNamespace). Encoding builds messages through factory
  callables, make_image(**fields) and make_panorama(**fields), given the field values as
  numpy arrays (image data uint8 [N], headings float32 [V]): a rosbags message type takes them
  as they are; difnav_sim.nodes.messages adapts rclpy's classes.
- yaw_from_quaternion / quaternion_from_yaw and the pose helpers of Pose and Odometry messages.
- body_rotation: a camera's orientation on base_link (REP 103 body frame: x along the optical
  axis, y left, z up; R = Rz(yaw) Ry(pitch) Rx(roll)), the convention of the simulator's camera
  rigs and of panorama_assembler's camera poses.

Accepted image encodings (decoding), the union of what the nodes and the bag reader took before:
colour rgb8 or bgr8 (returned as RGB); depth 32FC1 (metres) or 16UC1 / mono16 (millimetres,
returned as metres; 0 mm, "no return", as NaN). Rows may be padded (step >= the bytes of a row); big-endian data is
converted. The simulator publishes rgb8 and little-endian 32FC1 with unpadded rows.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

# encoding -> (dtype of a channel, channels)
RGB_ENCODINGS: dict[str, tuple[type, int]] = {"rgb8": (np.uint8, 3), "bgr8": (np.uint8, 3)}
DEPTH_ENCODINGS: dict[str, tuple[type, int]] = {
    "32FC1": (np.float32, 1),  # metres
    "16UC1": (np.uint16, 1),  # millimetres
    "mono16": (np.uint16, 1),  # millimetres (an alias some drivers use for 16UC1 depth)
}
MILLIMETRE_ENCODINGS = ("16UC1", "mono16")
# What the simulator publishes (and the bag writer writes).
PUBLISHED_RGB_ENCODING = "rgb8"
PUBLISHED_DEPTH_ENCODING = "32FC1"

_KINDS = {"rgb": RGB_ENCODINGS, "depth": DEPTH_ENCODINGS}


class InvalidPanoramaError(ValueError):
    """A Panorama message that cannot be decoded, or that does not match an ObservationSpec."""


# ----------------------------------------------------------------------------------------------
# The spec


def _positive_int(name: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer, float, np.floating)) \
            or not float(value).is_integer() or int(value) < 1:
        raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
    return int(value)


def _encodings(name: str, value: Any, known: Mapping[str, Any]) -> tuple[str, ...]:
    names = (value,) if isinstance(value, str) else tuple(str(v) for v in value)
    unknown = [v for v in names if v not in known]
    if not names or unknown:
        raise ValueError(f"{name} must be a non-empty subset of {', '.join(known)}, got {value!r}")
    return names


@dataclass(frozen=True)
class ObservationSpec:
    """The panoramic RGB-D observation one end produces and the other expects.

    num_views views evenly spaced counter-clockwise from base_link +x (see headings()), each
    height x width pixels with horizontal field of view hfov [rad]; depth is metres along the
    view axis, clipped at max_depth. rgb_encodings / depth_encodings: the image encodings a
    reader of this observation accepts (default: every one the codec decodes).
    The defaults are the simulator's and DifNav's (12 views of 128 x 128, 90 degrees, 10 m).
    """

    num_views: int = 12
    height: int = 128
    width: int = 128
    hfov: float = math.pi / 2
    max_depth: float = 10.0
    rgb_encodings: tuple[str, ...] = field(default=tuple(RGB_ENCODINGS))
    depth_encodings: tuple[str, ...] = field(default=tuple(DEPTH_ENCODINGS))

    def __post_init__(self):
        set_ = object.__setattr__
        for name in ("num_views", "height", "width"):
            set_(self, name, _positive_int(name, getattr(self, name)))
        hfov, max_depth = float(self.hfov), float(self.max_depth)
        if not 0.0 < hfov < math.pi:
            raise ValueError(f"hfov must be in (0, pi) radians, got {self.hfov!r}")
        if not (math.isfinite(max_depth) and max_depth > 0):
            raise ValueError(f"max_depth must be a finite number > 0 [m], got {self.max_depth!r}")
        set_(self, "hfov", hfov)
        set_(self, "max_depth", max_depth)
        set_(self, "rgb_encodings", _encodings("rgb_encodings", self.rgb_encodings, RGB_ENCODINGS))
        set_(self, "depth_encodings",
             _encodings("depth_encodings", self.depth_encodings, DEPTH_ENCODINGS))

    @property
    def hfov_deg(self) -> float:
        return math.degrees(self.hfov)

    @property
    def hw(self) -> tuple[int, int]:
        return self.height, self.width

    def headings(self) -> np.ndarray:
        """float32 [V]: view i looks at i * 2 pi / V from base_link +x (as the renderer does)."""
        return (np.arange(self.num_views) * (2.0 * math.pi / self.num_views)).astype(np.float32)

    def replace(self, **changes: Any) -> ObservationSpec:
        return ObservationSpec(**{**self.to_dict(), **changes})

    # --- plain forms -------------------------------------------------------------------------
    def to_dict(self) -> dict:
        """JSON-able form (encodings as lists); from_dict reads it back."""
        return {"num_views": self.num_views, "height": self.height, "width": self.width,
                "hfov": self.hfov, "max_depth": self.max_depth,
                "rgb_encodings": list(self.rgb_encodings),
                "depth_encodings": list(self.depth_encodings)}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> ObservationSpec:
        names = set(cls.__dataclass_fields__)
        unknown = set(data) - names
        if unknown:
            raise ValueError(f"ObservationSpec has no field(s) {sorted(unknown)}")
        return cls(**dict(data))

    def simulator_parameters(self) -> dict:
        """The simulator node's ROS parameters that make it render this observation."""
        return {"width": self.width, "height": self.height, "num_views": self.num_views,
                "hfov_deg": self.hfov_deg, "max_depth": self.max_depth}

    @classmethod
    def from_simulator_parameters(cls, params: Mapping[str, Any]) -> ObservationSpec:
        """The spec of simulator parameters; missing ones take the defaults."""
        default = cls()
        return cls(num_views=params.get("num_views", default.num_views),
                   height=params.get("height", default.height),
                   width=params.get("width", default.width),
                   hfov=math.radians(float(params.get("hfov_deg", default.hfov_deg))),
                   max_depth=params.get("max_depth", default.max_depth))

    # --- checks ------------------------------------------------------------------------------
    def mismatches(self, panorama: PanoramaArrays, resolution: bool = True) -> list[str]:
        """How a decoded panorama differs from this spec (views, size when resolution, hfov,
        max_depth); empty when it matches."""
        found = []
        views = int(panorama.headings.shape[0])
        if views != self.num_views:
            found.append(f"{views} views, expected {self.num_views}")
        if resolution and panorama.rgb is not None:
            hw = tuple(int(v) for v in panorama.rgb.shape[1:3])
            if hw != self.hw:
                found.append(f"views of {hw[1]}x{hw[0]} (WxH), expected {self.width}x{self.height}")
        if not math.isclose(float(panorama.hfov), self.hfov, rel_tol=1e-5, abs_tol=1e-6):
            found.append(f"hfov {float(panorama.hfov):.6g} rad, expected {self.hfov:.6g}")
        if not math.isclose(float(panorama.max_depth), self.max_depth, rel_tol=1e-5, abs_tol=1e-6):
            found.append(f"max_depth {float(panorama.max_depth):g} m, expected {self.max_depth:g}")
        return found

    def check(self, panorama: PanoramaArrays, resolution: bool = True) -> PanoramaArrays:
        """The panorama itself; InvalidPanoramaError listing every mismatch otherwise."""
        found = self.mismatches(panorama, resolution)
        if found:
            raise InvalidPanoramaError("panorama does not match the observation spec: "
                                       + "; ".join(found))
        return panorama


DEFAULT_SPEC = ObservationSpec()


# ----------------------------------------------------------------------------------------------
# Panorama <-> numpy


@dataclass
class PanoramaArrays:
    """A decoded panorama."""

    rgb: np.ndarray  # [V, H, W, 3] uint8, RGB
    depth: np.ndarray  # [V, H, W] float32, metres
    headings: np.ndarray  # [V] float32, radians from base_link +x, CCW
    hfov: float
    max_depth: float
    stamp_ns: int = 0  # header stamp (0 when the message has none)


def _data_bytes(data: Any) -> np.ndarray:
    """uint8 view of an Image's data: bytes, bytearray, array.array('B'), numpy array or a list."""
    if isinstance(data, np.ndarray):
        return data.reshape(-1).view(np.uint8) if data.dtype.itemsize == 1 else \
            np.frombuffer(np.ascontiguousarray(data).tobytes(), dtype=np.uint8)
    try:
        return np.frombuffer(data, dtype=np.uint8)
    except TypeError:
        return np.asarray(data, dtype=np.uint8).reshape(-1)


def decode_image(image: Any, kind: str, index: int = 0,
                 encodings: Iterable[str] | None = None) -> np.ndarray:
    """One sensor_msgs/Image of a panorama -> rgb uint8 [H, W, 3] (kind "rgb") or depth float32
    [H, W] metres (kind "depth"). encodings: the accepted ones (default: all the codec knows).
    InvalidPanoramaError names the view ("rgb view 3: ...") on any inconsistency."""
    known = _KINDS[kind]
    accepted = tuple(known) if encodings is None else tuple(encodings)
    what = f"{kind} view {index}"
    height, width, encoding = int(image.height), int(image.width), str(image.encoding)
    if encoding not in accepted or encoding not in known:
        units = {"32FC1": "32FC1 (metres)", "16UC1": "16UC1 (millimetres)",
                 "mono16": "mono16 (millimetres)"}
        raise InvalidPanoramaError(f"{what}: encoding '{encoding}', expected "
                                   f"{' or '.join(units.get(e, e) for e in accepted)}")
    if height == 0 or width == 0:
        raise InvalidPanoramaError(f"{what} is empty ({width}x{height})")
    dtype, channels = known[encoding]
    itemsize = np.dtype(dtype).itemsize
    row = width * channels * itemsize
    step = int(image.step)
    if step < row:
        raise InvalidPanoramaError(f"{what}: step {step} is less than a row of {width} {encoding} "
                                   f"pixels ({row} bytes)")
    data = _data_bytes(image.data)
    if data.size != step * height:
        raise InvalidPanoramaError(f"{what}: {data.size} data bytes, expected step {step} x height "
                                   f"{height} = {step * height}")
    if step != row:  # padded rows: drop the padding
        data = np.ascontiguousarray(data.reshape(height, step)[:, :row]).reshape(-1)
    wire = np.dtype(dtype).newbyteorder(">" if image.is_bigendian and itemsize > 1 else "<")
    array = data.view(wire).astype(dtype, copy=False)
    array = array.reshape((height, width, channels) if channels > 1 else (height, width))
    if encoding == "bgr8":
        array = array[..., ::-1]
    if encoding in MILLIMETRE_ENCODINGS:
        # 0 mm is "no return" in millimetre depth (REP 118), not an obstacle at the lens: NaN,
        # as a 32FC1 camera says it, which the depth encoders read as max_depth.
        array = np.where(array == 0, np.float32(np.nan), array.astype(np.float32) / np.float32(1000.0))
    return array


def _stamp_ns(msg: Any) -> int:
    stamp = getattr(getattr(msg, "header", None), "stamp", None)
    if stamp is None:
        return 0
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def decode_headings(msg: Any) -> np.ndarray:
    return np.array(msg.headings, dtype=np.float32).reshape(-1)


def decode_panorama(msg: Any, spec: ObservationSpec | None = None,
                    images: bool = True) -> PanoramaArrays:
    """difnav_msgs/Panorama -> PanoramaArrays (rgb uint8 [V,H,W,3], depth float32 [V,H,W] metres,
    headings float32 [V], hfov, max_depth, stamp_ns; NaN and 0 for an object without the
    max_depth or header field).

    spec: only its accepted encodings are used here (the views and their size are the reader's
    to check, e.g. with spec.check: the policy resizes other resolutions). images=False skips the
    images (rgb and depth None) and checks only the headings.
    Raises InvalidPanoramaError (a ValueError) when views are missing, counts disagree, views are
    of mixed sizes or wrongly encoded, or a heading is not finite.
    """
    headings = decode_headings(msg)
    views = headings.shape[0]
    if views == 0:
        raise InvalidPanoramaError("panorama has no views (empty headings)")
    if not np.all(np.isfinite(headings)):
        raise InvalidPanoramaError("panorama headings contain NaN or inf")
    rgb = depth = None
    if images:
        if len(msg.rgb) != views or len(msg.depth) != views:
            raise InvalidPanoramaError(f"panorama has {views} headings but {len(msg.rgb)} rgb and "
                                       f"{len(msg.depth)} depth images; expected one of each "
                                       "per heading")
        rgb_enc = None if spec is None else spec.rgb_encodings
        depth_enc = None if spec is None else spec.depth_encodings
        rgb_views = [decode_image(im, "rgb", i, rgb_enc) for i, im in enumerate(msg.rgb)]
        depth_views = [decode_image(im, "depth", i, depth_enc) for i, im in enumerate(msg.depth)]
        size = rgb_views[0].shape[:2]
        for kind, arrays in (("rgb", rgb_views), ("depth", depth_views)):
            for i, array in enumerate(arrays):
                if array.shape[:2] != size:
                    raise InvalidPanoramaError(
                        f"panorama views differ in size: {kind} view {i} is {array.shape[1]}x"
                        f"{array.shape[0]}, rgb view 0 is {size[1]}x{size[0]} (WxH)")
        rgb = np.stack(rgb_views)
        depth = np.stack(depth_views).astype(np.float32, copy=False)
    return PanoramaArrays(rgb=rgb, depth=depth, headings=headings, hfov=float(msg.hfov),
                          max_depth=float(getattr(msg, "max_depth", math.nan)),
                          stamp_ns=_stamp_ns(msg))


def encode_image(array: np.ndarray, encoding: str, header: Any,
                 make_image: Callable[..., Any]) -> Any:
    """rgb uint8 [H, W, 3] (rgb8, bgr8) or depth [H, W] metres (32FC1; 16UC1 / mono16 as
    millimetres, rounded, non-finite -> 0, clipped to 65535) -> make_image(header=, height=,
    width=, encoding=, is_bigendian=0, step=, data=uint8 [step * height]); unpadded rows,
    little-endian."""
    array = np.asarray(array)
    if encoding in RGB_ENCODINGS:
        if array.dtype != np.uint8 or array.ndim != 3 or array.shape[2] != 3:
            raise ValueError(f"{encoding} needs a uint8 [H, W, 3] array, got {array.dtype} {array.shape}")
        wire = np.ascontiguousarray(array[..., ::-1] if encoding == "bgr8" else array)
    elif encoding in DEPTH_ENCODINGS:
        if array.ndim != 2:
            raise ValueError(f"{encoding} needs a [H, W] depth array, got {array.shape}")
        if encoding in MILLIMETRE_ENCODINGS:
            mm = np.where(np.isfinite(array), np.asarray(array, dtype=np.float64) * 1000.0, 0.0)
            wire = np.ascontiguousarray(np.clip(np.rint(mm), 0, 65535), dtype="<u2")
        else:
            wire = np.ascontiguousarray(array, dtype="<f4")
    else:
        raise ValueError(f"unknown image encoding {encoding!r}; expected one of "
                         f"{', '.join([*RGB_ENCODINGS, *DEPTH_ENCODINGS])}")
    height, width = int(wire.shape[0]), int(wire.shape[1])
    return make_image(header=header, height=height, width=width, encoding=encoding,
                      is_bigendian=0, step=int(wire.strides[0]), data=wire.reshape(-1).view(np.uint8))


def encode_panorama(rgb: np.ndarray, depth: np.ndarray, headings, hfov: float, max_depth: float,
                    header: Any, make_panorama: Callable[..., Any], make_image: Callable[..., Any],
                    rgb_encoding: str = PUBLISHED_RGB_ENCODING,
                    depth_encoding: str = PUBLISHED_DEPTH_ENCODING) -> Any:
    """rgb uint8 [V,H,W,3] and depth [V,H,W] metres -> make_panorama(header=, hfov=, max_depth=,
    headings=float32 [V], rgb=[images], depth=[images]); every image gets the same header.
    The default encodings are what the simulator publishes (rgb8, 32FC1)."""
    rgb = np.asarray(rgb)
    depth = np.asarray(depth)
    headings = np.asarray(headings, dtype=np.float32).reshape(-1)
    if rgb_encoding not in RGB_ENCODINGS:
        raise ValueError(f"rgb_encoding {rgb_encoding!r}: expected one of {', '.join(RGB_ENCODINGS)}")
    if depth_encoding not in DEPTH_ENCODINGS:
        raise ValueError(f"depth_encoding {depth_encoding!r}: expected one of "
                         f"{', '.join(DEPTH_ENCODINGS)}")
    if rgb.dtype != np.uint8 or rgb.ndim != 4 or rgb.shape[-1] != 3:
        raise ValueError(f"rgb must be uint8 [V,H,W,3], got {rgb.dtype} {rgb.shape}")
    if depth.shape != rgb.shape[:3]:
        raise ValueError(f"depth shape {depth.shape} does not match rgb {rgb.shape[:3]}")
    if headings.shape[0] != rgb.shape[0]:
        raise ValueError(f"{headings.shape[0]} headings for {rgb.shape[0]} views")
    if depth_encoding == PUBLISHED_DEPTH_ENCODING:
        depth = np.ascontiguousarray(depth, dtype="<f4")  # one conversion for all views
    return make_panorama(
        header=header, hfov=float(hfov), max_depth=float(max_depth), headings=headings,
        rgb=[encode_image(view, rgb_encoding, header, make_image) for view in rgb],
        depth=[encode_image(view, depth_encoding, header, make_image) for view in depth],
    )


# ----------------------------------------------------------------------------------------------
# Poses: geometry_msgs/Quaternion, Pose and nav_msgs/Odometry (duck-typed)


def body_rotation(yaw: float, pitch: float = 0.0, roll: float = 0.0) -> np.ndarray:
    """3 x 3, camera body frame -> base_link: Rz(yaw) Ry(pitch) Rx(roll) (pitch > 0 looks down)."""
    cy, sy = math.cos(yaw), math.sin(yaw)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cr, sr = math.cos(roll), math.sin(roll)
    rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    return rz @ ry @ rx


def yaw_from_quaternion(q: Any) -> float:
    """Yaw about +z of a quaternion message (x, y, z, w)."""
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def quaternion_from_yaw(yaw: float) -> tuple[float, float, float, float]:
    """(x, y, z, w) of a rotation by yaw about +z."""
    return 0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0)


def set_yaw(orientation: Any, yaw: float) -> Any:
    """Set a quaternion message to a rotation by yaw about +z; returns it."""
    orientation.x, orientation.y, orientation.z, orientation.w = quaternion_from_yaw(yaw)
    return orientation


def fill_pose(pose_msg: Any, pose) -> Any:
    """pose = (x, y, z, yaw) -> the fields of a geometry_msgs/Pose; returns it."""
    x, y, z, yaw = (float(v) for v in pose)
    pose_msg.position.x, pose_msg.position.y, pose_msg.position.z = x, y, z
    set_yaw(pose_msg.orientation, yaw)
    return pose_msg


def pose_to_tuple(pose_msg: Any) -> tuple[float, float, float, float]:
    """(x, y, z, yaw) of a geometry_msgs/Pose."""
    p = pose_msg.position
    return float(p.x), float(p.y), float(p.z), yaw_from_quaternion(pose_msg.orientation)


def pose_from_odometry(msg: Any) -> tuple[float, float, float, float]:
    """(x, y, z, yaw) of base_link in the odometry frame; ValueError when not finite."""
    pose = pose_to_tuple(msg.pose.pose)
    if not all(math.isfinite(v) for v in pose):
        raise ValueError(f"odometry pose is not finite: {pose}")
    return pose
