"""The fast panorama path: one shared cylindrical cast, resampled into the pinhole views.

The num_views pinhole views overlap (12 views of 90 degrees see every direction three times), so
casting each view's rays on its own casts the same directions several times. Here one cylindrical
strip of rays around the camera is cast once per frame and every pinhole pixel reads the strip
sample nearest to its own direction:

- The strip: columns at azimuths (j + 0.5) * 2 pi / columns (counter-clockwise from the agent's
  heading), rows at heights v = tan(elevation), i.e. ray directions (cos phi, sin phi, v) with a unit
  horizontal part. Its density matches the centre of the pinhole views (1 / focal length per sample
  in both azimuth and v, times `oversample`), where they are sparsest; only the samples some pixel
  reads are cast (12 x 128^2 pixels read 51k samples: 3.8x fewer rays than per view).
- Per pixel, precomputed once per resolution: the index of its nearest strip sample and its own
  ray direction (forward component 1 along the view axis, as in the per-view renderer).
- Colour: the strip sample's shaded colour (face colour, Lambert term of the sample's ray, which
  is at most half a strip sample off the pixel's: mostly the same uint8, sometimes 1 off).
- Depth: not the strip sample's distance but the pixel's own ray intersected with the plane of the
  triangle the strip sample hit: 1 / depth = m . d_pixel with m = n / (c - n . camera) for the
  plane n . p = c. That is the per-view renderer's depth along the view axis (up to float
  rounding) on any pixel whose nearest strip sample lies on the plane of the pixel's own hit; only
  pixels next to an edge between surfaces (an occlusion boundary, a corner, a colour boundary) can
  take the neighbouring surface, and a feature thinner than a pixel may be hit by a strip sample
  and no pixel centre (or the other way round).
- adaptive (the default of PanoramaRenderer): every other column and row of the strip is cast
  first; a sample in between whose coarse neighbours (2 or 4) all hit one surface (same plane and
  colour: the same depth and colour for any triangle of it) takes that surface without a ray, the
  rest are cast. About 30 % of the strip's rays in indoor scenes; the price: a feature narrower
  than two strip samples that no coarse sample hits is lost (0-0.05 % of the pixels in the
  procedural scenes). adaptive=False casts the whole strip.

Depth is clipped at max_depth the same way as the per-view renderer: a pixel whose plane lies
further than max_depth along its view axis reads as a miss (max_depth, black).
"""

from __future__ import annotations

import math

import numpy as np
from embreex import rtcore_scene
from embreex.mesh_construction import TriangleMesh

AMBIENT = 0.25  # share of the colour a surface shows when seen edge-on (both methods)


class StripLayout:
    """Strip geometry and the pixel -> strip sample map for one resolution (all views).

    pixel_directions: [N, 3] float64, the pinhole rays in base_link at yaw 0 (forward component 1).
    """

    def __init__(self, pixel_directions: np.ndarray, width: int, hfov: float, oversample: float = 1.0):
        if not oversample > 0:
            raise ValueError(f"oversample must be > 0, got {oversample}")
        d = np.asarray(pixel_directions, dtype=np.float64)
        self.pixel_directions = d
        focal = (width / 2.0) / math.tan(hfov / 2.0)
        density = focal * float(oversample)  # strip samples per radian of azimuth and per unit v
        horizontal = np.hypot(d[:, 0], d[:, 1])
        phi = np.arctan2(d[:, 1], d[:, 0]) % (2.0 * math.pi)
        v = d[:, 2] / horizontal
        self.columns = 2 * int(math.ceil(math.pi * density))  # even: every other column wraps round
        self.dv = 1.0 / density
        v_max = float(np.abs(v).max())
        # rows centred on v = 0 like the pinhole rows; the outermost pixel lies within half a row
        self.rows = int(math.ceil(2.0 * v_max / self.dv - 1e-9)) + 1
        col = np.rint(phi * (self.columns / (2.0 * math.pi)) - 0.5).astype(np.int64) % self.columns
        row = np.clip(np.rint(v / self.dv + self.rows / 2.0 - 0.5).astype(np.int64), 0, self.rows - 1)
        # column-major (one azimuth after the other): embree casts these a few % faster than rows
        self.sample_of_pixel = col * self.rows + row

    def coarse_and_fine(self, samples: np.ndarray):
        """Split flat sample indices for an adaptive cast: the coarse samples (even columns; even rows
        and the last row) the given samples need, the other samples, and each of those' four coarse
        neighbours [F, 4] (left/right columns x lower/upper rows; a pair repeats on a coarse line)."""
        col, row = np.divmod(samples, self.rows)
        last = self.rows - 1
        on_row = (row % 2 == 0) | (row == last)
        is_coarse = on_row & (col % 2 == 0)
        fine = samples[~is_coarse]
        col, row, on_row = col[~is_coarse], row[~is_coarse], on_row[~is_coarse]
        left = col - col % 2
        right = np.where(col % 2 == 1, (left + 2) % self.columns, left)
        lower = np.where(on_row, row, row - 1)
        upper = np.where(on_row, row, np.minimum(row + 1, last))
        corners = np.stack([left * self.rows + lower, right * self.rows + lower,
                            left * self.rows + upper, right * self.rows + upper], axis=1)
        coarse = np.union1d(samples[is_coarse], corners.ravel())
        return coarse, fine, corners

    def sample_directions(self, samples: np.ndarray) -> np.ndarray:
        """Strip ray directions [S, 3] (unit horizontal part) of flat sample indices, yaw 0."""
        col, row = np.divmod(samples, self.rows)
        phi = (col + 0.5) * (2.0 * math.pi / self.columns)
        v = (row + 0.5 - self.rows / 2.0) * self.dv
        return np.stack([np.cos(phi), np.sin(phi), v], axis=-1)


class StripTracer:
    """Renders the pixels [start, stop) of a panorama from one strip cast (in this process or a worker).

    table: [P + 1, 8] float32 per triangle (plus a last row for a miss, primID -1):
    world normal (3), plane offset c = n . vertex, colour (3), unused.
    adaptive: cast every other strip column and row first, then only those other samples whose
    coarse neighbours disagree (hit surfaces of different planes or colours); a sample whose
    neighbours agree takes their surface. About a third of the rays; a feature narrower than two
    strip samples that no coarse sample hits is lost.
    """

    def __init__(self, triangles, table, layout: StripLayout, start: int, stop: int,
                 camera_height: float, max_depth: float, adaptive: bool = False):
        self.scene = rtcore_scene.EmbreeScene()
        TriangleMesh(self.scene, triangles)
        self.camera_height, self.max_depth = float(camera_height), float(max_depth)
        self.normal_x, self.normal_y, self.normal_z, self.offset = (
            np.ascontiguousarray(table[:, i]) for i in range(4))
        self.colours = np.ascontiguousarray(table[:, 4:8])  # rgb and a pad: 16-byte rows gather fast
        self.adaptive = bool(adaptive)

        pixel_samples = layout.sample_of_pixel[start:stop]
        read = np.unique(pixel_samples)  # the strip samples these pixels read
        if self.adaptive:
            # triangles that render alike (same plane, same colour) are one surface
            key = np.round(table[:, :7].astype(np.float64) * [1e5, 1e5, 1e5, 1e4, 1, 1, 1])
            self.surface = np.unique(key, axis=0, return_inverse=True)[1].ravel().astype(np.int32)
            coarse, fine, corners = layout.coarse_and_fine(read)
            samples = np.concatenate([coarse, fine])  # the coarse samples first, cast as one block
            self.corners = np.ascontiguousarray(np.searchsorted(coarse, corners).T)  # [4, F]
        else:
            samples, coarse = read, read
        self.num_coarse = len(coarse)
        order = np.argsort(samples)  # position in `samples` of each pixel's sample
        self.index = order[np.searchsorted(samples[order], pixel_samples)].astype(np.intp)
        directions = layout.sample_directions(samples)
        self.base = directions.astype(np.float32)  # [S, 3] at yaw 0
        self.base_x, self.base_y, self.base_z = (np.ascontiguousarray(self.base[:, i]) for i in range(3))
        self.inverse_norm = (1.0 / np.linalg.norm(directions, axis=1)).astype(np.float32)
        pixels = layout.pixel_directions[start:stop]
        self.pixel_x, self.pixel_y, self.pixel_z = (np.ascontiguousarray(pixels[:, i], dtype=np.float32)
                                                     for i in range(3))
        # cast as far as the most oblique pixel may see: depth <= max_depth along its view axis is a
        # horizontal distance <= max_depth / cos(azimuth off the axis); each pixel clips its own
        self.far = float(self.max_depth * np.hypot(pixels[:, 0], pixels[:, 1]).max() * (1.0 + 1e-6))
        # per frame, the surfaces' terms per triangle when there are fewer triangles than samples
        self.per_triangle = len(table) <= len(samples)

        n = len(samples)
        self.world = np.empty((self.num_coarse, 3), dtype=np.float32)
        self.prim = np.empty(n, dtype=np.intp)
        self.sample_rgb = np.empty((n, 3), dtype=np.uint8)
        self.inverse_depth = np.empty(len(self.index), dtype=np.float32)
        self._scratch = np.empty(len(self.index), dtype=np.float32)
        self._beyond = np.empty(len(self.index), dtype=bool)
        self.rays_cast = 0  # in the last trace()

    @property
    def num_samples(self) -> int:
        return len(self.base)

    def _cast(self, origin, rows, yaw_cos, yaw_sin):
        """primIDs of the strip samples `rows` (a slice or an index array) at this pose."""
        base = self.base[rows]
        world = self.world[rows] if isinstance(rows, slice) else np.empty_like(base)
        # base_link -> world: rotate by yaw (elementwise, so any split of the rays rounds alike)
        np.multiply(base[:, 0], yaw_cos, out=world[:, 0])
        world[:, 0] -= yaw_sin * base[:, 1]
        np.multiply(base[:, 0], yaw_sin, out=world[:, 1])
        world[:, 1] += yaw_cos * base[:, 1]
        world[:, 2] = base[:, 2]
        origins = np.broadcast_to(origin, world.shape)
        self.rays_cast += len(world)
        return self.scene.run(origins, world, dists=np.full(len(world), self.far, dtype=np.float32))

    def trace(self, pose, rgb_out, depth_out):
        x, y, z, yaw = pose
        cz = z + self.camera_height
        c, s = math.cos(yaw), math.sin(yaw)
        origin = np.array([x, y, cz], dtype=np.float32)
        self.rays_cast = 0
        # mode="wrap" takes: primID -1 (miss) picks the tables' last row, and no bounds checks
        prim, coarse = self.prim, self.num_coarse
        prim[:coarse] = self._cast(origin, slice(0, coarse), c, s)
        if coarse < len(prim):
            # the other samples: their coarse neighbours' surface where all four agree, else cast
            seen = np.take(np.take(self.surface, prim[:coarse], mode="wrap"), self.corners, mode="wrap")
            agree = np.equal(seen[0], seen[1])
            agree &= seen[0] == seen[2]
            agree &= seen[0] == seen[3]
            np.take(prim[:coarse], self.corners[0], mode="wrap", out=prim[coarse:])
            disputed = np.flatnonzero(~agree)
            if len(disputed):
                disputed += coarse
                prim[disputed] = self._cast(origin, disputed, c, s)

        # each sample's surface: its normal in base_link (for the Lambert term) and its plane
        # n . p = c as m = n / (c - n . camera), so that 1 / depth = m . d for any ray d from the camera
        if self.per_triangle:
            terms = [np.take(t, prim, mode="wrap") for t in self._surface_terms(
                self.normal_x, self.normal_y, self.normal_z, self.offset, x, y, cz, c, s)]
        else:
            terms = self._surface_terms(*(np.take(t, prim, mode="wrap") for t in (
                self.normal_x, self.normal_y, self.normal_z, self.offset)), x, y, cz, c, s)
        normal_x, normal_y, normal_z, mx, my, mz = terms

        # the samples' colours, shaded as per view (Lambert term of the sample's own ray)
        cosine = normal_x * self.base_x
        cosine += normal_y * self.base_y
        cosine += normal_z * self.base_z
        np.abs(cosine, out=cosine)
        cosine *= self.inverse_norm
        cosine *= 1.0 - AMBIENT
        cosine += AMBIENT
        rgb = np.take(self.colours, prim, axis=0, mode="wrap")
        rgb *= cosine[:, None]
        rgb += 0.5
        self.sample_rgb[:] = rgb[:, :3]

        # per pixel: its sample's colour, and 1 / depth = m . d_pixel, its own ray against the plane
        index, inverse, scratch = self.index, self.inverse_depth, self._scratch
        rgb_pixels = rgb_out.view(_RGB).reshape(-1)  # one 3-byte item per pixel
        np.take(self.sample_rgb.view(_RGB).reshape(-1), index, mode="wrap", out=rgb_pixels)
        np.take(mx, index, mode="wrap", out=inverse)
        inverse *= self.pixel_x
        np.take(my, index, mode="wrap", out=scratch)
        scratch *= self.pixel_y
        inverse += scratch
        np.take(mz, index, mode="wrap", out=scratch)
        scratch *= self.pixel_z
        inverse += scratch
        limit = 1.0 / self.max_depth
        beyond = np.less(inverse, limit, out=self._beyond)
        if beyond.any():
            # a plane beyond max_depth along the pixel's view axis (or behind it): a miss, as per view
            np.putmask(rgb_pixels, beyond, _BLACK)
        np.maximum(inverse, limit, out=inverse)
        np.reciprocal(inverse, out=depth_out)

    @staticmethod
    def _surface_terms(nx, ny, nz, offset, x, y, cz, c, s):
        """Elementwise (per triangle or per sample alike): the normal in base_link (rotated by -yaw)
        and m = n / (c - n . camera) in base_link. A plane through the camera is only ever seen
        edge-on: its distance is kept off zero."""
        distance = offset - nx * x
        distance -= ny * y
        distance -= nz * cz
        np.copysign(np.maximum(np.abs(distance), 1e-6), distance, out=distance)
        inverse = np.reciprocal(distance, out=distance)
        base_x = nx * c
        base_x += ny * s
        base_y = ny * c
        base_y -= nx * s
        return base_x, base_y, nz, base_x * inverse, base_y * inverse, nz * inverse


_RGB = np.dtype("V3")
_BLACK = np.zeros(1, dtype=_RGB)
