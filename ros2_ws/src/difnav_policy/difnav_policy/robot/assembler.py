"""A robot's cameras -> the policy's panorama: N pinhole RGB(-D) cameras (or one equirectangular
360 camera) on base_link reprojected into the checkpoint's pinhole views. Plain Python and numpy:
no rclpy, no difnav_sim (a robot installs difnav_msgs, difnav_common and difnav_policy only); the
`panorama_assembler` node (difnav_policy.nodes.panorama_assembler_node) only translates
messages to and from it.

The target views (ViewSpec) follow the simulator's renderer exactly (difnav_sim.rendering.panorama
and difnav_common.observation.ObservationSpec, restated here because a robot has no difnav_sim):
view i looks at heading i * 2 pi / num_views counter-clockwise from base_link +x (so view i+1 is
to the left of view i; view 0 looks forward, view num_views/4 left); row 0 is the top, column 0
the left; pixel centres sit at (k + 0.5) - size / 2 focal units off the optical axis with
focal = (width / 2) / tan(hfov / 2) for both axes (square pixels, so the vertical field of view of
a square view equals hfov); depth is the distance along the view's optical axis [m], clipped to
max_depth.

Maps are precomputed (build_maps, once per camera calibration): for every target pixel, the
source camera and source pixel that see its ray, and two numbers a, b that turn the source depth
value into the target view's depth (target = a * source + b, see below). Each frame is then a
gather (PanoramaMaps.assemble): nearest neighbour, or the mean of rgb_supersample^2 nearest
samples per pixel for rgb (depth is always nearest: averaging across an edge invents depths).

Geometry:
- A camera's pose on base_link (CameraPose): x, y, z [m] and yaw, pitch, roll [rad] of its body
  frame (REP 103: x forward along the optical axis, y left, z up; R = Rz(yaw) Ry(pitch) Rx(roll),
  so a positive pitch tilts the camera down). The optical frame of a pinhole camera is the usual
  one (x right, y down, z forward).
- The panorama's origin is base_link's x, y (the policy's waypoints are relative to it, and the
  simulator's camera sits there) at the mean height of the cameras, unless given.
- Parallax: cameras sit away from the origin, so a target ray meets a camera's ray only at one
  distance. A ray is matched as if the scene were a sphere of radius projection_distance around
  the origin (inf: at infinity, i.e. camera offsets ignored for sampling). An object at distance
  r instead appears shifted by about offset * |1/r - 1/projection_distance| radians.
- Depth: a source pixel's depth value s gives the point P = s * ray in the camera's body frame,
  where ray is the sampled direction scaled to optical z = 1 for pinhole cameras (their depth is
  z-depth, REP 118) and to unit length for equirectangular ones (their depth is the range, the
  distance from the camera centre). The target depth is (R P + t - origin) . axis_i, linear in s;
  the sampled direction is the target ray's own (as the renderer gives each pixel the depth of
  its own ray), so no undistortion is needed.
- Which camera: of the cameras that see a ray (in front of the camera, inside the image, inside
  the range where its distortion model is monotonic), the one that sees it closest to its optical
  axis (the least distorted, least vignetted part of the image); the seam between two cameras is
  where the ray is equally far from both axes.
- Pinhole intrinsics from CameraInfo (PinholeCamera.from_camera_info): K, with binning and ROI
  applied; distortion: plumb_bob and rational_polynomial (k1 k2 p1 p2 k3 [k4 k5 k6]) and
  equidistant (fisheye k1..k4) are applied exactly (the maps project target rays through the
  forward distortion model, which needs no iteration); any other model with non-zero
  coefficients is ignored (distortion_ignored says so). Pixel coordinates follow K's (OpenCV)
  convention: pixel (u, v) has its centre at integer coordinates, and the nearest pixel of a
  projected point is round(u), round(v).
- Equirectangular (EquirectCamera): the image spans 360 x 180 degrees; its centre column looks
  along the camera's +x, columns go clockwise seen from above (right in the image is to the
  camera's right, so column width/4 looks at -90 deg, column 3 width/4 at +90 deg, the edges
  behind), row 0 is straight up. Every ray is covered.

Fill and coverage: with fill "miss" a target pixel that no camera covers (or whose camera sent
no image) reads as rgb 0 (black) and depth max_depth: exactly what the simulator renders for a
ray that hits nothing (difnav_sim.rendering.panorama: MISS_COLOUR 0, misses = max_depth) and
what the policy reads a NaN depth as, so the policy sees an uncovered region as it saw "nothing
there" in training rather than as a wall at the lens (depth 0 never occurs in training). Beware
that this reads as open space: PanoramaMaps.coverage ([V], the fraction of each view's pixels
with both rgb and depth sources; rgb only when no camera has depth) says how much of each view
is real.
With fill "nearest" (build_maps), each pixel no camera of the rig covers copies instead the
nearest covered pixel of its own view (scipy.ndimage.distance_transform_edt, precomputed with
the maps): the top and bottom bands of 4:3 cameras then continue the ceiling and floor above and
below them, as a full view would show them, instead of reading as open space. Pixels of a camera
that sent no image keep the miss fill, and so do views that no camera covers at all.
Invalid depth values (NaN, 0 and negatives: "no return"; 16UC1 0 mm is REP 118's "no return",
and a real depth camera never measures 0 m) and +inf ("too far", REP 117) read as max_depth too;
-inf ("too close", REP 117) reads as 0. Every depth is clipped to [0, max_depth].

Accepted image encodings: rgb8, bgr8, rgba8, bgra8 (alpha dropped), mono8 (grey) for colour;
32FC1 (metres), 16UC1 and mono16 (millimetres) for depth; rows may be padded (step), big-endian
data is converted. SourceImage wraps an image's buffer without copying.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from difnav_common.observation import body_rotation

# colour encoding -> (bytes per pixel, byte offsets of R, G, B inside a pixel)
COLOUR_ENCODINGS: dict[str, tuple[int, tuple[int, int, int]]] = {
    "rgb8": (3, (0, 1, 2)),
    "bgr8": (3, (2, 1, 0)),
    "rgba8": (4, (0, 1, 2)),
    "bgra8": (4, (2, 1, 0)),
    "mono8": (1, (0, 0, 0)),
}
# depth encoding -> (numpy little-endian dtype, scale to metres)
DEPTH_ENCODINGS: dict[str, tuple[str, float]] = {
    "32FC1": ("<f4", 1.0),
    "16UC1": ("<u2", 0.001),
    "mono16": ("<u2", 0.001),
}
KINDS = ("rgb", "depth")
RGB_FILL = 0
FILLS = ("miss", "nearest")  # what uncovered pixels read (see the module docstring)
# The panorama_assembler node's and the robot-bag reader's fill: with four 4:3 cameras the
# bundled checkpoint reached SR 41.7 with it against 12.5 with "miss" on 24 val_seen routes
# (lock-step 54.2; docs/experiments.md ROBOT-1).
DEFAULT_FILL = "nearest"
# Normalised image radius (tan of the angle off axis) up to which a distortion model is searched
# for its monotonic range: 8 is about 83 degrees off axis.
_MAX_RADIUS = 8.0


class AssemblerInputError(ValueError):
    """An image or a calibration the assembler cannot use (the message says which and why)."""


# ----------------------------------------------------------------------------------------------
# Target views


@dataclass(frozen=True)
class ViewSpec:
    """The policy's views: num_views pinhole views of height x width pixels and horizontal field
    of view hfov [rad], headings i * 2 pi / num_views CCW from base_link +x, depth in metres
    along the view axis clipped to max_depth. Defaults: the bundled checkpoint's (12 views of
    64 x 64, 90 degrees, 10 m)."""

    num_views: int = 12
    width: int = 64
    height: int = 64
    hfov: float = math.pi / 2
    max_depth: float = 10.0

    def __post_init__(self):
        for name in ("num_views", "width", "height"):
            value = getattr(self, name)
            if isinstance(value, bool) or int(value) != value or int(value) < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
            object.__setattr__(self, name, int(value))
        if not 0.0 < float(self.hfov) < math.pi:
            raise ValueError(f"hfov must be in (0, pi) radians, got {self.hfov!r}")
        if not (math.isfinite(float(self.max_depth)) and float(self.max_depth) > 0):
            raise ValueError(f"max_depth must be a finite number > 0 [m], got {self.max_depth!r}")
        object.__setattr__(self, "hfov", float(self.hfov))
        object.__setattr__(self, "max_depth", float(self.max_depth))

    @property
    def focal(self) -> float:
        return (self.width / 2.0) / math.tan(self.hfov / 2.0)

    def headings(self) -> np.ndarray:
        """float32 [V]: view i looks at i * 2 pi / V from base_link +x (as the renderer does)."""
        return (np.arange(self.num_views) * (2.0 * math.pi / self.num_views)).astype(np.float32)

    def axes(self) -> np.ndarray:
        """float64 [V, 3]: each view's optical axis in base_link."""
        h = np.arange(self.num_views) * (2.0 * math.pi / self.num_views)
        return np.stack([np.cos(h), np.sin(h), np.zeros_like(h)], axis=1)

    def directions(self, supersample: int = 1) -> np.ndarray:
        """float64 [V, H*s, W*s, 3]: each pixel's ray in base_link with forward component 1 in its
        view (the renderer's view_directions); supersample s > 1: s x s rays per pixel, at the
        centres of its s x s sub-pixels."""
        s = int(supersample)
        focal = self.focal
        cols = (np.arange(self.width * s, dtype=np.float64) + 0.5) / s - self.width / 2.0
        rows = (np.arange(self.height * s, dtype=np.float64) + 0.5) / s - self.height / 2.0
        left, up = np.meshgrid(-cols / focal, -rows / focal)  # [H, W]
        h = np.arange(self.num_views, dtype=np.float64) * (2.0 * math.pi / self.num_views)
        c, sn = np.cos(h)[:, None, None], np.sin(h)[:, None, None]
        x = c - sn * left[None]
        y = sn + c * left[None]
        z = np.broadcast_to(up[None], x.shape)
        return np.stack([x, y, z], axis=-1)


# ----------------------------------------------------------------------------------------------
# Cameras


def _finite(name: str, value: Any) -> float:
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return value


@dataclass(frozen=True)
class CameraPose:
    """A camera body frame on base_link: position [m], yaw / pitch / roll [rad] (REP 103 body
    frame: x along the optical axis, y left, z up; R = Rz(yaw) Ry(pitch) Rx(roll))."""

    x: float = 0.0
    y: float = 0.0
    z: float = 0.0
    yaw: float = 0.0
    pitch: float = 0.0
    roll: float = 0.0

    def __post_init__(self):
        for name in ("x", "y", "z", "yaw", "pitch", "roll"):
            object.__setattr__(self, name, _finite(name, getattr(self, name)))

    @property
    def position(self) -> np.ndarray:
        return np.array([self.x, self.y, self.z], dtype=np.float64)

    def rotation(self) -> np.ndarray:
        """3 x 3, body -> base_link."""
        return body_rotation(self.yaw, self.pitch, self.roll)


@dataclass(frozen=True)
class Projection:
    """Where rays fall in one camera's image (arrays of the rays' shape)."""

    rows: np.ndarray  # int, nearest pixel row (valid where ok)
    cols: np.ndarray  # int, nearest pixel column
    ok: np.ndarray  # bool: the camera sees the ray
    score: np.ndarray  # float: larger is nearer the optical axis (chooses between cameras)
    ray: np.ndarray  # float [..., 3] body frame: a depth value s means the point s * ray


_PLUMB_BOB = ("plumb_bob", "rational_polynomial")
_EQUIDISTANT = ("equidistant", "fisheye")
_NO_DISTORTION = ("", "none")


@dataclass(frozen=True)
class PinholeCamera:
    """A pinhole camera's image geometry (sensor_msgs/CameraInfo's K and D, REP 104)."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    distortion_model: str = ""
    distortion: tuple[float, ...] = ()

    def __post_init__(self):
        for name in ("width", "height"):
            value = getattr(self, name)
            if int(value) != value or int(value) < 1:
                raise AssemblerInputError(f"camera {name} must be an integer >= 1, got {value!r}")
            object.__setattr__(self, name, int(value))
        for name in ("fx", "fy", "cx", "cy"):
            value = float(getattr(self, name))
            if not math.isfinite(value):
                raise AssemblerInputError(f"camera {name} is not finite ({value!r})")
            object.__setattr__(self, name, value)
        if self.fx <= 0 or self.fy <= 0:
            raise AssemblerInputError(f"camera focal lengths must be > 0, got fx {self.fx:g}, "
                                      f"fy {self.fy:g} (an uncalibrated CameraInfo has K = 0)")
        coeffs = tuple(float(v) for v in self.distortion)
        if not all(math.isfinite(v) for v in coeffs):
            raise AssemblerInputError(f"camera distortion coefficients are not finite: {coeffs}")
        object.__setattr__(self, "distortion", coeffs)
        object.__setattr__(self, "distortion_model", str(self.distortion_model))

    @classmethod
    def from_camera_info(cls, info: Any) -> PinholeCamera:
        """sensor_msgs/CameraInfo (duck-typed: width, height, k, d, distortion_model and, when
        present, binning_x / binning_y and roi) -> the geometry of the images it describes."""
        k = [float(v) for v in info.k]
        if len(k) != 9:
            raise AssemblerInputError(f"CameraInfo K has {len(k)} values, expected 9")
        width, height = int(info.width), int(info.height)
        fx, fy, cx, cy = k[0], k[4], k[2], k[5]
        roi = getattr(info, "roi", None)
        if roi is not None and int(roi.width) > 0 and int(roi.height) > 0:
            cx -= int(roi.x_offset)
            cy -= int(roi.y_offset)
            width, height = int(roi.width), int(roi.height)
        bx = max(int(getattr(info, "binning_x", 0) or 0), 1)
        by = max(int(getattr(info, "binning_y", 0) or 0), 1)
        if bx > 1 or by > 1:
            fx, cx, width = fx / bx, cx / bx, width // bx
            fy, cy, height = fy / by, cy / by, height // by
        if width < 1 or height < 1:
            raise AssemblerInputError(f"CameraInfo describes an empty image ({width}x{height})")
        return cls(width=width, height=height, fx=fx, fy=fy, cx=cx, cy=cy,
                   distortion_model=str(info.distortion_model),
                   distortion=tuple(float(v) for v in info.d))

    @classmethod
    def from_hfov(cls, width: int, height: int, hfov: float) -> PinholeCamera:
        """An ideal camera: square pixels, principal point at the image centre, no distortion."""
        if not 0.0 < hfov < math.pi:
            raise AssemblerInputError(f"hfov must be in (0, pi) radians, got {hfov!r}")
        focal = (width / 2.0) / math.tan(hfov / 2.0)
        return cls(width=width, height=height, fx=focal, fy=focal,
                   cx=(width - 1) / 2.0, cy=(height - 1) / 2.0)

    @property
    def distortion_ignored(self) -> bool:
        """True when the distortion model is unknown here and has non-zero coefficients."""
        model = self.distortion_model.lower()
        known = model in _PLUMB_BOB + _EQUIDISTANT + _NO_DISTORTION
        return not known and any(v != 0.0 for v in self.distortion)

    def _distort_radial(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        model = self.distortion_model.lower()
        d = self.distortion
        if not any(v != 0.0 for v in d) or model not in _PLUMB_BOB + _EQUIDISTANT:
            return x, y
        if model in _PLUMB_BOB:
            k1, k2, p1, p2, k3, k4, k5, k6 = (list(d) + [0.0] * 8)[:8]
            r2 = x * x + y * y
            radial = (1 + r2 * (k1 + r2 * (k2 + r2 * k3))) / (1 + r2 * (k4 + r2 * (k5 + r2 * k6)))
            xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
            yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
            return xd, yd
        k1, k2, k3, k4 = (list(d) + [0.0] * 4)[:4]
        r = np.sqrt(x * x + y * y)
        theta = np.arctan(r)
        t2 = theta * theta
        theta_d = theta * (1 + t2 * (k1 + t2 * (k2 + t2 * (k3 + t2 * k4))))
        scale = np.where(r > 1e-12, theta_d / np.maximum(r, 1e-12), 1.0)
        return x * scale, y * scale

    def max_radius(self) -> float:
        """The normalised radius (tan of the angle off axis) up to which the distortion model
        maps rays to the image monotonically (beyond it, polynomial models fold back and would
        map far-off rays into the image)."""
        r = np.linspace(0.0, _MAX_RADIUS, 8001)
        diagonal = r / math.sqrt(2.0)
        xd, yd = self._distort_radial(diagonal, diagonal)
        rd = np.hypot(xd, yd)
        bad = np.flatnonzero(np.diff(rd) <= 0)
        return float(r[bad[0]]) if bad.size else math.inf

    def project(self, directions: np.ndarray) -> Projection:
        """directions [..., 3] in the camera body frame -> Projection."""
        fwd, left, up = directions[..., 0], directions[..., 1], directions[..., 2]
        ok = fwd > 1e-9
        safe = np.where(ok, fwd, 1.0)
        x, y = -left / safe, -up / safe  # optical frame: x right, y down, z forward
        ok &= x * x + y * y < self.max_radius() ** 2
        xd, yd = self._distort_radial(x, y)
        u = self.fx * xd + self.cx
        v = self.fy * yd + self.cy
        ok &= (u >= -0.5) & (u < self.width - 0.5) & (v >= -0.5) & (v < self.height - 0.5)
        cols = np.clip(np.rint(np.where(ok, u, 0.0)), 0, self.width - 1).astype(np.int64)
        rows = np.clip(np.rint(np.where(ok, v, 0.0)), 0, self.height - 1).astype(np.int64)
        norm = np.linalg.norm(directions, axis=-1)
        score = fwd / np.maximum(norm, 1e-12)
        ray = directions / safe[..., None]  # optical z = 1: the value is z-depth
        return Projection(rows=rows, cols=cols, ok=ok, score=score, ray=ray)


@dataclass(frozen=True)
class EquirectCamera:
    """An equirectangular 360 x 180 degree image (see the module docstring for its layout);
    its depth is the range (distance from the camera centre along the ray)."""

    width: int
    height: int

    def __post_init__(self):
        for name in ("width", "height"):
            value = getattr(self, name)
            if int(value) != value or int(value) < 1:
                raise AssemblerInputError(f"image {name} must be an integer >= 1, got {value!r}")
            object.__setattr__(self, name, int(value))

    distortion_ignored = False

    def project(self, directions: np.ndarray) -> Projection:
        x, y, z = directions[..., 0], directions[..., 1], directions[..., 2]
        azimuth = np.arctan2(y, x)  # CCW from +x
        elevation = np.arctan2(z, np.hypot(x, y))
        u = (0.5 - azimuth / (2.0 * math.pi)) * self.width - 0.5
        v = (0.5 - elevation / math.pi) * self.height - 0.5
        cols = np.mod(np.rint(u).astype(np.int64), self.width)
        rows = np.clip(np.rint(v).astype(np.int64), 0, self.height - 1)
        norm = np.linalg.norm(directions, axis=-1)
        ray = directions / np.maximum(norm, 1e-12)[..., None]  # unit: the value is the range
        ok = norm > 1e-12
        return Projection(rows=rows, cols=cols, ok=ok, score=np.zeros(x.shape), ray=ray)


CameraModel = PinholeCamera | EquirectCamera


@dataclass(frozen=True)
class SourceCamera:
    """One physical camera: its pose and the geometry of its colour and depth images (either may
    be None: a camera without depth, or a depth-only one). Depth is assumed to share the colour
    image's pose (registered depth, or a depth sensor next to the lens)."""

    name: str
    pose: CameraPose = field(default_factory=CameraPose)
    rgb: CameraModel | None = None
    depth: CameraModel | None = None

    def model(self, kind: str) -> CameraModel | None:
        return self.rgb if kind == "rgb" else self.depth


# ----------------------------------------------------------------------------------------------
# Source images


@dataclass(frozen=True)
class SourceImage:
    """One image's pixels without a copy: data is a 1-D numpy array over the image buffer
    (bytes for colour, the depth dtype for depth), stride the elements per row."""

    kind: str
    encoding: str
    width: int
    height: int
    data: np.ndarray
    stride: int

    @classmethod
    def from_buffer(cls, kind: str, encoding: str, width: int, height: int, step: int,
                    data: Any, is_bigendian: bool = False) -> SourceImage:
        """The fields of a sensor_msgs/Image; AssemblerInputError when they are inconsistent or
        the encoding is not one of `kind`'s."""
        encoding = str(encoding)
        width, height, step = int(width), int(height), int(step)
        if kind == "rgb":
            if encoding not in COLOUR_ENCODINGS:
                raise AssemblerInputError(f"encoding '{encoding}' is not a colour encoding this "
                                          f"node reads ({', '.join(COLOUR_ENCODINGS)})")
            itemsize, channels = 1, COLOUR_ENCODINGS[encoding][0]
            dtype = np.dtype(np.uint8)
        elif kind == "depth":
            if encoding not in DEPTH_ENCODINGS:
                raise AssemblerInputError(f"encoding '{encoding}' is not a depth encoding this "
                                          "node reads (32FC1 metres, 16UC1 or mono16 millimetres)")
            dtype = np.dtype(DEPTH_ENCODINGS[encoding][0])
            if is_bigendian:
                dtype = dtype.newbyteorder(">")
            itemsize, channels = dtype.itemsize, 1
        else:
            raise ValueError(f"kind must be rgb or depth, got {kind!r}")
        if width < 1 or height < 1:
            raise AssemblerInputError(f"empty image ({width}x{height})")
        row = width * channels * itemsize
        if step < row:
            raise AssemblerInputError(f"step {step} is less than a row of {width} {encoding} "
                                      f"pixels ({row} bytes)")
        if isinstance(data, np.ndarray):
            data = np.ascontiguousarray(data)
            raw = data.reshape(-1).view(np.uint8)
        else:
            raw = np.frombuffer(data, dtype=np.uint8)
        if raw.size != step * height:
            raise AssemblerInputError(f"{raw.size} data bytes, expected step {step} x height "
                                      f"{height} = {step * height}")
        if step % itemsize:  # rows not aligned to the depth dtype: copy them out (rare)
            raw = np.ascontiguousarray(raw.reshape(height, step)[:, :row]).reshape(-1)
            step = row
        return cls(kind=kind, encoding=encoding, width=width, height=height,
                   data=raw.view(dtype) if itemsize > 1 else raw, stride=step // itemsize)

    @classmethod
    def from_message(cls, image: Any, kind: str) -> SourceImage:
        """A sensor_msgs/Image (duck-typed)."""
        return cls.from_buffer(kind, image.encoding, image.width, image.height, image.step,
                               image.data, bool(image.is_bigendian))

    @classmethod
    def from_array(cls, array: np.ndarray, encoding: str) -> SourceImage:
        """rgb uint8 [H, W, C] or depth [H, W] (float metres for 32FC1, uint16 millimetres for
        16UC1 / mono16) in the layout of `encoding`."""
        kind = "rgb" if encoding in COLOUR_ENCODINGS else "depth"
        if kind == "rgb":
            array = np.ascontiguousarray(array, dtype=np.uint8)
        else:
            array = np.ascontiguousarray(array, dtype=DEPTH_ENCODINGS[encoding][0]
                                         if encoding in DEPTH_ENCODINGS else array.dtype)
        height, width = array.shape[:2]
        return cls.from_buffer(kind, encoding, width, height, array.strides[0],
                               array.reshape(-1).view(np.uint8))


# ----------------------------------------------------------------------------------------------
# Maps


@dataclass
class StreamMap:
    """The target pixels one camera's image of one kind supplies."""

    camera: int
    width: int
    height: int
    target: np.ndarray  # intp [n]: flat target index (view, row, column[, sub-pixel])
    rows: np.ndarray  # intp [n]: source row
    cols: np.ndarray  # intp [n]: source column
    scale: np.ndarray | None = None  # float32 [n] depth only: target = scale * source + offset
    offset: np.ndarray | None = None
    _flat: dict = field(default_factory=dict, repr=False)

    def flat(self, image: SourceImage) -> np.ndarray:
        """Indices into image.data, cached per (row stride, encoding)."""
        key = (image.stride, image.encoding)
        found = self._flat.get(key)
        if found is None:
            if image.kind == "rgb":
                bpp, offsets = COLOUR_ENCODINGS[image.encoding]
                base = self.rows * image.stride + self.cols * bpp
                found = (base[:, None] + np.asarray(offsets, dtype=np.intp)[None]).reshape(-1)
            else:
                found = self.rows * image.stride + self.cols
            found = found.astype(np.intp)
            self._flat[key] = found
        return found


@dataclass
class PanoramaMaps:
    """The precomputed maps of a rig (build_maps); assemble() turns one frame into the views."""

    view: ViewSpec
    cameras: tuple[SourceCamera, ...]
    supersample: int
    rgb: list[StreamMap]
    depth: list[StreamMap]
    rgb_coverage: np.ndarray  # float [V]: fraction of each view's pixels with a colour source
    depth_coverage: np.ndarray  # float [V]: with a depth source
    coverage: np.ndarray  # float [V]: with both (colour only when no camera has depth)
    _rgb_count: np.ndarray = field(repr=False, default=None)  # [V*H*W] covered sub-pixels
    # fill "nearest": flat pixels [V*H*W] no camera covers, and the covered pixel each copies
    _fill_rgb: tuple[np.ndarray, np.ndarray] | None = field(repr=False, default=None)
    _fill_depth: tuple[np.ndarray, np.ndarray] | None = field(repr=False, default=None)

    def expected_size(self, camera: int, kind: str) -> tuple[int, int] | None:
        """(width, height) the camera's image of this kind must have; None when unused."""
        model = self.cameras[camera].model(kind)
        return None if model is None else (model.width, model.height)

    def _check(self, image: SourceImage | None, camera: int, kind: str) -> None:
        if image is None:
            return
        if image.kind != kind:
            raise AssemblerInputError(f"camera {self.cameras[camera].name}: a {image.kind} image "
                                      f"given as {kind}")
        size = self.expected_size(camera, kind)
        if size is not None and (image.width, image.height) != size:
            raise AssemblerInputError(
                f"camera {self.cameras[camera].name}: {kind} image is {image.width}x"
                f"{image.height}, its calibration says {size[0]}x{size[1]}")

    def assemble(self, rgb: Sequence[SourceImage | None],
                 depth: Sequence[SourceImage | None] | None = None
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One frame: a colour and a depth image per camera (in the order of cameras; None where
        a camera has none or sent none) -> (rgb uint8 [V, H, W, 3], depth float32 [V, H, W]
        metres along each view axis, coverage [V]). Uncovered pixels, and those of a camera
        whose image is None, get the fill (rgb 0, depth max_depth). AssemblerInputError when an
        image's size differs from its calibration."""
        n = len(self.cameras)
        depth = [None] * n if depth is None else list(depth)
        rgb = list(rgb)
        if len(rgb) != n or len(depth) != n:
            raise AssemblerInputError(f"{len(rgb)} colour and {len(depth)} depth images for "
                                      f"{n} cameras")
        for i in range(n):
            self._check(rgb[i], i, "rgb")
            self._check(depth[i], i, "depth")
        view, s = self.view, self.supersample
        v, h, w = view.num_views, view.height, view.width

        out_depth = np.full(v * h * w, view.max_depth, dtype=np.float32)
        for stream in self.depth:
            image = depth[stream.camera]
            if image is None:
                continue
            values = np.take(image.data, stream.flat(image))
            scale = DEPTH_ENCODINGS[image.encoding][1]
            values = values.astype(np.float32)
            if scale != 1.0:
                values *= np.float32(scale)
            too_close = values == -np.inf
            values[~(values > 0)] = np.nan  # NaN, 0, negatives: no return
            values = values * stream.scale + stream.offset
            np.nan_to_num(values, copy=False, nan=view.max_depth, posinf=view.max_depth,
                          neginf=0.0)
            if too_close.any():
                values[too_close] = 0.0
            out_depth[stream.target] = values
        np.clip(out_depth, 0.0, view.max_depth, out=out_depth)

        missing = [st for st in self.rgb if rgb[st.camera] is None]
        if s == 1:
            out_rgb = np.full((v * h * w, 3), RGB_FILL, dtype=np.uint8)
            for stream in self.rgb:
                image = rgb[stream.camera]
                if image is not None:
                    out_rgb[stream.target] = np.take(image.data, stream.flat(image)).reshape(-1, 3)
        else:  # targets are slot-major: sub-pixel slot * pixels + pixel (see build_maps)
            pixels = v * h * w
            samples = np.zeros((s * s * pixels, 3), dtype=np.uint8)
            for stream in self.rgb:
                image = rgb[stream.camera]
                if image is not None:
                    samples[stream.target] = np.take(image.data, stream.flat(image)).reshape(-1, 3)
            count = self._rgb_count
            if missing:
                got = np.zeros(s * s * pixels, dtype=bool)
                for stream in self.rgb:
                    if rgb[stream.camera] is not None:
                        got[stream.target] = True
                count = got.reshape(s * s, pixels).sum(axis=0).astype(np.float32)
            total = samples.reshape(s * s, pixels, 3).sum(axis=0, dtype=np.uint16)
            covered = count > 0
            out_rgb = np.full((pixels, 3), RGB_FILL, dtype=np.uint8)
            out_rgb[covered] = np.rint(total[covered] / count[covered, None]).astype(np.uint8)

        if self._fill_rgb is not None:
            out_rgb[self._fill_rgb[0]] = out_rgb[self._fill_rgb[1]]
        if self._fill_depth is not None:
            out_depth[self._fill_depth[0]] = out_depth[self._fill_depth[1]]
        coverage = self.coverage
        if missing or any(depth[st.camera] is None for st in self.depth):
            coverage = self._frame_coverage(rgb, depth)
        return out_rgb.reshape(v, h, w, 3), out_depth.reshape(v, h, w), coverage

    def _frame_coverage(self, rgb, depth) -> np.ndarray:
        view, s = self.view, self.supersample
        pixels = view.num_views * view.height * view.width
        rgb_mask = np.zeros(pixels * s * s, dtype=bool)
        for stream in self.rgb:
            if rgb[stream.camera] is not None:
                rgb_mask[stream.target] = True
        rgb_mask = rgb_mask.reshape(s * s, pixels).any(axis=0)
        if not self.depth:
            return rgb_mask.reshape(view.num_views, -1).mean(axis=1)
        depth_mask = np.zeros(pixels, dtype=bool)
        for stream in self.depth:
            if depth[stream.camera] is not None:
                depth_mask[stream.target] = True
        both = rgb_mask.reshape(-1) & depth_mask
        return both.reshape(view.num_views, -1).mean(axis=1)


def default_origin(cameras: Sequence[SourceCamera]) -> np.ndarray:
    """base_link's x, y at the cameras' mean height."""
    z = float(np.mean([c.pose.z for c in cameras])) if cameras else 0.0
    return np.array([0.0, 0.0, z])


def _stream_maps(view: ViewSpec, cameras: Sequence[SourceCamera], kind: str,
                 directions: np.ndarray, origin: np.ndarray, projection_distance: float,
                 axes: np.ndarray) -> tuple[list[StreamMap], np.ndarray]:
    """The maps of one kind over the given target rays [V, Hs, Ws, 3]; and the covered mask."""
    flat_dirs = directions.reshape(-1, 3)
    unit = flat_dirs / np.linalg.norm(flat_dirs, axis=1, keepdims=True)
    view_of = np.repeat(np.arange(view.num_views), flat_dirs.shape[0] // view.num_views)
    finite = math.isfinite(projection_distance) and projection_distance > 0
    points = origin[None] + projection_distance * unit if finite else None
    best = np.full(flat_dirs.shape[0], -1, dtype=np.int64)
    best_score = np.full(flat_dirs.shape[0], -np.inf)
    projections = {}
    for index, camera in enumerate(cameras):
        model = camera.model(kind)
        if model is None:
            continue
        rotation = camera.pose.rotation()
        local = (points - camera.pose.position[None]) if finite else unit
        local = local @ rotation  # base -> body: R^T d, row-wise
        projection = model.project(local)
        projections[index] = (projection, rotation)
        better = projection.ok & (projection.score > best_score)
        best[better] = index
        best_score[better] = projection.score[better]
    maps = []
    for index, (projection, rotation) in projections.items():
        chosen = np.flatnonzero(best == index)
        # in source memory order: the gathers then read each image front to back (cache-friendly)
        chosen = chosen[np.lexsort((projection.cols[chosen], projection.rows[chosen]))]
        camera = cameras[index]
        model = camera.model(kind)
        stream = StreamMap(camera=index, width=model.width, height=model.height,
                           target=chosen.astype(np.intp),
                           rows=projection.rows[chosen].astype(np.intp),
                           cols=projection.cols[chosen].astype(np.intp))
        if kind == "depth":
            ray_base = projection.ray[chosen] @ rotation.T  # body -> base
            axis = axes[view_of[chosen]]
            stream.scale = np.einsum("ij,ij->i", ray_base, axis).astype(np.float32)
            stream.offset = ((camera.pose.position - origin)[None] * axis).sum(axis=1) \
                .astype(np.float32)
        maps.append(stream)
    return maps, best >= 0


def _slot_major(index: np.ndarray, view: ViewSpec, s: int) -> np.ndarray:
    """Flat indices of the supersampled grid [V, H*s, W*s] -> slot * V*H*W + pixel, where slot
    = i * s + j is the sub-pixel (i, j) of pixel (view, row, column)."""
    v_, rest = np.divmod(index, view.height * s * view.width * s)
    row, col = np.divmod(rest, view.width * s)
    h_, i = np.divmod(row, s)
    w_, j = np.divmod(col, s)
    pixels = view.num_views * view.height * view.width
    return ((i * s + j) * pixels + (v_ * view.height + h_) * view.width + w_).astype(np.intp)


def nearest_covered(covered: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """covered [V, H, W] bool -> (flat uncovered pixels, flat covered pixel of the same view
    nearest to each), or None when nothing is to be filled. Views without any covered pixel are
    left out (nothing to copy from)."""
    from scipy.ndimage import distance_transform_edt

    v, h, w = covered.shape
    targets, sources = [], []
    for i in range(v):
        if covered[i].all() or not covered[i].any():
            continue
        rows, cols = distance_transform_edt(~covered[i], return_distances=False, return_indices=True)
        hole = np.flatnonzero(~covered[i])
        targets.append(i * h * w + hole)
        sources.append(i * h * w + (rows.reshape(-1) * w + cols.reshape(-1))[hole])
    if not targets:
        return None
    return np.concatenate(targets).astype(np.intp), np.concatenate(sources).astype(np.intp)


def build_maps(view: ViewSpec, cameras: Sequence[SourceCamera], projection_distance: float = 3.0,
               rgb_supersample: int = 1, origin: Sequence[float] | None = None,
               fill: str = "miss") -> PanoramaMaps:
    """Precompute, for every pixel of every view, the camera and pixel that see it (see the
    module docstring for the geometry). projection_distance [m]: the distance at which target
    rays are matched to camera rays (inf or 0: at infinity); rgb_supersample: s x s colour
    samples averaged per pixel (1: nearest neighbour); origin: the panorama's centre on
    base_link (default: base_link's x, y at the cameras' mean height); fill (FILLS): what the
    pixels no camera covers read, "miss" (rgb 0, depth max_depth) or "nearest" (the nearest
    covered pixel of the view)."""
    cameras = tuple(cameras)
    if not cameras:
        raise ValueError("no cameras")
    if fill not in FILLS:
        raise ValueError(f"fill must be one of {', '.join(FILLS)}, got {fill!r}")
    s = int(rgb_supersample)
    if s < 1 or s != rgb_supersample:
        raise ValueError(f"rgb_supersample must be an integer >= 1, got {rgb_supersample!r}")
    projection_distance = float(projection_distance)
    if math.isnan(projection_distance) or projection_distance < 0:
        raise ValueError(f"projection_distance must be >= 0 (0: infinity), got "
                         f"{projection_distance}")
    origin = default_origin(cameras) if origin is None else np.asarray(origin, dtype=np.float64)
    axes = view.axes()
    v, h, w = view.num_views, view.height, view.width
    directions = view.directions()
    depth_maps, depth_covered = _stream_maps(view, cameras, "depth", directions, origin,
                                             projection_distance, axes)
    rgb_dirs = directions if s == 1 else view.directions(s)
    rgb_maps, rgb_sub = _stream_maps(view, cameras, "rgb", rgb_dirs, origin,
                                     projection_distance, axes)
    if s > 1:  # sub-pixel samples slot-major, so that a frame averages them with one sum
        for stream in rgb_maps:
            stream.target = _slot_major(stream.target, view, s)
        slots = np.zeros(rgb_sub.size, dtype=bool)
        slots[_slot_major(np.flatnonzero(rgb_sub), view, s)] = True
        rgb_sub = slots
    count = rgb_sub.reshape(s * s, v * h * w).sum(axis=0).astype(np.float32)
    rgb_covered = count > 0
    rgb_coverage = rgb_covered.reshape(v, -1).mean(axis=1)
    depth_coverage = depth_covered.reshape(v, -1).mean(axis=1)
    has_depth = any(c.depth is not None for c in cameras)
    coverage = (rgb_covered & depth_covered).reshape(v, -1).mean(axis=1) if has_depth \
        else rgb_coverage
    nearest = fill == "nearest"
    return PanoramaMaps(view=view, cameras=cameras, supersample=s, rgb=rgb_maps, depth=depth_maps,
                        rgb_coverage=rgb_coverage, depth_coverage=depth_coverage,
                        coverage=coverage, _rgb_count=count,
                        _fill_rgb=nearest_covered(rgb_covered.reshape(v, h, w)) if nearest else None,
                        _fill_depth=nearest_covered(depth_covered.reshape(v, h, w))
                        if nearest and has_depth else None)


def equirect_rig(rgb_size: tuple[int, int] | None, depth_size: tuple[int, int] | None = None,
                 pose: CameraPose | None = None, name: str = "equirect") -> SourceCamera:
    """One equirectangular camera: rgb_size / depth_size (width, height) of its images (None:
    no such image)."""
    return SourceCamera(name=name, pose=pose or CameraPose(),
                        rgb=None if rgb_size is None else EquirectCamera(*rgb_size),
                        depth=None if depth_size is None else EquirectCamera(*depth_size))
