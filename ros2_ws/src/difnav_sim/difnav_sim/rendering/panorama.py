"""RGB-D panoramas by ray casting with Embree (embreex called directly).

A panorama is num_views pinhole views around the agent; view i looks at heading
yaw + i * 2 pi / num_views (counter-clockwise, so view i+1 is to the left of view i).
Image row 0 is the top, column 0 the left. Depth is the distance along the view axis.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import trimesh
from embreex import rtcore_scene
from embreex.mesh_construction import TriangleMesh

AMBIENT = 0.25  # share of the colour a surface shows when seen edge-on
MISS_COLOUR = np.zeros(3, dtype=np.float32)


@dataclass
class PanoramaFrame:
    rgb: np.ndarray  # uint8 [V, H, W, 3]
    depth: np.ndarray  # float32 [V, H, W], metres along the view axis, misses = max_depth
    headings: np.ndarray  # float32 [V], radians relative to base_link, CCW
    hfov: float
    max_depth: float

    @property
    def num_views(self) -> int:
        return int(self.rgb.shape[0])


def view_directions(width: int, height: int, num_views: int, hfov: float) -> np.ndarray:
    """Ray directions [V*H*W, 3] in base_link at yaw 0, each with forward component 1 (depth = t)."""
    focal = (width / 2.0) / math.tan(hfov / 2.0)
    cols = np.arange(width, dtype=np.float64) + 0.5 - width / 2.0
    rows = np.arange(height, dtype=np.float64) + 0.5 - height / 2.0
    left = -cols / focal  # column 0 is the leftmost, i.e. +y in the camera frame
    up = -rows / focal  # row 0 is the top
    left_grid, up_grid = np.meshgrid(left, up)  # [H, W]
    headings = np.arange(num_views, dtype=np.float64) * (2.0 * math.pi / num_views)
    c = np.cos(headings)[:, None, None]
    s = np.sin(headings)[:, None, None]
    # camera (forward=1, left, up) rotated by each heading about z
    x = c * 1.0 - s * left_grid[None]
    y = s * 1.0 + c * left_grid[None]
    z = np.broadcast_to(up_grid[None], x.shape)
    return np.stack([x, y, z], axis=-1).reshape(-1, 3)


class PanoramaRenderer:
    """Renders RGB-D panoramas of one mesh; ray directions are built once per resolution."""

    def __init__(
        self,
        mesh: trimesh.Trimesh,
        width: int = 128,
        height: int = 128,
        num_views: int = 12,
        hfov: float = math.radians(90),
        max_depth: float = 10.0,
        camera_height: float = 1.25,
    ):
        if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
            raise ValueError("mesh must be a trimesh.Trimesh with at least one face")
        if width < 1 or height < 1:
            raise ValueError(f"width and height must be >= 1, got {width}x{height}")
        if num_views < 1:
            raise ValueError(f"num_views must be >= 1, got {num_views}")
        if not 0.0 < hfov < math.pi:
            raise ValueError(f"hfov must be in (0, pi) radians, got {hfov}")
        if max_depth <= 0:
            raise ValueError(f"max_depth must be > 0, got {max_depth}")
        self.width, self.height, self.num_views = int(width), int(height), int(num_views)
        self.hfov, self.max_depth, self.camera_height = float(hfov), float(max_depth), float(camera_height)
        self.headings = (np.arange(self.num_views) * (2.0 * math.pi / self.num_views)).astype(np.float32)

        triangles = np.asarray(mesh.vertices, dtype=np.float64)[np.asarray(mesh.faces)]
        self._scene = rtcore_scene.EmbreeScene()
        TriangleMesh(self._scene, triangles.astype(np.float32))

        normals = np.cross(triangles[:, 1] - triangles[:, 0], triangles[:, 2] - triangles[:, 0])
        length = np.linalg.norm(normals, axis=1, keepdims=True)
        normals = np.where(length > 0, normals / np.maximum(length, 1e-30), 0.0)
        colours = np.asarray(mesh.visual.face_colors, dtype=np.float32)[:, :3]
        # a trailing row for primID -1 (miss), so a plain gather handles misses
        self._normals = np.vstack([normals, np.zeros((1, 3))]).astype(np.float32)
        self._colours = np.vstack([colours, MISS_COLOUR[None]]).astype(np.float32)

        self._directions = view_directions(self.width, self.height, self.num_views, self.hfov)
        self._inverse_norm = (1.0 / np.linalg.norm(self._directions, axis=1)).astype(np.float32)
        self._directions = self._directions.astype(np.float32)
        self._world = np.empty((len(self._directions), 3), dtype=np.float32)

    @property
    def shape(self) -> tuple:
        return (self.num_views, self.height, self.width)

    def render(self, pose) -> PanoramaFrame:
        """pose = (x, y, z_floor, yaw); the camera sits camera_height above z_floor."""
        if len(pose) != 4:
            raise ValueError(f"pose must be (x, y, z_floor, yaw), got {pose!r}")
        x, y, z, yaw = (float(v) for v in pose)
        if not all(math.isfinite(v) for v in (x, y, z, yaw)):
            raise ValueError(f"pose must be finite, got {pose!r}")
        c, s = math.cos(yaw), math.sin(yaw)
        d0 = self._directions
        world = self._world
        np.multiply(d0[:, 0], c, out=world[:, 0])
        world[:, 0] -= s * d0[:, 1]
        np.multiply(d0[:, 0], s, out=world[:, 1])
        world[:, 1] += c * d0[:, 1]
        world[:, 2] = d0[:, 2]
        # every ray starts at the camera: a zero-stride view instead of an [N, 3] copy
        origins = np.broadcast_to(np.array([x, y, z + self.camera_height], dtype=np.float32), world.shape)
        # embree writes the hit distances into this array: a new one per frame, owned by the frame
        far = np.full(len(world), self.max_depth, dtype=np.float32)
        hit = self._scene.run(origins, world, dists=far, output=1)
        prim = hit["primID"]
        depth = hit["tfar"]
        # rays that miss keep tfar = max_depth; clamp guards against tfar returned as inf
        np.minimum(depth, self.max_depth, out=depth)

        # np.take is several times faster than fancy indexing; index -1 picks the miss row
        normals = np.take(self._normals, prim, axis=0)
        cosine = np.einsum("ij,ij->i", normals, world)
        np.abs(cosine, out=cosine)
        cosine *= self._inverse_norm
        cosine *= 1.0 - AMBIENT
        cosine += AMBIENT
        rgb = np.take(self._colours, prim, axis=0)
        rgb *= cosine[:, None]
        rgb += 0.5
        rgb = rgb.astype(np.uint8)

        v, h, w = self.shape
        return PanoramaFrame(
            rgb=rgb.reshape(v, h, w, 3),
            depth=depth.reshape(v, h, w).astype(np.float32, copy=False),
            headings=self.headings.copy(),
            hfov=self.hfov,
            max_depth=self.max_depth,
        )
