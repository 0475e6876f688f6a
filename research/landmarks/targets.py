"""Landmark inputs of recorded episodes: where the instruction's named goal thing is, and
whether the agent could see it, at every decision (the target of goal_head_kind
"landmark_pointer" and the input of privileged_goal_point "landmark_in_sight", research.extension).

Bags do not hold the scene, so the targets come from the scene files of the dataset the
episodes were recorded in: each record's scene_id is looked up under the given dataset folders
(`<dataset>/scenes/<id>/<id>.glb`, or any mesh named after it below the folder), the landmark is
the generator's own (difnav_sim.tasks.landmarks.goal_landmark) and its visibility is a
line-of-sight test from each decision's pose (research.landmarks.scenes.LandmarkVisibility).

A target row is LANDMARK_DIM floats: (forward, left, distance) / GOAL_SCALE_M of the landmark in
the agent frame (the distance is planar, to the object's box or the doorway's centre) and 1.0
where it is in sight, else 0.0. Episodes whose goal names only a room have rows of zeros.
attach_landmarks sets them as the records' per-decision input "landmark" (EpisodeRecord.inputs).

attach_stated_goals gives each record's decisions the point its instruction's stop clause names
(research.landmarks.scenes.stated_goal) as input "stated_goal": goal_vector rows of that point
in each decision's agent frame, the privileged input of the stated-goal control.
"""

from __future__ import annotations

import logging
import math
import os
from pathlib import Path
from typing import Sequence

import numpy as np

from difnav_policy.data.records import EpisodeRecord
from difnav_policy.history import GOAL_SCALE_M, goal_vector
from difnav_sim.tasks.landmarks import goal_landmark

from .scenes import LandmarkVisibility, stated_goal

log = logging.getLogger(__name__)

MESH_SUFFIXES = (".glb", ".gltf", ".ply", ".obj")
# (forward, left, distance) / GOAL_SCALE_M of the named landmark and 1.0 where it is in sight
LANDMARK_DIM = 4
LANDMARK_KEY, STATED_GOAL_KEY = "landmark", "stated_goal"  # their batch keys


def landmark_vector(landmark, pose, visible: bool) -> list[float]:
    """One target row for a GoalLandmark seen from an (x, y, z, yaw) pose."""
    x, y, z, yaw = (float(v) for v in pose)
    dx, dy = float(landmark.position[0]) - x, float(landmark.position[1]) - y
    c, s = math.cos(yaw), math.sin(yaw)
    if landmark.obj is not None:
        distance = landmark.obj.distance_to([x, y, float(landmark.position[2])])
    else:
        distance = math.hypot(dx, dy)
    return [(c * dx + s * dy) / GOAL_SCALE_M, (-s * dx + c * dy) / GOAL_SCALE_M,
            distance / GOAL_SCALE_M, 1.0 if visible else 0.0]


class SceneFinder:
    """Scenes by id from dataset folders, each loaded once."""

    def __init__(self, dataset_dirs: Sequence[str | os.PathLike]):
        self.roots = [Path(d) for d in dataset_dirs]
        missing = [str(r) for r in self.roots if not r.is_dir()]
        if missing:
            raise ValueError(f"scene folders not found: {missing}")
        self._scenes: dict[str, object] = {}

    def path(self, scene_id: str) -> Path:
        stem = Path(scene_id).stem
        for root in self.roots:
            for folder in (root / "scenes" / stem, root / stem, root):
                for suffix in MESH_SUFFIXES:
                    if (folder / f"{stem}{suffix}").is_file():
                        return folder / f"{stem}{suffix}"
        for root in self.roots:
            for suffix in MESH_SUFFIXES:
                hit = next(iter(sorted(root.rglob(f"{stem}{suffix}"))), None)
                if hit is not None:
                    return hit
        raise ValueError(f"scene {scene_id!r} is in none of {[str(r) for r in self.roots]}: give the "
                         "dataset folders the bags were recorded in")

    def scene(self, scene_id: str):
        from difnav_sim.scenes.scene import load_scene

        if scene_id not in self._scenes:
            self._scenes[scene_id] = load_scene(self.path(scene_id))
        return self._scenes[scene_id]


class LandmarkSight:
    """The named landmark's row at any pose of one episode, from its scene: what a perfect
    detector of the named thing sees (the input of privileged_goal_point "landmark_in_sight").
    visibility: a LandmarkVisibility of the scene's mesh, to share between episodes."""

    def __init__(self, scene, goal, visibility):
        self.landmark = goal_landmark(scene.annotations, goal)
        self.visibility = visibility

    def row(self, pose) -> np.ndarray:
        """[LANDMARK_DIM] at an (x, y, z, yaw) pose; zeros where the clause names only a room."""
        if self.landmark is None:
            return np.zeros(LANDMARK_DIM, dtype=np.float32)
        visible = bool(self.visibility.visible(self.landmark, [pose])[0])
        return np.asarray(landmark_vector(self.landmark, pose, visible), dtype=np.float32)


def landmark_targets(record: EpisodeRecord, scene, visibility: LandmarkVisibility) -> np.ndarray:
    """[decisions, LANDMARK_DIM] targets of one record in its scene (LandmarkVisibility given)."""
    out = np.zeros((len(record.decisions), LANDMARK_DIM), dtype=np.float32)
    landmark = goal_landmark(scene.annotations, record.goal)
    if landmark is None or not record.decisions:
        return out
    poses = np.array([d.pose for d in record.decisions], dtype=np.float64)
    seen = visibility.visible(landmark, poses)
    for i, (pose, visible) in enumerate(zip(poses, seen)):
        out[i] = landmark_vector(landmark, pose, bool(visible))
    return out


def attach_landmarks(records: Sequence[EpisodeRecord], dataset_dirs: Sequence[str | os.PathLike]) -> None:
    """Set record.inputs["landmark"] for every record (in place), from the scenes under dataset_dirs."""
    if not dataset_dirs:
        raise ValueError("landmark targets need the dataset folders the bags were recorded in (--scene-dirs)")
    finder = SceneFinder(dataset_dirs)
    visibility: dict[str, LandmarkVisibility] = {}
    named = seen = decisions = 0
    for record in records:
        scene = finder.scene(record.scene_id)
        if record.scene_id not in visibility:
            visibility[record.scene_id] = LandmarkVisibility(scene.mesh)
        rows = record.inputs[LANDMARK_KEY] = landmark_targets(record, scene, visibility[record.scene_id])
        named += int(rows[:, 2].any() or rows[:, 3].any())
        seen += int(rows[:, 3].sum())
        decisions += len(record.decisions)
    log.info("landmark targets: %d of %d episodes name one; in sight at %d of %d decisions",
             named, len(records), seen, decisions)


def attach_stated_goals(records: Sequence[EpisodeRecord], dataset_dirs: Sequence[str | os.PathLike]) -> None:
    """Set record.inputs["stated_goal"] for every record (in place), from the scenes under
    dataset_dirs. Raises ValueError for an episode whose instruction names no place (nothing to
    give)."""
    if not dataset_dirs:
        raise ValueError("the stated goal needs the dataset folders the bags were recorded in (--scene-dirs)")
    finder = SceneFinder(dataset_dirs)
    for record in records:
        point = stated_goal(finder.scene(record.scene_id).annotations, record.goal)
        if point is None:
            raise ValueError(f"episode {record.episode_id} ({record.scene_id}): its goal is in no annotated "
                             "room and near no landmark, so the instruction names no place to give")
        record.inputs[STATED_GOAL_KEY] = np.array([goal_vector(point, d.pose) for d in record.decisions],
                                                  dtype=np.float32).reshape(-1, 3)
