"""Where an agent can stand and walk in a scene mesh: a layered floor grid.

The floor is a grid of square columns (``cell_size``, x/y) over the mesh. Each column may hold
several floor surfaces (a stairs scene has an upper slab above part of the lower floor), found
by casting a downward ray per column through Embree and re-casting from just below each hit.
A surface is *walkable* when it faces up within the maximum slope and the agent's whole height
above it is empty. Walkable cells link to their 8 neighbours when the height difference is at
most the step height and horizontal probes at knee and chest height meet no geometry (thin
walls fall between column rays). A cell is *navigable* when its clearance, the distance over
this graph to the nearest missing link (a wall, an obstacle at body height, a ledge or a hole),
is at least the agent radius: the erosion therefore happens per layer and sees walls, not only
holes in the floor. Connected components are taken over the navigable 8-neighbour graph.

Cells are identified by node ids; ``node_xyz[n]`` is the centre of cell ``n`` on its surface.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import trimesh
from embreex import mesh_construction, rtcore_scene
from scipy.sparse import csgraph

# Neighbour direction d is (di, dj) = DIRECTIONS[d]; the opposite direction is (d + 4) % 8.
DIRECTIONS = np.array([(1, 0), (1, 1), (0, 1), (-1, 1), (-1, 0), (-1, -1), (0, -1), (1, -1)])
DIRECTION_INDEX = {(int(di), int(dj)): d for d, (di, dj) in enumerate(DIRECTIONS)}
_DIRECTION_GRID = np.full((3, 3), -1, dtype=np.int64)
for _d, (_di, _dj) in enumerate(DIRECTIONS):
    _DIRECTION_GRID[_di + 1, _dj + 1] = _d

_RECAST_EPSILON = 1e-3  # metres below a hit where the next downward ray starts
_MAX_HITS_PER_COLUMN = 32
_MAX_CELLS = 40_000_000


class NoNavigableFloorError(ValueError):
    """The mesh has no floor on which the agent fits."""


@dataclass(frozen=True)
class AgentSpec:
    """The agent's body: a cylinder of ``radius`` and ``height`` that climbs steps up to
    ``max_step_height`` and floors tilted up to ``max_slope_deg``."""

    radius: float = 0.15
    height: float = 1.5
    max_step_height: float = 0.2
    max_slope_deg: float = 35.0

    def __post_init__(self):
        for name in ("radius", "height", "max_step_height"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"AgentSpec.{name} must be a positive number, got {value!r}")
        if not 0.0 <= self.max_slope_deg < 90.0:
            raise ValueError(f"AgentSpec.max_slope_deg must be in [0, 90), got {self.max_slope_deg!r}")
        if self.max_step_height >= self.height:
            raise ValueError("AgentSpec.max_step_height must be below AgentSpec.height")


def _as_point(point, name: str = "point") -> np.ndarray:
    p = np.asarray(point, dtype=np.float64)
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        raise ValueError(f"{name} must be a finite [x, y, z], got {point!r}")
    return p


def embree_scene(mesh: trimesh.Trimesh) -> rtcore_scene.EmbreeScene:
    """An Embree scene of the mesh's triangles (float32, as Embree wants)."""
    scene = rtcore_scene.EmbreeScene()
    mesh_construction.TriangleMesh(scene, np.ascontiguousarray(mesh.triangles, dtype=np.float32))
    return scene


def _free_surfaces(scene, xy: np.ndarray, z_top: float, z_bottom: float, agent: AgentSpec):
    """Free floor surfaces under each column, found top-down: (column index, z, rank) with
    rank 0 the highest free surface of its column, and whether open sky is above it. A surface is free when it faces up within
    the slope, the nearest surface above it is at least the agent height away and does not face
    up (else the surface is inside a solid, e.g. the floor under a wall standing on it). Faces at
    the height of a hit (a wall base on the floor) are skipped by re-casting from just below."""
    n = len(xy)
    origins = np.empty((n, 3), dtype=np.float32)
    origins[:, :2] = xy
    origins[:, 2] = z_top
    directions = np.zeros((n, 3), dtype=np.float32)
    directions[:, 2] = -1.0
    cos_slope = math.cos(math.radians(agent.max_slope_deg))
    rays = np.arange(n)
    above_z = np.full(n, np.inf)  # the previous hit of each column: open sky at first
    above_nz = np.full(n, -1.0)
    found = np.zeros(n, dtype=np.int64)
    columns, heights, ranks, skies = [], [], [], []
    for _ in range(_MAX_HITS_PER_COLUMN):
        result = scene.run(origins, directions[: len(origins)], output=1)
        hit = result["primID"] >= 0
        if not hit.any():
            break
        rays = rays[hit]
        z = origins[hit, 2].astype(np.float64) - result["tfar"][hit]
        ng = result["Ng"][hit].astype(np.float64)
        with np.errstate(invalid="ignore", divide="ignore"):
            nz = np.nan_to_num(ng[:, 2] / np.linalg.norm(ng, axis=1), nan=0.0)
        free = (nz >= cos_slope) & (above_z[rays] - z >= agent.height) & (above_nz[rays] <= 1e-3)
        columns.append(rays[free])
        heights.append(z[free])
        ranks.append(found[rays[free]])
        skies.append(np.isinf(above_z[rays[free]]))
        found[rays[free]] += 1
        above_z[rays] = z
        above_nz[rays] = nz
        # Nothing lies below the mesh's lowest point: those rays are done.
        more = z - _RECAST_EPSILON > z_bottom
        rays = rays[more]
        origins = origins[hit][more]
        origins[:, 2] = (z[more] - _RECAST_EPSILON).astype(np.float32)
        if len(rays) == 0:
            break
    if not columns:
        return np.zeros(0, np.int64), np.zeros(0), np.zeros(0, np.int64), np.zeros(0, bool)
    return (np.concatenate(columns), np.concatenate(heights), np.concatenate(ranks),
            np.concatenate(skies))


def table_graph(table: np.ndarray, direction_weights: np.ndarray, extra_targets=None,
                extra_weights=None) -> sp.csr_matrix:
    """CSR graph of a neighbour table ([N, D] node ids, -1 for none) with one weight per
    column; optionally one more node (id N) linked to ``extra_targets``."""
    n, width = table.shape
    valid = table >= 0
    counts = valid.sum(axis=1)
    indices = table[valid]
    data = np.broadcast_to(np.asarray(direction_weights, dtype=np.float64), table.shape)[valid]
    size = n
    if extra_targets is not None:
        counts = np.append(counts, len(extra_targets))
        indices = np.concatenate([indices, extra_targets])
        data = np.concatenate([data, extra_weights])
        size = n + 1
    indptr = np.zeros(size + 1, dtype=np.int64)
    np.cumsum(counts, out=indptr[1:])
    return sp.csr_matrix((data, indices, indptr), shape=(size, size))


class NavigableFloor:
    """Layered navigable floor of a scene; build it with :meth:`from_mesh`."""

    def __init__(self, *, agent: AgentSpec, cell_size: float, origin, shape, bounds,
                 node_ij: np.ndarray, node_z: np.ndarray, columns: np.ndarray,
                 neighbours: np.ndarray, clearance: np.ndarray, roof=None):
        self.agent = agent
        self.cell_size = float(cell_size)
        self.origin = np.asarray(origin, dtype=np.float64)  # (x, y) of the grid's lower corner
        self.shape = (int(shape[0]), int(shape[1]))
        self.bounds = np.asarray(bounds, dtype=np.float64)  # [[xmin, ymin, zmin], [xmax, ymax, zmax]]
        self.node_ij = node_ij
        self.node_z = node_z
        self.node_xyz = np.column_stack(
            [self.origin + (node_ij + 0.5) * self.cell_size, node_z]
        )
        self.columns = columns  # [K, nx, ny] node ids per column, highest surface first, -1 pad
        self.neighbours = neighbours  # [N, 8] walkable links
        self.clearance = clearance  # [N] metres to the nearest missing link
        self.navigable = clearance >= agent.radius - 1e-9
        self._restrict_links()
        self.labels = self._components()
        if roof is not None and np.any(roof & self.navigable):
            # Indoor scenes: ceiling tops form large floors of their own. A component most of
            # whose cells are roof cells is not navigable. (A floor under open sky in a scene
            # without ceilings is kept: it is roof only above the lower floor it connects to.)
            n_comp = int(self.labels.max()) + 1
            nav = self.navigable
            roof_share = (np.bincount(self.labels[nav], weights=roof[nav], minlength=n_comp)
                          / np.bincount(self.labels[nav], minlength=n_comp))
            drop = (self.labels >= 0) & (roof_share[np.maximum(self.labels, 0)] > 0.5)
            if drop.any():
                self.navigable = nav & ~drop
                self._restrict_links()
                self.labels = self._components()
        self.nav_nodes = np.flatnonzero(self.navigable)
        self.cache = {}  # derived data (geodesic graph, fields) kept with the floor

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_mesh(cls, mesh: trimesh.Trimesh, agent: AgentSpec = AgentSpec(),
                  cell_size: float = 0.05) -> "NavigableFloor":
        """Navigable floor of a z-up mesh in metres (raises NoNavigableFloorError)."""
        if not isinstance(mesh, trimesh.Trimesh):
            raise ValueError(f"mesh must be a trimesh.Trimesh, got {type(mesh).__name__}")
        if len(mesh.faces) == 0:
            raise ValueError("mesh has no triangles")
        if not isinstance(agent, AgentSpec):
            raise ValueError(f"agent must be an AgentSpec, got {type(agent).__name__}")
        if not (math.isfinite(cell_size) and cell_size > 0):
            raise ValueError(f"cell_size must be a positive number, got {cell_size!r}")
        if cell_size > agent.radius:
            raise ValueError(f"cell_size {cell_size} must not exceed the agent radius {agent.radius}")
        bounds = np.asarray(mesh.bounds, dtype=np.float64)
        lo, hi = bounds[0], bounds[1]
        nx = max(1, int(math.ceil((hi[0] - lo[0]) / cell_size)))
        ny = max(1, int(math.ceil((hi[1] - lo[1]) / cell_size)))
        if nx * ny > _MAX_CELLS:
            raise ValueError(f"grid of {nx} x {ny} cells is too large; use a larger cell_size")
        origin = lo[:2]
        scene = embree_scene(mesh)

        ii, jj = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
        ii, jj = ii.ravel(), jj.ravel()
        xy = origin + (np.column_stack([ii, jj]) + 0.5) * cell_size
        column, z, rank, sky = _free_surfaces(scene, xy, hi[2] + 1.0, lo[2], agent)
        if len(column) == 0:
            raise NoNavigableFloorError("no upward-facing surface with room for the agent above it")
        layers = int(rank.max()) + 1
        node_ij = np.column_stack([ii[column], jj[column]])
        columns = np.full((layers, nx, ny), -1, dtype=np.int64)
        columns[rank, node_ij[:, 0], node_ij[:, 1]] = np.arange(len(column))
        # Roof cells: under open sky with another floor below (the top of a ceiling slab).
        roof = sky & (columns[min(1, layers - 1), node_ij[:, 0], node_ij[:, 1]] >= 0) & (layers > 1)

        neighbours = cls._link(node_ij, z, columns, agent.max_step_height)
        near_steep = cls._steep_face_columns(mesh, origin, cell_size, (nx, ny), agent)
        cls._probe(scene, neighbours, origin, cell_size, node_ij, z, agent,
                   near_steep[node_ij[:, 0], node_ij[:, 1]])
        clearance = cls._clearance(neighbours, cell_size, agent.radius)
        floor = cls(agent=agent, cell_size=cell_size, origin=origin, shape=(nx, ny), bounds=bounds,
                    node_ij=node_ij, node_z=z, columns=columns, neighbours=neighbours,
                    clearance=clearance, roof=roof)
        if len(floor.nav_nodes) == 0:
            raise NoNavigableFloorError(
                f"no floor area is wide enough for an agent of radius {agent.radius} m")
        return floor

    @staticmethod
    def _link(node_ij, z, columns, max_step):
        """[N, 8] neighbour per direction: the surface of the next column nearest in height,
        when within the step height."""
        layers, nx, ny = columns.shape
        n = len(z)
        neighbours = np.full((n, 8), -1, dtype=np.int64)
        # Dense per-layer height grids (padded by one column) make each direction a shift.
        far = 1e9  # height of an absent surface; finite so that differences stay finite
        heights = np.full((layers, nx + 2, ny + 2), far)
        ids = np.full((layers, nx + 2, ny + 2), -1, dtype=np.int64)
        heights[:, 1:-1, 1:-1] = np.where(columns >= 0, z[np.maximum(columns, 0)], far)
        ids[:, 1:-1, 1:-1] = columns
        own = heights[:, 1:-1, 1:-1]
        for d, (di, dj) in enumerate(DIRECTIONS):
            other = heights[:, 1 + di:nx + 1 + di, 1 + dj:ny + 1 + dj]
            other_ids = ids[:, 1 + di:nx + 1 + di, 1 + dj:ny + 1 + dj]
            for k in range(layers):
                best_dh = np.full((nx, ny), np.inf)
                best_id = np.full((nx, ny), -1, dtype=np.int64)
                for k2 in range(layers):
                    dh = np.abs(other[k2] - own[k])
                    better = dh < best_dh
                    best_dh = np.where(better, dh, best_dh)
                    best_id = np.where(better, other_ids[k2], best_id)
                ok = (columns[k] >= 0) & (best_dh <= max_step)
                neighbours[columns[k][ok], d] = best_id[ok]
        # Keep only mutual links (two surfaces of one column can both be near one surface).
        opposite = (np.arange(8) + 4) % 8
        back = neighbours[np.maximum(neighbours, 0), opposite[None, :]]
        neighbours[(neighbours >= 0) & (back != np.arange(n)[:, None])] = -1
        return neighbours

    @staticmethod
    def _steep_face_columns(mesh, origin, cell_size, shape, agent):
        """[nx, ny] mask of the columns within a cell of a steep face's footprint: the only
        places where a horizontal probe can meet geometry."""
        nx, ny = shape
        steep = np.abs(mesh.face_normals[:, 2]) < math.cos(math.radians(agent.max_slope_deg))
        xy = mesh.triangles[steep][:, :, :2]
        if len(xy) == 0:
            return np.zeros(shape, dtype=bool)
        lo = np.floor((xy.min(axis=1) - origin) / cell_size).astype(np.int64) - 1
        hi = np.floor((xy.max(axis=1) - origin) / cell_size).astype(np.int64) + 1
        lo = np.clip(lo, 0, [nx - 1, ny - 1])
        hi = np.clip(hi, 0, [nx - 1, ny - 1])
        # Rectangles summed through a 2-D difference array.
        diff = np.zeros((nx + 1, ny + 1), dtype=np.int64)
        np.add.at(diff, (lo[:, 0], lo[:, 1]), 1)
        np.add.at(diff, (lo[:, 0], hi[:, 1] + 1), -1)
        np.add.at(diff, (hi[:, 0] + 1, lo[:, 1]), -1)
        np.add.at(diff, (hi[:, 0] + 1, hi[:, 1] + 1), 1)
        return diff.cumsum(axis=0).cumsum(axis=1)[:nx, :ny] > 0

    @staticmethod
    def _probe(scene, neighbours, origin, cell_size, node_ij, z, agent, near_steep):
        """Cut links crossed by geometry at knee or chest height (thin walls, railings)."""
        heights = (agent.max_step_height + 0.05, 0.6 * agent.height)
        centres = origin + (node_ij + 0.5) * cell_size
        for d in range(4):
            src = np.flatnonzero((neighbours[:, d] >= 0) & near_steep)
            if len(src) == 0:
                continue
            step = DIRECTIONS[d].astype(np.float64)
            length = float(np.linalg.norm(step)) * cell_size
            blocked = np.zeros(len(src), dtype=bool)
            for h in heights:
                origins = np.column_stack([centres[src], z[src] + h]).astype(np.float32)
                directions = np.tile(np.append(step / np.linalg.norm(step), 0.0), (len(src), 1))
                hit = scene.run(origins, directions.astype(np.float32),
                                dists=np.full(len(src), length, dtype=np.float32), output=1)
                blocked |= hit["primID"] >= 0
            dst = neighbours[src[blocked], d]
            neighbours[src[blocked], d] = -1
            neighbours[dst, (d + 4) % 8] = -1

    @staticmethod
    def _clearance(neighbours, cell_size, radius):
        """Distance from each cell centre to the nearest missing link, over the walkable graph
        (only up to a little beyond the radius; farther cells get that cap)."""
        n = len(neighbours)
        step = np.linalg.norm(DIRECTIONS, axis=1) * cell_size
        missing = neighbours < 0
        boundary = np.flatnonzero(missing.any(axis=1))
        # The obstacle sits half a cell beyond the last free centre; distances are measured to
        # the blocked cell's centre and corrected by that half cell below.
        source_weight = np.where(missing[boundary], step[None, :], np.inf).min(axis=1)
        graph = table_graph(neighbours, step, extra_targets=boundary, extra_weights=source_weight)
        limit = radius + 3 * cell_size
        dist = csgraph.dijkstra(graph, directed=True, indices=n, limit=limit)[:n]
        return np.minimum(dist, limit) - 0.5 * cell_size

    def _restrict_links(self):
        nav = self.navigable
        nb = self.neighbours
        self.nav_neighbours = np.where(
            nav[:, None] & (nb >= 0) & nav[np.maximum(nb, 0)], nb, -1).astype(np.int64)

    def _components(self):
        nav = self.navigable
        n = len(nav)
        graph = table_graph(self.nav_neighbours, np.ones(8))
        _, raw = csgraph.connected_components(graph, directed=False)
        labels = np.full(n, -1, dtype=np.int64)
        if nav.any():
            uniq, inverse, counts = np.unique(raw[nav], return_inverse=True, return_counts=True)
            rank = np.empty(len(uniq), dtype=np.int64)
            rank[np.argsort(-counts, kind="stable")] = np.arange(len(uniq))
            labels[nav] = rank[inverse]
        return labels

    # ------------------------------------------------------------------ look-ups
    @property
    def num_components(self) -> int:
        return int(self.labels.max()) + 1

    def column_of(self, x: float, y: float):
        """(i, j) grid column holding (x, y), or None outside the grid."""
        i = int(math.floor((x - self.origin[0]) / self.cell_size))
        j = int(math.floor((y - self.origin[1]) / self.cell_size))
        if 0 <= i < self.shape[0] and 0 <= j < self.shape[1]:
            return i, j
        return None

    def _surface_below(self, x, y, z, navigable_only, below=None):
        """Node of the highest surface in (x, y)'s column at most a step above z and at most
        ``below`` under it, or -1."""
        ij = self.column_of(x, y)
        if ij is None:
            return -1
        tolerance = self.agent.max_step_height
        for node in self.columns[:, ij[0], ij[1]]:
            if node < 0:
                break
            if navigable_only and not self.navigable[node]:
                continue
            h = self.node_z[node]
            if h <= z + tolerance:
                if below is not None and z - h > below:
                    return -1
                return int(node)
        return -1

    def node_at(self, point) -> int:
        """Navigable cell under the point (the floor at most the agent height below it and at
        most a step above it), or -1."""
        p = _as_point(point)
        return self._surface_below(p[0], p[1], p[2], True, below=self.agent.height)

    def node_near(self, x: float, y: float, z: float) -> int:
        """Navigable cell of (x, y)'s column nearest in height to z within a step, or -1
        (how a walking agent keeps its layer)."""
        ij = self.column_of(x, y)
        if ij is None:
            return -1
        best, best_dh = -1, self.agent.max_step_height
        for node in self.columns[:, ij[0], ij[1]]:
            if node < 0:
                break
            dh = abs(self.node_z[node] - z)
            if self.navigable[node] and dh <= best_dh:
                best, best_dh = int(node), dh
        return best

    def snap_node(self, point, max_distance: float = 1.0) -> int:
        """Nearest navigable cell to a point, or -1. Surfaces more than a step above the point
        are not considered; among the rest the cost is horizontal distance combined with the
        height above the surface, so the layer closest below the point wins. ``max_distance``
        bounds the horizontal distance."""
        p = _as_point(point)
        if not (math.isfinite(max_distance) and max_distance >= 0):
            raise ValueError(f"max_distance must be a non-negative number, got {max_distance!r}")
        own = self._surface_below(p[0], p[1], p[2], True, below=self.agent.height)
        if own >= 0:
            return own
        r = int(math.ceil(max_distance / self.cell_size))
        ci = int(math.floor((p[0] - self.origin[0]) / self.cell_size))
        cj = int(math.floor((p[1] - self.origin[1]) / self.cell_size))
        i0, i1 = max(ci - r, 0), min(ci + r + 1, self.shape[0])
        j0, j1 = max(cj - r, 0), min(cj + r + 1, self.shape[1])
        if i0 >= i1 or j0 >= j1:
            return -1
        nodes = self.columns[:, i0:i1, j0:j1].ravel()
        nodes = nodes[nodes >= 0]
        nodes = nodes[self.navigable[nodes]]
        xyz = self.node_xyz[nodes]
        dz = p[2] - xyz[:, 2]
        dxy2 = ((xyz[:, :2] - p[:2]) ** 2).sum(axis=1)
        ok = (dz >= -self.agent.max_step_height) & (dxy2 <= max_distance ** 2)
        if not ok.any():
            return -1
        cost = np.where(ok, dxy2 + dz ** 2, np.inf)
        return int(nodes[np.argmin(cost)])

    def point_on_node(self, point, node: int) -> np.ndarray:
        """The point moved onto cell ``node``'s surface: its own (x, y) when inside that cell,
        else the cell centre."""
        p = _as_point(point)
        ij = self.column_of(p[0], p[1])
        if ij is not None and ij == tuple(self.node_ij[node]):
            return np.array([p[0], p[1], self.node_z[node]])
        return self.node_xyz[node].copy()

    def snap(self, point, max_distance: float = 1.0):
        """Nearest navigable point on the floor (x, y, floor z), or None (see snap_node)."""
        node = self.snap_node(point, max_distance)
        if node < 0:
            return None
        return self.point_on_node(point, node)

    def is_navigable(self, point) -> bool:
        """True when the agent can stand at the point's (x, y) on a floor at most its height
        below the point (and at most a step above it)."""
        return self.node_at(point) >= 0

    def floor_height(self, x: float, y: float, z_hint=None):
        """Height of the floor at (x, y) closest below ``z_hint`` (plus a step), the highest
        one when z_hint is None; navigable surfaces are preferred over other walkable ones
        (a table top, a ceiling top). None when there is none."""
        ij = self.column_of(float(x), float(y))
        if ij is None:
            return None
        nodes = [int(n) for n in self.columns[:, ij[0], ij[1]] if n >= 0]
        if z_hint is not None:
            nodes = [n for n in nodes if self.node_z[n] <= float(z_hint) + self.agent.max_step_height]
        if not nodes:
            return None
        navigable = [n for n in nodes if self.navigable[n]]
        return float(self.node_z[(navigable or nodes)[0]])

    def component(self, point) -> int:
        """Connected component of the navigable cell under the point, -1 if not navigable."""
        node = self.node_at(point)
        return int(self.labels[node]) if node >= 0 else -1

    def largest_component(self) -> int:
        """Label of the component with the most navigable cells (labels are sorted by size)."""
        return 0

    def sample_point(self, rng: np.random.Generator, component=None) -> np.ndarray:
        """A uniformly random navigable point (in ``component`` when given)."""
        if not isinstance(rng, np.random.Generator):
            raise ValueError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
        if component is None:
            nodes = self.nav_nodes
        else:
            if not 0 <= int(component) < self.num_components:
                raise ValueError(f"component {component!r} does not exist "
                                 f"(0..{self.num_components - 1})")
            nodes = np.flatnonzero(self.labels == int(component))
        node = int(nodes[rng.integers(len(nodes))])
        jitter = (rng.random(2) - 0.5) * 0.999 * self.cell_size
        x, y, z = self.node_xyz[node]
        return np.array([x + jitter[0], y + jitter[1], z])

    # ------------------------------------------------------------------ straight lines
    def trace(self, start_nodes, start_xy, end_xy) -> np.ndarray:
        """Walk straight segments over the navigable graph, in half-cell steps, starting on
        cells ``start_nodes``; returns the cell reached at each end, -1 where a segment leaves
        the navigable floor (or changes height by more than a step between cells)."""
        cur = np.array(start_nodes, dtype=np.int64).reshape(-1)
        a = np.asarray(start_xy, dtype=np.float64).reshape(-1, 2)
        b = np.asarray(end_xy, dtype=np.float64).reshape(-1, 2)
        if not (len(cur) == len(a) == len(b)):
            raise ValueError("trace needs as many start nodes, start points and end points")
        length = np.linalg.norm(b - a, axis=1)
        steps = np.maximum(np.ceil(length / (0.5 * self.cell_size)).astype(np.int64), 1)
        cur = np.where(cur >= 0, cur, -1)
        ij = self.node_ij[np.maximum(cur, 0)].copy()
        for k in range(1, int(steps.max()) + 1 if len(steps) else 0):
            t = np.minimum(k / steps, 1.0)[:, None]
            p = a + (b - a) * t
            nij = np.floor((p - self.origin) / self.cell_size).astype(np.int64)
            delta = nij - ij
            moved = (delta != 0).any(axis=1) & (cur >= 0)
            if not moved.any():
                continue
            bad = moved & (np.abs(delta) > 1).any(axis=1)
            d = _DIRECTION_GRID[np.clip(delta[:, 0], -1, 1) + 1, np.clip(delta[:, 1], -1, 1) + 1]
            nxt = np.where(moved, self.nav_neighbours[np.maximum(cur, 0), np.maximum(d, 0)], cur)
            nxt[bad] = -1
            cur = np.where(cur >= 0, nxt, -1)
            ij = np.where(moved[:, None], nij, ij)
        return cur

    def line_of_sight(self, a, b) -> bool:
        """True when the straight walk from navigable point a to (x, y) of b stays navigable
        and ends on b's cell."""
        a = _as_point(a, "a")
        b = _as_point(b, "b")
        start = self.node_at(a)
        goal = self.node_at(b)
        if start < 0 or goal < 0:
            return False
        return int(self.trace([start], a[None, :2], b[None, :2])[0]) == goal
