"""RGB-D panoramas by ray casting with Embree (embreex called directly).

A panorama is num_views pinhole views around the agent; view i looks at heading
yaw + i * 2 pi / num_views (counter-clockwise, so view i+1 is to the left of view i).
Image row 0 is the top, column 0 the left. Depth is the distance along the view axis.

Two methods render the same frames: "strip" (the default, rendering/strip.py) casts one shared
cylindrical strip of rays per frame (adaptively: about a third of it) and resamples it into the
views, each pixel's depth from its own ray against the plane its strip sample hit; "per_view" casts
every pixel's own ray and is the reference. They differ only at edges between surfaces
(test_rendering_strip.py bounds the difference); at 12 x 128^2 "strip" takes about a fifth of the
time (python -m difnav_sim.bench_render prints both).
"""

from __future__ import annotations

import functools
import math
import multiprocessing
import multiprocessing.connection
import weakref
from dataclasses import dataclass
from multiprocessing import shared_memory

import numpy as np
import trimesh
from embreex import rtcore_scene
from embreex.mesh_construction import TriangleMesh

from difnav_common.observation import DEFAULT_SPEC
from .strip import AMBIENT, StripLayout, StripTracer  # AMBIENT: the share a surface shows edge-on

MISS_COLOUR = np.zeros(3, dtype=np.float32)
METHODS = ("strip", "per_view")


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


def mesh_tables(mesh: trimesh.Trimesh):
    """The tracers' view of a mesh: triangles [F, 3, 3] float64, unit face normals [F + 1, 3] and
    face colours [F + 1, 3] (float32, 0-255), each with a trailing row for primID -1 (a miss: zero
    normal, MISS_COLOUR), so that a plain gather handles misses."""
    triangles = np.asarray(mesh.vertices, dtype=np.float64)[np.asarray(mesh.faces)]
    normals = np.cross(triangles[:, 1] - triangles[:, 0], triangles[:, 2] - triangles[:, 0])
    length = np.linalg.norm(normals, axis=1, keepdims=True)
    normals = np.where(length > 0, normals / np.maximum(length, 1e-30), 0.0)
    colours = np.asarray(mesh.visual.face_colors, dtype=np.float32)[:, :3]
    normals = np.vstack([normals, np.zeros((1, 3))]).astype(np.float32)
    colours = np.vstack([colours, MISS_COLOUR[None]]).astype(np.float32)
    return triangles, normals, colours


class _Tracer:
    """Casts and shades one slice of the panorama's rays (in this process or in a worker)."""

    def __init__(self, triangles, normals, colours, directions, camera_height: float, max_depth: float):
        self.scene = rtcore_scene.EmbreeScene()
        TriangleMesh(self.scene, triangles)
        self.normals, self.colours = normals, colours
        self.directions = directions
        self.inverse_norm = (1.0 / np.linalg.norm(directions, axis=1)).astype(np.float32)
        self.world = np.empty_like(directions)
        self.camera_height, self.max_depth = camera_height, max_depth

    def trace(self, pose, rgb_out, depth_out):
        x, y, z, yaw = pose
        c, s = math.cos(yaw), math.sin(yaw)
        d0, world = self.directions, self.world
        np.multiply(d0[:, 0], c, out=world[:, 0])
        world[:, 0] -= s * d0[:, 1]
        np.multiply(d0[:, 0], s, out=world[:, 1])
        world[:, 1] += c * d0[:, 1]
        world[:, 2] = d0[:, 2]
        # every ray starts at the camera: a zero-stride view instead of an [N, 3] copy
        origins = np.broadcast_to(np.array([x, y, z + self.camera_height], dtype=np.float32), world.shape)
        far = np.full(len(world), self.max_depth, dtype=np.float32)
        hit = self.scene.run(origins, world, dists=far, output=1)
        prim = hit["primID"]
        # rays that miss keep tfar = max_depth; the clamp guards against tfar returned as inf
        np.minimum(hit["tfar"], self.max_depth, out=depth_out)

        # np.take is several times faster than fancy indexing; index -1 picks the miss row
        normals = np.take(self.normals, prim, axis=0)
        cosine = np.einsum("ij,ij->i", normals, world)
        np.abs(cosine, out=cosine)
        cosine *= self.inverse_norm
        cosine *= 1.0 - AMBIENT
        cosine += AMBIENT
        rgb = np.take(self.colours, prim, axis=0)
        rgb *= cosine[:, None]
        rgb += 0.5
        rgb_out[:] = rgb


def _per_view_tracer(arrays, camera_height, max_depth, start, stop):
    triangles, normals, colours, directions = arrays
    return _Tracer(triangles, normals, colours, directions[start:stop], camera_height, max_depth)


def _worker(conn, make_tracer, rgb_name, depth_name, start, stop, total):
    rgb_shm = shared_memory.SharedMemory(name=rgb_name)
    depth_shm = shared_memory.SharedMemory(name=depth_name)
    rgb = np.ndarray((total, 3), dtype=np.uint8, buffer=rgb_shm.buf)[start:stop]
    depth = np.ndarray((total,), dtype=np.float32, buffer=depth_shm.buf)[start:stop]
    tracer = make_tracer()
    conn.send("ready")
    while True:
        try:
            pose = conn.recv()
        except EOFError:  # the renderer's process went away
            break
        if pose is None:
            break
        tracer.trace(pose, rgb, depth)
        conn.send("done")
    del rgb, depth  # views into the shared buffers must go before close()
    rgb_shm.close()
    depth_shm.close()


def _shutdown(processes, connections, memories):
    for conn in connections:
        try:
            conn.send(None)
        except (BrokenPipeError, OSError):
            pass
    for process in processes:
        process.join(timeout=2.0)
        if process.is_alive():
            process.terminate()
    for memory in memories:
        memory.close()
        memory.unlink()


class PanoramaRenderer:
    """Renders RGB-D panoramas of one mesh; ray directions are built once per resolution.

    method: "strip" (default) casts one cylindrical strip per frame and resamples it into the
    views (3.8x fewer rays with 12 views of 90 degrees); "per_view" casts every pixel's ray
    (the reference). "strip" only: oversample, strip samples per pinhole pixel at a view's centre
    per axis (more narrows the edge pixels that may differ from "per_view", at more rays);
    adaptive (default True), cast every other strip column and row and only those samples in
    between whose neighbours disagree (a third of the rays; features narrower than two strip
    samples may be lost, see rendering/strip.py).
    embreex casts rays one by one while holding the GIL, so workers > 1 splits the work over
    that many processes (started once, results in shared memory; "per_view" splits the rays,
    "strip" the views, each process casting the part of the strip its views see); workers=1
    renders in-process. Call close() (or use it as a context manager) to stop the workers early.
    """

    def __init__(
        self,
        mesh: trimesh.Trimesh,
        width: int = DEFAULT_SPEC.width,
        height: int = DEFAULT_SPEC.height,
        num_views: int = DEFAULT_SPEC.num_views,
        hfov: float = DEFAULT_SPEC.hfov,
        max_depth: float = DEFAULT_SPEC.max_depth,
        camera_height: float = 1.25,
        workers: int = 1,
        method: str = "strip",
        oversample: float = 1.0,
        adaptive: bool = True,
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
        if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
            raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
        if method not in METHODS:
            raise ValueError(f"method must be one of {', '.join(METHODS)}, got {method!r}")
        if not (isinstance(oversample, (int, float)) and math.isfinite(oversample) and oversample > 0):
            raise ValueError(f"oversample must be a finite number > 0, got {oversample!r}")
        self.method, self.oversample, self.adaptive = method, float(oversample), bool(adaptive)
        self.width, self.height, self.num_views = int(width), int(height), int(num_views)
        self.hfov, self.max_depth, self.camera_height = float(hfov), float(max_depth), float(camera_height)
        self.headings = (np.arange(self.num_views) * (2.0 * math.pi / self.num_views)).astype(np.float32)

        triangles, normals, colours = mesh_tables(mesh)
        directions = view_directions(self.width, self.height, self.num_views, self.hfov)
        self._num_rays = n = len(directions)
        if method == "per_view":
            self.workers = min(workers, n)
            bounds = np.linspace(0, n, self.workers + 1).astype(int)
            arrays = (triangles.astype(np.float32), normals, colours, directions.astype(np.float32))
            make = functools.partial(_per_view_tracer, arrays, self.camera_height, self.max_depth)
        else:
            # whole views per process: each casts only the part of the strip its views read
            self.workers = min(workers, self.num_views)
            pixels = self.height * self.width
            bounds = np.linspace(0, self.num_views, self.workers + 1).astype(int) * pixels
            # plane offsets c = n . vertex in float64, before the vertices go to float32
            offsets = np.einsum("ij,ij->i", normals[:-1].astype(np.float64), triangles[:, 0])
            table = np.zeros((len(normals), 8), dtype=np.float32)
            table[:, 0:3] = normals
            table[:-1, 3] = offsets
            table[-1, 3] = 1.0  # the miss row: plane 0 . p = 1, which no ray meets (depth = max_depth)
            table[:, 4:7] = colours
            layout = StripLayout(directions, self.width, self.hfov, self.oversample)
            make = functools.partial(StripTracer, triangles.astype(np.float32), table, layout,
                                     camera_height=self.camera_height, max_depth=self.max_depth,
                                     adaptive=self.adaptive)
        self._bounds = [(int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:])]

        if self.workers == 1:
            self._tracer = make(0, n)
            return
        self._tracer = None
        self._rgb_shm = shared_memory.SharedMemory(create=True, size=3 * n)
        self._depth_shm = shared_memory.SharedMemory(create=True, size=4 * n)
        self._rgb = np.ndarray((n, 3), dtype=np.uint8, buffer=self._rgb_shm.buf)
        self._depth = np.ndarray((n,), dtype=np.float32, buffer=self._depth_shm.buf)
        # fork: spawn would re-run the caller's __main__; the children only touch numpy and embree
        context = multiprocessing.get_context("fork")
        self._connections, self._processes = [], []
        for start, stop in self._bounds:
            ours, theirs = context.Pipe()
            process = context.Process(
                target=_worker, daemon=True,
                args=(theirs, functools.partial(make, start, stop), self._rgb_shm.name,
                      self._depth_shm.name, start, stop, n),
            )
            process.start()
            self._connections.append(ours)
            self._processes.append(process)
        self._finalizer = weakref.finalize(
            self, _shutdown, self._processes, self._connections, [self._rgb_shm, self._depth_shm])
        for conn, process in zip(self._connections, self._processes):
            ready = multiprocessing.connection.wait([conn, process.sentinel], timeout=60.0)
            if conn not in ready or conn.recv() != "ready":
                self.close()
                raise RuntimeError("a panorama render worker did not start")

    @property
    def shape(self) -> tuple:
        return (self.num_views, self.height, self.width)

    def close(self):
        """Stop the worker processes (no-op with workers=1)."""
        if self._tracer is None:
            self._rgb = self._depth = None
            self._finalizer()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def render(self, pose) -> PanoramaFrame:
        """pose = (x, y, z_floor, yaw); the camera sits camera_height above z_floor."""
        if len(pose) != 4:
            raise ValueError(f"pose must be (x, y, z_floor, yaw), got {pose!r}")
        pose = tuple(float(v) for v in pose)
        if not all(math.isfinite(v) for v in pose):
            raise ValueError(f"pose must be finite, got {pose!r}")
        if self._tracer is not None:
            rgb = np.empty((self._num_rays, 3), dtype=np.uint8)
            depth = np.empty(self._num_rays, dtype=np.float32)
            self._tracer.trace(pose, rgb, depth)
        else:
            if self._rgb is None:
                raise RuntimeError("render() after close()")
            for conn in self._connections:
                conn.send(pose)
            for conn in self._connections:
                if conn.recv() != "done":
                    raise RuntimeError("a panorama render worker failed")
            rgb, depth = self._rgb.copy(), self._depth.copy()
        v, h, w = self.shape
        return PanoramaFrame(
            rgb=rgb.reshape(v, h, w, 3),
            depth=depth.reshape(v, h, w),
            headings=self.headings.copy(),
            hfov=self.hfov,
            max_depth=self.max_depth,
        )
