"""The DAgger demonstrator: the waypoint a geodesic expert would take from any pose.

Like DifNav's own (unused) helper, the expert follows the episode's reference path: its
sub-goal is the farthest reference point within ``subgoal_distance`` (3 m) geodesic of the
agent that is not behind the agent's progress along the path (the index of the reference point
nearest to the agent). Among candidate waypoints within ``radius`` that the agent reaches by a
straight walk (24 headings x 3 distances, the point where the shortest path to the sub-goal
first turns or reaches ``radius``, the sub-goal and the goal), it picks the one geodesically
nearest to the sub-goal, ties going to the one nearest to the goal. Off the path (after a
policy mistake) no reference point may be within reach: the sub-goal is then the goal itself,
which brings the agent back toward the route. The expert stops when the geodesic distance to
the goal is below ``max(0.25, radius / 2)`` m, so that it ends close to the goal (well inside
the success radius) instead of stopping at the success radius's edge.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .geodesic import GeodesicField, UnreachableError, field_for, string_pull
from .navigability import NavigableFloor, _as_point


@dataclass(frozen=True)
class OracleAnswer:
    waypoint: np.ndarray  # [x, y, z] on the floor
    geodesic_distance: float  # from the pose to the goal
    stop: bool


class GeodesicOracle:
    """Expert waypoints for one episode (goal and reference path) on a NavigableFloor."""

    def __init__(self, floor: NavigableFloor, goal, reference_path, success_radius: float = 3.0,
                 subgoal_distance: float = 3.0, headings: int = 24):
        if not isinstance(floor, NavigableFloor):
            raise ValueError(f"floor must be a NavigableFloor, got {type(floor).__name__}")
        if not (success_radius > 0 and subgoal_distance > 0):
            raise ValueError("success_radius and subgoal_distance must be positive")
        if int(headings) < 4:
            raise ValueError(f"headings must be at least 4, got {headings!r}")
        self.floor = floor
        self.success_radius = float(success_radius)
        self.subgoal_distance = float(subgoal_distance)
        self.goal_field = field_for(floor, _as_point(goal, "goal"))
        self.goal = self.goal_field.goal
        path = np.asarray(reference_path, dtype=np.float64)
        if path.ndim != 2 or path.shape[1] != 3 or len(path) == 0 or not np.all(np.isfinite(path)):
            raise ValueError(f"reference_path must be a finite [M, 3] array, got shape {path.shape}")
        snapped = []
        for k, p in enumerate(path):
            q = floor.snap(p)
            if q is None:
                raise ValueError(f"reference_path[{k}] = {p.tolist()} is not near the navigable floor")
            snapped.append(q)
        self.reference_path = np.array(snapped)
        angles = 2 * np.pi * np.arange(int(headings)) / int(headings)
        self._directions = np.column_stack([np.cos(angles), np.sin(angles)])
        self._subgoal_fields = {}

    def _subgoal_field(self, index: int, radius: float) -> GeodesicField:
        key = (index, round(radius, 3))
        field = self._subgoal_fields.get(key)
        if field is None:
            field = GeodesicField(self.floor, self.reference_path[index],
                                  max_distance=self.subgoal_distance + 2 * radius + 1.0)
            self._subgoal_fields[key] = field
        return field

    def stop_distance(self, radius: float) -> float:
        return max(0.25, 0.5 * float(radius))

    def waypoint(self, pose, radius: float) -> OracleAnswer:
        """Expert answer at ``pose`` (x, y, z, yaw) for waypoints up to ``radius`` metres away."""
        pose = np.asarray(pose, dtype=np.float64)
        if pose.shape != (4,) or not np.all(np.isfinite(pose)):
            raise ValueError(f"pose must be a finite (x, y, z, yaw), got {pose!r}")
        if not (math.isfinite(radius) and radius > 0):
            raise ValueError(f"radius must be a positive number, got {radius!r}")
        floor = self.floor
        node = floor.node_near(pose[0], pose[1], pose[2])
        if node < 0:
            node = floor.snap_node(pose[:3], max_distance=0.5)
        if node < 0:
            raise ValueError(f"pose {pose[:3].tolist()} is not on the navigable floor")
        here = floor.point_on_node(pose[:3], node)
        d_goal = float(self.goal_field.distance(here))
        if not math.isfinite(d_goal):
            raise UnreachableError(f"the goal {self.goal.tolist()} is not reachable from {here.tolist()}")
        if d_goal < self.stop_distance(radius):
            return OracleAnswer(here, d_goal, True)

        sub_field = self._choose_subgoal(here, radius)
        candidates = self._candidates(here, node, radius, sub_field)
        d_sub = sub_field.distance(candidates)
        d_to_goal = self.goal_field.distance(candidates)
        best = float(np.min(d_sub))
        if not math.isfinite(best):
            # The sub-goal is out of the local field's reach from every candidate.
            d_sub, best = d_to_goal, float(np.min(d_to_goal))
        tied = np.flatnonzero(d_sub <= best + 1e-6)
        choice = int(tied[np.argmin(d_to_goal[tied])])
        return OracleAnswer(candidates[choice], d_goal, False)

    def _choose_subgoal(self, here, radius) -> GeodesicField:
        # Geodesic is never shorter than straight: only nearby reference points can qualify.
        near = np.flatnonzero(np.linalg.norm(self.reference_path - here, axis=1) <= self.subgoal_distance)
        if len(near) == 0:
            return self.goal_field
        reach = GeodesicField(self.floor, here, max_distance=self.subgoal_distance + 0.5)
        d_ref = reach.distance(self.reference_path[near])
        within = near[d_ref <= self.subgoal_distance]
        if len(within) == 0:
            return self.goal_field
        progress = int(near[np.argmin(d_ref)])
        ahead = within[within >= progress]
        return self._subgoal_field(int(ahead.max()), radius)

    def _candidates(self, here, node, radius, sub_field) -> np.ndarray:
        """Floor points within ``radius`` reachable from ``here`` in a straight walk."""
        floor = self.floor
        rings = np.concatenate([self._directions * (radius * f) for f in (1.0, 2.0 / 3.0, 1.0 / 3.0)])
        xy = [here[:2] + rings]
        for target in (sub_field.goal, self.goal):
            if np.linalg.norm(target[:2] - here[:2]) <= radius:
                xy.append(target[None, :2])
        try:
            start, cells = sub_field.cell_path(here)
            points = np.vstack([start, floor.node_xyz[cells]])
            nodes = np.concatenate([[node], cells])
            corners = string_pull(floor, points, nodes)
            turn = points[corners[1]] if len(corners) > 1 else points[-1]
            offset = turn[:2] - here[:2]
            length = float(np.linalg.norm(offset))
            if length > 1e-9:
                xy.append((here[:2] + offset * min(1.0, radius / length))[None])
        except UnreachableError:
            pass
        xy = np.vstack(xy)
        reached = floor.trace(np.full(len(xy), node), np.repeat(here[None, :2], len(xy), 0), xy)
        ok = reached >= 0
        if not ok.any():
            return here[None].copy()
        return np.column_stack([xy[ok], floor.node_z[reached[ok]]])
