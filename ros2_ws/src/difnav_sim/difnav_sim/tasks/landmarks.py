"""The goal's landmark: the thing an instruction's last clause names.

The instruction generator (tasks/instructions.py) ends every route at "stop next to the white
fridge", "wait at the doorway of the kitchen" or "stop in the kitchen". goal_landmark picks that
thing from the scene annotations exactly as the generator does: the object whose box is nearest
the goal, when within stop_radius and on the goal's floor, else a doorway within 1 m of it, else
nothing (the clause then names only a room). (research/landmarks/ asks whether the agent can see
it.)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

DOOR_RADIUS_M = 1.0


@dataclass(frozen=True)
class GoalLandmark:
    kind: str  # "object" | "door"
    position: np.ndarray  # [3] the object's box centre, or the doorway's centre at floor height
    obj: object | None = None  # the SceneObject (kind "object")


def goal_landmark(annotations, goal, stop_radius: float = 1.5) -> GoalLandmark | None:
    """The landmark the generator names at this goal, or None (a room, or no annotations)."""
    if annotations is None:
        return None
    goal = np.asarray(goal, dtype=np.float64)
    best, best_d = None, np.inf
    for obj in getattr(annotations, "objects", None) or ():
        position = np.asarray(obj.position, dtype=np.float64)
        if abs(position[2] - goal[2]) > max(1.5, obj.size[2]):
            continue
        footprint = 0.5 * float(np.hypot(obj.size[0], obj.size[1]))
        d = float(np.linalg.norm(position[:2] - goal[:2])) - footprint
        if d < best_d:
            best, best_d = obj, d
    if best is not None and best_d <= stop_radius:
        return GoalLandmark("object", np.asarray(best.position, dtype=np.float64), best)
    for door in getattr(annotations, "doors", None) or ():
        position = np.asarray(door.position, dtype=np.float64)
        if np.linalg.norm(position[:2] - goal[:2]) <= DOOR_RADIUS_M and abs(position[2] - goal[2]) < 1.0:
            return GoalLandmark("door", position)
    return None
