"""VLN-CE episode metrics: TL, NE, SR, OSR, SPL, nDTW, SDTW and collisions.

Definitions follow VLN-CE (Krantz et al. 2020):
success is a final distance to the goal of at most 3 m, distances to the goal are geodesic when a
distance function over the floor is given (Euclidean otherwise), path length is the sum of
Euclidean steps, nDTW = exp(-DTW / (len(reference) * 3 m)).
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Callable, Iterable, Mapping, Sequence

import numpy as np

SUCCESS_DISTANCE = 3.0

DistanceToGoal = Callable[[np.ndarray], float]


def _points(points, name: str) -> np.ndarray:
    array = np.asarray(points, dtype=np.float64)
    if array.ndim != 2 or array.shape[1] != 3 or array.shape[0] == 0:
        raise ValueError(f"{name} must be a non-empty [N, 3] array of points, got shape {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} contains NaN or infinite coordinates")
    return array


def _goal(goal) -> np.ndarray:
    array = np.asarray(goal, dtype=np.float64)
    if array.shape != (3,) or not np.all(np.isfinite(array)):
        raise ValueError(f"goal must be a finite [x, y, z] point, got {goal!r}")
    return array


def _distances_to_goal(points: np.ndarray, goal: np.ndarray,
                       distance_to_goal: DistanceToGoal | None) -> np.ndarray:
    if distance_to_goal is None:
        return np.linalg.norm(points - goal, axis=1)
    return np.array([float(distance_to_goal(p)) for p in points], dtype=np.float64)


def trajectory_length(trajectory) -> float:
    """TL: sum of the Euclidean lengths of consecutive steps [m]."""
    points = _points(trajectory, "trajectory")
    return float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum())


def navigation_error(trajectory, goal, distance_to_goal: DistanceToGoal | None = None) -> float:
    """NE: distance from the final position to the goal (geodesic with distance_to_goal) [m]."""
    points = _points(trajectory, "trajectory")
    return float(_distances_to_goal(points[-1:], _goal(goal), distance_to_goal)[0])


def success(trajectory, goal, distance_to_goal: DistanceToGoal | None = None,
            success_distance: float = SUCCESS_DISTANCE) -> bool:
    """SR: the agent ended within success_distance of the goal."""
    return navigation_error(trajectory, goal, distance_to_goal) <= success_distance


def oracle_success(trajectory, goal, distance_to_goal: DistanceToGoal | None = None,
                   success_distance: float = SUCCESS_DISTANCE) -> bool:
    """OSR: some position of the trajectory was within success_distance of the goal."""
    points = _points(trajectory, "trajectory")
    return bool(np.min(_distances_to_goal(points, _goal(goal), distance_to_goal)) <= success_distance)


def spl(is_success: bool, shortest_distance: float, path_length: float) -> float:
    """SPL = S * d0 / max(d0, TL); a zero-length episode that succeeds scores 1."""
    if shortest_distance < 0 or path_length < 0:
        raise ValueError(f"distances must be non-negative, got d0={shortest_distance}, TL={path_length}")
    if not is_success:
        return 0.0
    longest = max(shortest_distance, path_length)
    return 1.0 if longest == 0.0 else float(shortest_distance / longest)


def dtw_distance(query, reference) -> float:
    """Exact dynamic time warping cost with Euclidean point distances."""
    a = _points(query, "trajectory")
    b = _points(reference, "reference_path")
    cost = np.linalg.norm(a[:, None, :] - b[None, :, :], axis=2)
    n, m = cost.shape
    previous = np.full(m + 1, np.inf)
    previous[0] = 0.0
    for i in range(n):
        current = np.empty(m + 1)
        current[0] = np.inf
        row = cost[i]
        for j in range(m):
            current[j + 1] = row[j] + min(previous[j + 1], previous[j], current[j])
        previous = current
    return float(previous[m])


def ndtw(trajectory, reference_path, success_distance: float = SUCCESS_DISTANCE) -> float:
    """nDTW = exp(-DTW(trajectory, reference) / (len(reference) * success_distance))."""
    reference = _points(reference_path, "reference_path")
    return float(math.exp(-dtw_distance(trajectory, reference) / (len(reference) * success_distance)))


def sdtw(is_success: bool, ndtw_value: float) -> float:
    """SDTW = S * nDTW."""
    return float(ndtw_value) if is_success else 0.0


@dataclass
class EpisodeMetrics:
    """The measures of one finished episode (mirrors difnav_msgs/EpisodeResult)."""

    episode_id: str
    scene_id: str
    scene_category: str
    end_reason: str
    success: bool
    oracle_success: bool
    trajectory_length: float
    navigation_error: float
    spl: float
    ndtw: float
    sdtw: float
    collisions: int = 0
    steps: int = 0
    rejected_goals: int = 0
    clipped_goals: int = 0
    trajectory: list = field(default_factory=list)

    def to_dict(self) -> dict:
        data = asdict(self)
        data["trajectory"] = [[float(c) for c in p] for p in self.trajectory]
        return data


def compute_metrics(trajectory, goal, reference_path, geodesic_distance: float, *,
                    episode_id: str = "", scene_id: str = "", scene_category: str = "",
                    end_reason: str = "stop", distance_to_goal: DistanceToGoal | None = None,
                    success_distance: float = SUCCESS_DISTANCE, collisions: int = 0, steps: int = 0,
                    rejected_goals: int = 0, clipped_goals: int = 0) -> EpisodeMetrics:
    """All measures of one episode from its trajectory (positions after each decision, start included)."""
    points = _points(trajectory, "trajectory")
    tl = trajectory_length(points)
    ne = navigation_error(points, goal, distance_to_goal)
    is_success = ne <= success_distance
    nd = ndtw(points, reference_path, success_distance)
    return EpisodeMetrics(
        episode_id=str(episode_id), scene_id=str(scene_id), scene_category=str(scene_category),
        end_reason=end_reason, success=bool(is_success),
        oracle_success=oracle_success(points, goal, distance_to_goal, success_distance),
        trajectory_length=tl, navigation_error=ne, spl=spl(is_success, float(geodesic_distance), tl),
        ndtw=nd, sdtw=sdtw(is_success, nd), collisions=int(collisions), steps=int(steps),
        rejected_goals=int(rejected_goals), clipped_goals=int(clipped_goals),
        trajectory=points.tolist())


AGGREGATED = ("success", "oracle_success", "spl", "ndtw", "sdtw", "trajectory_length",
              "navigation_error", "collisions", "steps")


def aggregate(metrics: Iterable[EpisodeMetrics | Mapping], group_by: str | None = "scene_category"
              ) -> dict[str, dict[str, float]]:
    """Mean of each measure over all episodes ("all") and per value of group_by.

    Each entry also holds "episodes", the number of episodes averaged.
    """
    rows = [m.to_dict() if isinstance(m, EpisodeMetrics) else dict(m) for m in metrics]
    groups: dict[str, list[dict]] = {"all": rows}
    if group_by is not None:
        for row in rows:
            if group_by not in row:
                raise ValueError(f"cannot group by {group_by!r}: an episode has no such field")
            groups.setdefault(str(row[group_by]), []).append(row)
    table: dict[str, dict[str, float]] = {}
    for name, members in groups.items():
        summary: dict[str, float] = {"episodes": float(len(members))}
        for key in AGGREGATED:
            values = [float(r[key]) for r in members if key in r]
            summary[key] = float(np.mean(values)) if values else float("nan")
        table[name] = summary
    return table


def format_table(table: Mapping[str, Mapping[str, float]],
                 columns: Sequence[str] = ("episodes", "success", "oracle_success", "spl", "ndtw",
                                           "sdtw", "trajectory_length", "navigation_error",
                                           "collisions")) -> str:
    """A plain-text table of aggregate(); rates shown in percent as papers report them."""
    short = {"episodes": "N", "success": "SR", "oracle_success": "OSR", "spl": "SPL", "ndtw": "nDTW",
             "sdtw": "SDTW", "trajectory_length": "TL", "navigation_error": "NE",
             "collisions": "coll", "steps": "steps"}
    percent = {"success", "oracle_success", "spl", "ndtw", "sdtw"}
    width = max([5] + [len(k) for k in table])
    lines = ["group".ljust(width) + "".join(f"{short.get(c, c):>8}" for c in columns)]
    for name, row in table.items():
        cells = []
        for c in columns:
            value = row.get(c, float("nan"))
            if c == "episodes":
                cells.append(f"{int(value):>8d}")
            elif c in percent:
                cells.append(f"{100.0 * value:>8.1f}")
            else:
                cells.append(f"{value:>8.2f}")
        lines.append(name.ljust(width) + "".join(cells))
    return "\n".join(lines)
