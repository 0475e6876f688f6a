"""A robot's camera rig rendered by ray casting: pinhole RGB-D cameras at any pose on base_link,
or one equirectangular 360 camera (the simulator's robot mode, difnav_sim.robot_mode).

The conventions are those of the robot side, difnav_policy.robot.assembler (which turns these
images back into the policy's panorama), restated here because difnav_sim does not import
difnav_policy:

- A camera's pose on base_link (CameraSpec): x, y, z [m] and yaw, pitch, roll [rad] of its body
  frame (REP 103: x along the optical axis, y left, z up; R = Rz(yaw) Ry(pitch) Rx(roll), so a
  positive pitch looks down). z is measured from the rig's reference height (camera_height above
  the floor: 1.25 m, the lock-step renderer's camera).
- Pinhole images: square pixels, focal f = (width / 2) / tan(hfov / 2), principal point at the
  image centre, no distortion; CameraInfo K = [f 0 (W-1)/2; 0 f (H-1)/2; 0 0 1] (OpenCV: pixel
  centres at integer coordinates), which is exactly the renderer's pixel grid (pixel k's centre
  (k + 0.5) - size / 2 focal units off the axis). Row 0 is the top, column 0 the left. Depth is
  z-depth (REP 118: the distance along the optical axis) [m].
- Equirectangular images: 360 x 180 degrees, the centre column looks along the camera's +x,
  columns go clockwise seen from above (right in the image is to the camera's right), row 0
  straight up; depth is the range (the distance from the camera centre) [m].
- A ray that hits nothing within max_depth reads rgb 0 and depth max_depth, as in the panorama
  renderer.

Rendering: a rig of equal pinhole cameras on one vertical axis, level (pitch = roll = 0) and at
evenly spaced yaws (the four-camera rig: 0, 90, 180, 270 degrees; one forward camera) is exactly
a PanoramaRenderer's set of views, so it is rendered by that renderer (its fast "strip" method by
default). Any other rig casts every pixel's own ray (the panorama renderer's per-view tracer),
one tracer per distinct camera position.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from difnav_common.observation import DEFAULT_SPEC, body_rotation
from .panorama import PanoramaRenderer, _Tracer, mesh_tables

MODELS = ("pinhole", "equirect")
CAMERA_HEIGHT = 1.25  # the lock-step renderer's camera above the floor [m]


@dataclass(frozen=True)
class CameraSpec:
    """One simulated camera (see the module docstring for the conventions)."""

    name: str
    model: str = "pinhole"
    width: int = 160
    height: int = 120
    hfov: float = math.pi / 2  # pinhole only [rad]
    x: float = 0.0
    y: float = 0.0
    z: float = 0.0
    yaw: float = 0.0
    pitch: float = 0.0
    roll: float = 0.0
    rgb: bool = True
    depth: bool = True

    def __post_init__(self):
        if self.model not in MODELS:
            raise ValueError(f"camera {self.name}: model must be one of {MODELS}, got {self.model!r}")
        for name in ("width", "height"):
            value = getattr(self, name)
            if isinstance(value, bool) or int(value) != value or int(value) < 1:
                raise ValueError(f"camera {self.name}: {name} must be an integer >= 1, got {value!r}")
            object.__setattr__(self, name, int(value))
        for name in ("hfov", "x", "y", "z", "yaw", "pitch", "roll"):
            value = float(getattr(self, name))
            if not math.isfinite(value):
                raise ValueError(f"camera {self.name}: {name} must be finite, got {value!r}")
            object.__setattr__(self, name, value)
        if self.model == "pinhole" and not 0.0 < self.hfov < math.pi:
            raise ValueError(f"camera {self.name}: hfov must be in (0, 180) degrees, got "
                             f"{math.degrees(self.hfov):g}")
        if not (self.rgb or self.depth):
            raise ValueError(f"camera {self.name} has neither colour nor depth")

    @property
    def focal(self) -> float:
        return (self.width / 2.0) / math.tan(self.hfov / 2.0)

    def intrinsics(self) -> tuple[float, float, float, float]:
        """(fx, fy, cx, cy) of a pinhole camera, OpenCV's pixel convention."""
        f = self.focal
        return f, f, (self.width - 1) / 2.0, (self.height - 1) / 2.0

    def rotation(self) -> np.ndarray:
        """3 x 3, body -> base_link: Rz(yaw) Ry(pitch) Rx(roll)."""
        return body_rotation(self.yaw, self.pitch, self.roll)

    def body_rays(self) -> np.ndarray:
        """[H, W, 3] float64 pixel rays in the body frame: forward component 1 for a pinhole
        camera (the cast distance is then the z-depth), unit length for an equirectangular one
        (the distance is the range)."""
        cols = np.arange(self.width, dtype=np.float64) + 0.5
        rows = np.arange(self.height, dtype=np.float64) + 0.5
        if self.model == "pinhole":
            f = self.focal
            left, up = np.meshgrid(-(cols - self.width / 2.0) / f, -(rows - self.height / 2.0) / f)
            return np.stack([np.ones_like(left), left, up], axis=-1)
        azimuth = (0.5 - cols / self.width) * 2.0 * math.pi  # CCW from +x: centre 0, right < 0
        elevation = (0.5 - rows / self.height) * math.pi  # row 0 up
        az, el = np.meshgrid(azimuth, elevation)
        return np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], axis=-1)

    def rays(self) -> np.ndarray:
        """[H, W, 3] the pixel rays in base_link (body_rays rotated by the camera's pose)."""
        return self.body_rays() @ self.rotation().T


@dataclass
class CameraFrame:
    """One camera's images at one pose."""

    camera: CameraSpec
    rgb: np.ndarray  # uint8 [H, W, 3]
    depth: np.ndarray  # float32 [H, W] metres (pinhole: z-depth, equirect: range), misses max_depth


def _evenly_spaced(cameras) -> list[int] | None:
    """View index of each camera when the rig is a PanoramaRenderer's views (equal level pinhole
    cameras on one vertical axis, yaws first + k 2 pi / N for distinct k), else None."""
    first = cameras[0]
    same = all(c.model == "pinhole" and (c.width, c.height, c.hfov) == (first.width, first.height, first.hfov)
               and c.x == 0.0 and c.y == 0.0 and c.z == first.z and c.pitch == 0.0 and c.roll == 0.0
               for c in cameras)
    if not same:
        return None
    n = len(cameras)
    step = 2.0 * math.pi / n
    index = []
    for camera in cameras:
        k = (camera.yaw - first.yaw) / step
        if abs(k - round(k)) > 1e-9:
            return None
        index.append(int(round(k)) % n)
    return index if len(set(index)) == n else None


class RigRenderer:
    """Renders every camera of a rig at a robot pose (x, y, z_floor, yaw).

    method: "auto" renders a rig that is a panorama's set of views with PanoramaRenderer's strip
    method and any other with per-pixel rays; "per_view" casts every pixel's ray whatever the rig
    (the reference; a slower exact path).
    """

    def __init__(self, mesh, cameras, max_depth: float = DEFAULT_SPEC.max_depth,
                 camera_height: float = CAMERA_HEIGHT, method: str = "auto"):
        cameras = list(cameras)
        if not cameras:
            raise ValueError("a rig needs at least one camera")
        names = [c.name for c in cameras]
        if len(set(names)) != len(names):
            raise ValueError(f"camera names must be unique, got {names}")
        if method not in ("auto", "per_view"):
            raise ValueError(f"method must be auto or per_view, got {method!r}")
        if not (math.isfinite(max_depth) and max_depth > 0):
            raise ValueError(f"max_depth must be > 0, got {max_depth!r}")
        self.cameras, self.max_depth, self.camera_height = cameras, float(max_depth), float(camera_height)
        views = _evenly_spaced(cameras) if method == "auto" else None
        self._panorama = self._view_of = None
        self._tracers = []
        if views is not None:
            first = cameras[0]
            self._view_of = views
            self._panorama = PanoramaRenderer(mesh, width=first.width, height=first.height,
                                              num_views=len(cameras), hfov=first.hfov,
                                              max_depth=max_depth, camera_height=camera_height + first.z)
            self._yaw0 = first.yaw
            return
        triangles, normals, colours = mesh_tables(mesh)
        triangles = triangles.astype(np.float32)
        groups: dict[tuple, list[int]] = {}
        for i, camera in enumerate(cameras):
            groups.setdefault((camera.x, camera.y, camera.z), []).append(i)
        for (x, y, z), members in groups.items():
            rays = np.concatenate([cameras[i].rays().reshape(-1, 3) for i in members])
            tracer = _Tracer(triangles, normals, colours, rays.astype(np.float32),
                             camera_height + z, self.max_depth)
            sizes = [cameras[i].width * cameras[i].height for i in members]
            self._tracers.append(((x, y), tracer, members, sizes))

    @property
    def method(self) -> str:
        return "panorama" if self._panorama is not None else "per_view"

    def render(self, pose) -> list[CameraFrame]:
        """Every camera's frame, in the rig's order; pose = (x, y, z_floor, yaw) of base_link."""
        if len(pose) != 4 or not all(math.isfinite(float(v)) for v in pose):
            raise ValueError(f"pose must be a finite (x, y, z_floor, yaw), got {pose!r}")
        x, y, z, yaw = (float(v) for v in pose)
        if self._panorama is not None:
            frame = self._panorama.render((x, y, z, yaw + self._yaw0))
            return [CameraFrame(c, frame.rgb[v], frame.depth[v])
                    for c, v in zip(self.cameras, self._view_of)]
        frames: list[CameraFrame | None] = [None] * len(self.cameras)
        c, s = math.cos(yaw), math.sin(yaw)
        for (ox, oy), tracer, members, sizes in self._tracers:
            n = sum(sizes)
            rgb = np.empty((n, 3), dtype=np.uint8)
            depth = np.empty(n, dtype=np.float32)
            tracer.trace((x + c * ox - s * oy, y + s * ox + c * oy, z, yaw), rgb, depth)
            start = 0
            for i, size in zip(members, sizes):
                camera = self.cameras[i]
                shape = (camera.height, camera.width)
                frames[i] = CameraFrame(camera, rgb[start:start + size].reshape(*shape, 3),
                                        depth[start:start + size].reshape(shape))
                start += size
        return frames
