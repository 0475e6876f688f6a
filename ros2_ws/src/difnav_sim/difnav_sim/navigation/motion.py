"""The agent's motion: turn toward a target, then walk straight with sliding collisions.

The walk goes in substeps (0.05 m by default, at most one cell). A substep that would leave
the navigable floor (a wall, an obstacle, a ledge or a step too high) is projected onto the
wall tangent, given by the gradient of the floor's clearance field on the agent's own layer,
and tried again; failing that, along the grid axis that still makes progress. Each blocked or
deflected substep is a contact. The agent only moves between linked cells, so it never passes
through walls and changes layers only over steps it can climb; z is the floor under it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .navigability import _DIRECTION_GRID, NavigableFloor, _as_point


@dataclass(frozen=True)
class StepResult:
    pose: tuple  # (x, y, z floor, yaw)
    collided: bool
    contacts: int
    distance: float  # metres actually walked (3-D, along the slide)


def clearance_gradient(floor: NavigableFloor) -> np.ndarray:
    """[N, 2] unit gradient of the clearance field over each cell's own layer (pointing away
    from the nearest wall); zero where flat."""
    if "clearance_gradient" in floor.cache:
        return floor.cache["clearance_gradient"]
    c = floor.clearance
    nb = floor.neighbours
    # A missing link stands for an obstacle: clearance one cell lower than here.
    def value(d):
        return np.where(nb[:, d] >= 0, c[np.maximum(nb[:, d], 0)], c - floor.cell_size)
    gx = value(0) - value(4)
    gy = value(2) - value(6)
    # Diagonals sharpen the direction at corners.
    s = 0.5 * math.sqrt(0.5)
    gx += s * (value(1) - value(5) + value(7) - value(3))
    gy += s * (value(1) - value(5) + value(3) - value(7))
    g = np.column_stack([gx, gy])
    norm = np.linalg.norm(g, axis=1, keepdims=True)
    g = np.where(norm > 1e-12, g / np.maximum(norm, 1e-12), 0.0)
    floor.cache["clearance_gradient"] = g
    return g


class MotionModel:
    """Executes straight-line goals on a NavigableFloor with sliding collisions."""

    def __init__(self, floor: NavigableFloor, substep: float = 0.05):
        if not isinstance(floor, NavigableFloor):
            raise ValueError(f"floor must be a NavigableFloor, got {type(floor).__name__}")
        if not (math.isfinite(substep) and 0 < substep <= floor.cell_size + 1e-12):
            raise ValueError(f"substep must be in (0, cell_size={floor.cell_size}], got {substep!r}")
        self.floor = floor
        self.substep = float(substep)
        self._gradient = clearance_gradient(floor)
        self._origin = (float(floor.origin[0]), float(floor.origin[1]))
        self._cell = floor.cell_size

    def _locate(self, x, y, z):
        node = self.floor.node_near(x, y, z)
        if node >= 0:
            return node, x, y
        node = self.floor.snap_node((x, y, z), max_distance=0.5)
        if node < 0:
            raise ValueError(f"pose ({x}, {y}, {z}) is not on (or within 0.5 m of) the navigable floor")
        p = self.floor.point_on_node((x, y, z), node)
        return node, float(p[0]), float(p[1])

    def _move(self, node, x, y, mx, my):
        """Cell reached by moving (mx, my) from (x, y) on cell ``node``, or -1 if blocked."""
        floor = self.floor
        i = math.floor((x + mx - self._origin[0]) / self._cell)
        j = math.floor((y + my - self._origin[1]) / self._cell)
        ci, cj = floor.node_ij[node]
        di, dj = i - int(ci), j - int(cj)
        if di == 0 and dj == 0:
            return node
        if abs(di) > 1 or abs(dj) > 1:
            return -1
        return int(floor.nav_neighbours[node, _DIRECTION_GRID[di + 1, dj + 1]])

    def step(self, pose, target) -> StepResult:
        """Turn toward ``target`` (x, y, z) and walk to it, at most |target - position|
        (callers clip the step length), sliding along walls."""
        pose = np.asarray(pose, dtype=np.float64)
        if pose.shape != (4,) or not np.all(np.isfinite(pose)):
            raise ValueError(f"pose must be a finite (x, y, z, yaw), got {pose!r}")
        target = _as_point(target, "target")
        x, y, z, yaw = (float(v) for v in pose)
        node, x, y = self._locate(x, y, z)
        node_z = self.floor.node_z
        dx, dy = float(target[0]) - x, float(target[1]) - y
        length = math.hypot(dx, dy)
        if length > 1e-9:
            yaw = math.atan2(dy, dx)
        else:
            return StepResult((x, y, float(node_z[node]), yaw), False, 0, 0.0)
        ux, uy = dx / length, dy / length
        remaining = length
        contacts = 0
        travelled = 0.0
        while remaining > 1e-9:
            s = min(self.substep, remaining)
            remaining -= s
            mx, my = ux * s, uy * s
            nxt = self._move(node, x, y, mx, my)
            if nxt < 0:
                contacts += 1
                nxt, mx, my = self._slide(node, x, y, mx, my)
                if nxt < 0:
                    break  # stuck in a corner: the rest of the walk is blocked the same way
            travelled += math.sqrt(mx * mx + my * my + (node_z[nxt] - node_z[node]) ** 2)
            x, y, node = x + mx, y + my, nxt
        return StepResult((x, y, float(node_z[node]), yaw), contacts > 0, contacts, travelled)

    def _slide(self, node, x, y, mx, my):
        """(cell, mx, my) of the deflected substep, cell -1 when none makes progress."""
        gx, gy = float(self._gradient[node, 0]), float(self._gradient[node, 1])
        tries = []
        dot = mx * gx + my * gy
        if dot < 0:
            tries.append((mx - dot * gx, my - dot * gy))
        # Axis-aligned fall-backs, the one keeping more of the motion first.
        if abs(mx) >= abs(my):
            tries += [(mx, 0.0), (0.0, my)]
        else:
            tries += [(0.0, my), (mx, 0.0)]
        for tx, ty in tries:
            if tx * tx + ty * ty < 1e-12:
                continue
            nxt = self._move(node, x, y, tx, ty)
            if nxt >= 0:
                return nxt, tx, ty
        return -1, 0.0, 0.0
