"""Where the instruction's named landmark is, and whether the agent can see it: the landmark
analysis of the scenes (research, not the product).

difnav_sim.tasks.landmarks.goal_landmark picks the thing an instruction's stop clause names
("stop next to the white fridge", "wait at the doorway of the kitchen", "stop in the kitchen")
exactly as the instruction generator does. Here:

- LandmarkVisibility answers, for agent poses, whether that landmark is in the camera's line of
  sight: rays from the camera to a few points of the object's box (aim_points; to the middle of
  a doorway) reach it before any other surface, within max_range. The training target of the
  landmark goal head and the input of the perfect-detector control (research.extension); the
  simulator's observations are unchanged.
- stated_goal: the point the words name (the stated-goal control's input).
- episode_landmark_kinds, stated_goal_offsets, stated_goal_table and the command line
  (`python -m research.landmarks.scenes DATASET [--split S]`): how far the point the
  instruction names lies from the goal, by kind of stop clause.
"""

from __future__ import annotations

import math

import numpy as np

from difnav_sim.navigation.navigability import embree_scene
from difnav_sim.tasks.landmarks import GoalLandmark, goal_landmark

DOOR_AIM_HEIGHT_M = 1.0  # above the door's floor: the middle of the opening
ON_OBJECT_M = 0.05  # a ray's hit this close to the object's box lands on it


def aim_points(landmark: GoalLandmark) -> np.ndarray:
    """[K, 3] points the visibility rays aim at."""
    if landmark.obj is None:
        return (landmark.position + np.array([0.0, 0.0, DOOR_AIM_HEIGHT_M]))[None]
    obj = landmark.obj
    size = np.asarray(obj.size, dtype=np.float64)
    c, s = math.cos(obj.yaw), math.sin(obj.yaw)
    local = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.4], [0.35, 0.35, 0.3], [-0.35, 0.35, 0.3],
                      [0.35, -0.35, 0.3], [-0.35, -0.35, 0.3]]) * size
    world = np.stack([c * local[:, 0] - s * local[:, 1], s * local[:, 0] + c * local[:, 1], local[:, 2]], axis=1)
    return landmark.position + world


def stated_goal(annotations, goal) -> np.ndarray | None:
    """[3] the point the instruction's stop clause names, as precisely as its words say it: the
    named object's box centre or the doorway's centre (goal_landmark), else the centre of the
    goal's room ("stop in the kitchen"); None when the clause names neither ("stop there"). The
    privileged input of the stated-goal control (the words grounded perfectly in the map)."""
    landmark = goal_landmark(annotations, goal)
    if landmark is not None:
        return np.asarray(landmark.position, dtype=np.float64).copy()
    room = None if annotations is None else annotations.room_at(np.asarray(goal, dtype=np.float64))
    return None if room is None else np.asarray(room.centroid, dtype=np.float64)


class LandmarkVisibility:
    """Line-of-sight tests against one scene mesh (Embree), for many poses at once."""

    def __init__(self, mesh, camera_height: float = 1.25, max_range: float = 10.0):
        self.scene = embree_scene(mesh)
        self.camera_height, self.max_range = float(camera_height), float(max_range)

    def visible(self, landmark: GoalLandmark, poses) -> np.ndarray:
        """[N] bool: the landmark is in sight from each (x, y, z_floor, yaw) pose."""
        poses = np.asarray(poses, dtype=np.float64).reshape(-1, 4)
        eyes = poses[:, :3] + np.array([0.0, 0.0, self.camera_height])
        aims = aim_points(landmark)
        n, k = len(eyes), len(aims)
        origins = np.repeat(eyes, k, axis=0)
        offsets = np.tile(aims, (n, 1)) - origins
        length = np.linalg.norm(offsets, axis=1)
        directions = offsets / np.maximum(length, 1e-9)[:, None]
        hit = self.scene.run(origins.astype(np.float32), directions.astype(np.float32),
                             dists=np.full(len(origins), self.max_range + 1.0, dtype=np.float32), output=1)
        tfar = np.asarray(hit["tfar"], dtype=np.float64)
        if landmark.obj is None:
            seen = tfar >= length - 0.1  # a doorway is an opening: nothing in the way
        else:
            points = origins + directions * np.minimum(tfar, self.max_range + 1.0)[:, None]
            seen = _box_distance(landmark.obj, points) <= ON_OBJECT_M
        seen &= length <= self.max_range
        return seen.reshape(n, k).any(axis=1)


def _box_distance(obj, points: np.ndarray) -> np.ndarray:
    """[N] distances of points [N, 3] to the object's rotated box (SceneObject.distance_to, vectorised)."""
    d = points - np.asarray(obj.position, dtype=np.float64)
    c, s = math.cos(obj.yaw), math.sin(obj.yaw)
    local = np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1], d[:, 2]], axis=1)
    outside = np.maximum(np.abs(local) - 0.5 * np.asarray(obj.size, dtype=np.float64), 0.0)
    return np.linalg.norm(outside, axis=1)


def annotations_reader(dataset):
    """A function episode -> its scene's SceneAnnotations (read beside the mesh, once per scene),
    or None where the scene has none."""
    from difnav_sim.scenes.scene import SceneAnnotations

    cache: dict = {}

    def read(episode):
        path = dataset.scene_path(episode).with_suffix(".json")
        if path not in cache:
            cache[path] = SceneAnnotations.from_json(path.read_text()) if path.is_file() else None
        return cache[path]

    return read


def episode_landmark_kinds(dataset) -> dict[str, str]:
    """Episode id -> what the instruction's stop clause names: "object", "door" or "room", for
    every episode of an R2RDataset."""
    annotations = annotations_reader(dataset)
    kinds = {}
    for episode in dataset.episodes:
        landmark = goal_landmark(annotations(episode), episode.goal_position)
        kinds[episode.episode_id] = "room" if landmark is None else landmark.kind
    return kinds


def stated_goal_offsets(dataset) -> list[tuple[str, str, float, float]]:
    """(episode id, stop-clause kind, planar distance [m] from the point the words name to the
    goal, success radius [m]) for every episode of an R2RDataset; the distance is NaN where the
    clause names no annotated place. How precisely the words alone locate the goal: an agent that
    stops exactly at the named point succeeds where the distance is within the radius."""
    annotations, out = annotations_reader(dataset), []
    for episode in dataset.episodes:
        scene = annotations(episode)
        landmark = goal_landmark(scene, episode.goal_position)
        point = stated_goal(scene, episode.goal_position)
        distance = math.nan if point is None else float(np.linalg.norm(point[:2] - episode.goal_position[:2]))
        out.append((str(episode.episode_id), "room" if landmark is None else landmark.kind, distance,
                    float(episode.success_radius)))
    return out


def stated_goal_table(offsets) -> str:
    """A markdown table of stated_goal_offsets by stop-clause kind."""
    rows = ["| stop clause | episodes | median distance, named point to goal [m] | within the success radius [%] |",
            "|---|---:|---:|---:|"]
    for kind in ("object", "door", "room", "all"):
        group = [(d, r) for _, k, d, r in offsets if kind in (k, "all")]
        if not group:
            continue
        distances = np.array([d for d, _ in group])
        within = np.mean([d <= r for d, r in group])  # NaN (no place named) counts as a miss
        median = np.nanmedian(distances) if np.isfinite(distances).any() else math.nan
        rows.append(f"| {kind} | {len(group)} | {median:.2f} | {100.0 * within:.1f} |")
    return "\n".join(rows)


def main(argv=None) -> int:
    """`python -m research.landmarks.scenes DATASET [--split S]`: how far the point the
    instruction names lies from the goal, by kind of stop clause."""
    import argparse

    from difnav_sim.tasks.episode import load_r2r, split_path

    parser = argparse.ArgumentParser(prog="python -m research.landmarks.scenes", description=main.__doc__)
    parser.add_argument("dataset")
    parser.add_argument("--split", default="val_seen")
    args = parser.parse_args(argv)
    try:
        dataset = load_r2r(split_path(args.dataset, args.split))
    except (OSError, ValueError) as error:
        parser.exit(2, f"landmarks: error: {error}\n")
    print(stated_goal_table(stated_goal_offsets(dataset)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
