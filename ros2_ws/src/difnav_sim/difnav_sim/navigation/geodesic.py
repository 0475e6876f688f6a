"""Geodesic distances and shortest paths over the layered navigable floor.

Distances are Dijkstra distances (scipy.sparse.csgraph) over a 32-neighbour graph of the
navigable cells: besides the 8 neighbours, each cell links to the cells at offsets (1, 2),
(1, 3) and (2, 3) (all signs and orders) when the straight segment between the two centres
crosses only navigable cells linked step by step, so links also respect layers and step
heights. Edge weights are the 3-D Euclidean lengths (horizontal offset and vertical rise).
Longer links bound the 8-neighbour graph's direction error (up to 8 %) to about 1.3 %.
Paths are string-pulled (straight shortcuts over the floor) and resampled.
"""

from __future__ import annotations

import math
from collections import OrderedDict

import numpy as np
import scipy.sparse as sp
from scipy.sparse import csgraph

from .navigability import DIRECTION_INDEX, NavigableFloor, _as_point

_FIELD_CACHE_SIZE = 16


class UnreachableError(ValueError):
    """No navigable path joins two points."""


def _stencil():
    """[(dx, dy, moves)]: the 32 offsets with coprime components up to 3 and, for each, the
    unit moves between the cells its centre-to-centre segment crosses."""
    offsets = []
    for dx in range(-3, 4):
        for dy in range(-3, 4):
            if (dx, dy) != (0, 0) and math.gcd(abs(dx), abs(dy)) == 1:
                offsets.append((dx, dy))
    stencil = []
    # Samples never fall exactly on a cell corner, where the segment passes diagonally.
    t = np.concatenate([[0.0], (np.arange(6000) + 0.5) / 6000, [1.0]])
    for dx, dy in offsets:
        cells = np.floor(np.column_stack([0.5 + dx * t, 0.5 + dy * t])).astype(int)
        keep = np.ones(len(cells), dtype=bool)
        keep[1:] = (cells[1:] != cells[:-1]).any(axis=1)
        cells = cells[keep]
        moves = [DIRECTION_INDEX[(int(a), int(b))] for a, b in np.diff(cells, axis=0)]
        stencil.append((dx, dy, moves))
    return stencil


STENCIL = _stencil()


_SOURCE_SLOTS = 9  # a field's source point links to its cell and that cell's 8 neighbours


def geodesic_graph(floor: NavigableFloor, rebuild: bool = False) -> sp.csr_matrix:
    """The floor's 32-neighbour navigable graph, symmetric CSR of N + 1 nodes, built once per
    floor. The last node is a field's source point: its row holds reserved slots that
    GeodesicField fills in place."""
    if not isinstance(floor, NavigableFloor):
        raise ValueError(f"floor must be a NavigableFloor, got {type(floor).__name__}")
    if not rebuild and "geodesic_graph" in floor.cache:
        return floor.cache["geodesic_graph"]
    n = len(floor.node_z)
    table = floor.nav_neighbours
    z = floor.node_z
    offsets = {(dx, dy): k for k, (dx, dy, _) in enumerate(STENCIL)}
    rows, cols, data = [], [], []

    def walk(start, moves):
        cur = start
        for d in moves:
            cur = np.where(cur >= 0, table[np.maximum(cur, 0), d], -1)
        return cur

    for k, (dx, dy, moves) in enumerate(STENCIL):
        back = offsets[(-dx, -dy)]
        if back < k:
            continue  # done with its opposite
        src = floor.nav_nodes
        dst = walk(src, moves)
        ok = dst >= 0
        src, dst = src[ok], dst[ok]
        # A link counts only when the reverse walk is navigable too (corner choices differ).
        ok = walk(dst, STENCIL[back][2]) == src
        src, dst = src[ok], dst[ok]
        w = np.sqrt((dx ** 2 + dy ** 2) * floor.cell_size ** 2 + (z[dst] - z[src]) ** 2)
        rows += [src, dst]
        cols += [dst, src]
        data += [w, w]
    # CSR by scattering: a node has at most one link per direction, so each direction's
    # entries go to distinct rows; the last row holds the source's reserved slots.
    counts = np.zeros(n + 1, dtype=np.int64)
    for r in rows:
        counts[r] += 1
    counts[n] = _SOURCE_SLOTS
    indptr = np.zeros(n + 2, dtype=np.int64)
    np.cumsum(counts, out=indptr[1:])
    indices = np.full(indptr[-1], n, dtype=np.int32)
    values = np.ones(indptr[-1])
    position = indptr[:-1].copy()
    for r, c, w in zip(rows, cols, data):
        p = position[r]
        indices[p] = c
        values[p] = w
        position[r] += 1
    graph = sp.csr_matrix((values, indices, indptr.astype(np.int32)), shape=(n + 1, n + 1))
    floor.cache["geodesic_graph"] = graph
    return graph


def _set_source(graph: sp.csr_matrix, targets: np.ndarray, weights: np.ndarray):
    """Link the graph's source node to ``targets`` (unused slots loop onto itself)."""
    k = len(targets)
    graph.indices[-_SOURCE_SLOTS:] = graph.shape[0] - 1
    graph.data[-_SOURCE_SLOTS:] = 1.0
    graph.indices[-_SOURCE_SLOTS:][:k] = targets
    graph.data[-_SOURCE_SLOTS:][:k] = weights


def _neighbourhood(floor: NavigableFloor, node: int) -> np.ndarray:
    """The cell and its navigable 8 neighbours."""
    nb = floor.nav_neighbours[node]
    return np.concatenate([[node], nb[nb >= 0]])


class GeodesicField:
    """Geodesic distance from every navigable cell to one goal point (cached per goal).

    The goal is snapped to the navigable floor (within ``max_snap`` metres). With
    ``max_distance`` the field is computed only out to that distance (farther is inf), which
    is much cheaper for local questions.
    """

    def __init__(self, floor: NavigableFloor, goal, max_distance=None, max_snap: float = 1.0):
        if not isinstance(floor, NavigableFloor):
            raise ValueError(f"floor must be a NavigableFloor, got {type(floor).__name__}")
        goal = _as_point(goal, "goal")
        if max_distance is not None and not (max_distance > 0):
            raise ValueError(f"max_distance must be positive or None, got {max_distance!r}")
        self.floor = floor
        self.max_snap = float(max_snap)
        node = floor.snap_node(goal, max_snap)
        if node < 0:
            raise UnreachableError(f"goal {goal.tolist()} is not within {max_snap} m of the navigable floor")
        self.goal_node = node
        self.goal = floor.point_on_node(goal, node)
        self.max_distance = max_distance
        graph = geodesic_graph(floor)
        seeds = _neighbourhood(floor, node)
        seed_weights = np.maximum(np.linalg.norm(floor.node_xyz[seeds] - self.goal, axis=1), 1e-9)
        source = len(floor.node_z)
        _set_source(graph, seeds, seed_weights)
        dist, pred = csgraph.dijkstra(
            graph, directed=True, indices=source,
            return_predecessors=True, limit=np.inf if max_distance is None else float(max_distance))
        self.node_distance = dist[:source]
        self.predecessors = pred[:source]
        self._source = source

    def _entry(self, point):
        """(distance, first cell) from a point: over its cell and that cell's neighbours."""
        floor = self.floor
        node = floor.snap_node(point, self.max_snap)
        if node < 0:
            return math.inf, -1, None
        p = floor.point_on_node(point, node)
        cells = _neighbourhood(floor, node)
        d = np.linalg.norm(floor.node_xyz[cells] - p, axis=1) + self.node_distance[cells]
        if node == self.goal_node or self.goal_node in cells:
            direct = float(np.linalg.norm(self.goal - p))
            if direct <= d.min():
                return direct, self.goal_node, p
        best = int(np.argmin(d))
        return float(d[best]), int(cells[best]), p

    def distance(self, points):
        """Geodesic distance from point(s) ([3] or [N, 3]) to the goal; inf when unreachable
        or farther than max_distance. Points off the floor are snapped first."""
        pts = np.asarray(points, dtype=np.float64)
        if pts.shape == (3,):
            return self._entry(pts)[0]
        if pts.ndim != 2 or pts.shape[1] != 3:
            raise ValueError(f"points must be [3] or [N, 3], got shape {pts.shape}")
        return np.array([self._entry(p)[0] for p in pts])

    def cell_path(self, start):
        """(start on the floor, node ids from the start's first cell to the goal's cell)."""
        d, node, p = self._entry(start)
        if not math.isfinite(d):
            raise UnreachableError(f"no navigable path from {np.asarray(start).tolist()} to the goal "
                                   f"{self.goal.tolist()}")
        nodes = [node]
        while True:
            prev = int(self.predecessors[nodes[-1]])
            if prev < 0 or prev == self._source:
                break
            nodes.append(prev)
        return p, np.array(nodes, dtype=np.int64)


def field_for(floor: NavigableFloor, goal, max_distance=None) -> GeodesicField:
    """A GeodesicField for the goal, kept in the floor's cache (least recently used out)."""
    goal = _as_point(goal, "goal")
    cache = floor.cache.setdefault("fields", OrderedDict())
    key = (round(float(goal[0]), 4), round(float(goal[1]), 4), round(float(goal[2]), 4), max_distance)
    field = cache.get(key)
    if field is None:
        field = GeodesicField(floor, goal, max_distance=max_distance)
        cache[key] = field
        while len(cache) > _FIELD_CACHE_SIZE:
            cache.popitem(last=False)
    else:
        cache.move_to_end(key)
    return field


def geodesic_distance(floor: NavigableFloor, a, b) -> float:
    """Geodesic distance between points a and b (inf when not connected)."""
    try:
        return float(field_for(floor, b).distance(_as_point(a, "a")))
    except UnreachableError:
        return math.inf


def string_pull(floor: NavigableFloor, points: np.ndarray, nodes: np.ndarray):
    """Shortcut a polyline over the floor: from each kept point, jump to the farthest later
    point reachable in a straight navigable line. Returns the kept indices."""
    keep = [0]
    i = 0
    last = len(points) - 1
    while i < last:
        later = np.arange(i + 1, last + 1)
        ends = floor.trace(np.full(len(later), nodes[i]), np.repeat(points[i:i + 1, :2], len(later), 0),
                           points[later, :2])
        visible = later[ends == nodes[later]]
        i = int(visible.max()) if len(visible) else i + 1
        keep.append(i)
    return np.array(keep)


def shortest_path(floor: NavigableFloor, start, goal, spacing: float = 0.25) -> np.ndarray:
    """Shortest navigable path from start to goal as [M, 3] floor points about ``spacing``
    metres apart (horizontal arc length), start and goal included; raises UnreachableError."""
    if not (math.isfinite(spacing) and spacing > 0):
        raise ValueError(f"spacing must be a positive number, got {spacing!r}")
    field = field_for(floor, goal)
    start_point, nodes = field.cell_path(_as_point(start, "start"))
    goal_point = field.goal
    points = np.vstack([start_point, floor.node_xyz[nodes], goal_point])
    node_of = np.concatenate([[nodes[0]], nodes, [field.goal_node]])
    start_node = floor.snap_node(start_point, field.max_snap)
    node_of[0] = start_node
    corners = string_pull(floor, points, node_of)
    corner_points, corner_nodes = points[corners], node_of[corners]

    out = [corner_points[0]]
    for k in range(len(corners) - 1):
        a, b = corner_points[k], corner_points[k + 1]
        length = float(np.linalg.norm(b[:2] - a[:2]))
        count = max(int(math.ceil(length / spacing - 1e-9)), 1)
        t = np.arange(1, count + 1) / count
        xy = a[:2] + (b[:2] - a[:2]) * t[:, None]
        reached = floor.trace(np.full(count, corner_nodes[k]), np.repeat(a[None, :2], count, 0), xy)
        z = floor.node_z[np.maximum(reached, 0)]
        for m in np.flatnonzero(reached < 0):
            # Sampled off the exact corner sequence of the walk: take the cell's surface
            # nearest the segment's height.
            node = floor.node_near(xy[m, 0], xy[m, 1], a[2] + (b[2] - a[2]) * t[m])
            z[m] = floor.node_z[node] if node >= 0 else a[2] + (b[2] - a[2]) * t[m]
        z[-1] = b[2]
        seg = np.column_stack([xy, z])
        out.extend(seg)
    path = np.array(out)
    path[-1] = goal_point
    return path
