"""The landmark analysis of the scenes: line of sight to the named thing, the point the words
name, and the kinds of stop clause of a dataset (research.landmarks.scenes)."""

import math

import numpy as np
import pytest
import trimesh

from difnav_sim.bench_navigation import box
from difnav_sim.scenes.scene import Door, Room, SceneAnnotations, SceneObject
from difnav_sim.tasks.landmarks import goal_landmark
from research.landmarks.scenes import LandmarkVisibility, aim_points, stated_goal

from mesh_helpers import room_mesh

FRIDGE = SceneObject(id="o0", type="fridge", colour=[200, 205, 210], room="r0",
                     position=[8.0, 5.0, 0.9], size=[0.7, 0.7, 1.8])
DOOR = Door(id="d0", rooms=["r0", "r1"], position=[2.0, 9.9, 0.0], width=0.9)
ANNOTATIONS = SceneAnnotations(scene_id="room", category="open_area", objects=[FRIDGE], doors=[DOOR])


def scene_mesh():
    """The 10 x 10 m room, the fridge's box, and a wall from (4.5, 0) to (5, 4) between the
    lower left corner and the fridge."""
    walls = room_mesh(walls=[((4.5, 0.0), (5.0, 4.0))])
    fridge = box((7.65, 4.65, 0.0), (8.35, 5.35, 1.8))
    return trimesh.util.concatenate([walls, fridge])


def test_a_doorways_aim_point_is_the_middle_of_the_opening():
    at_door = goal_landmark(ANNOTATIONS, [2.0, 9.3, 0.0])
    assert at_door.kind == "door" and np.allclose(aim_points(at_door), [[2.0, 9.9, 1.0]])
    assert aim_points(goal_landmark(ANNOTATIONS, [7.0, 5.0, 0.0])).shape == (6, 3)


def test_the_stated_goal_is_the_named_thing_else_the_centre_of_the_goals_room():
    kitchen = Room(id="r0", type="kitchen", level=0, polygon=[[0, 0], [10, 0], [10, 6], [0, 6]], floor_z=0.0)
    annotations = SceneAnnotations(scene_id="room", category="open_area", rooms=[kitchen], objects=[FRIDGE],
                                   doors=[DOOR])
    assert stated_goal(annotations, [7.0, 5.0, 0.0]).tolist() == [8.0, 5.0, 0.9]  # the fridge's box centre
    assert stated_goal(annotations, [2.0, 9.3, 0.0]).tolist() == [2.0, 9.9, 0.0]  # the doorway
    assert stated_goal(annotations, [2.0, 2.0, 0.0]).tolist() == [5.0, 3.0, 0.0]  # "stop in the kitchen"
    assert stated_goal(annotations, [2.0, 8.0, 0.0]) is None  # in no room, near nothing: no place named
    assert stated_goal(None, [2.0, 2.0, 0.0]) is None


def test_line_of_sight_to_the_fridge_is_blocked_by_the_wall_and_the_range():
    visibility = LandmarkVisibility(scene_mesh(), camera_height=1.25, max_range=10.0)
    landmark = goal_landmark(ANNOTATIONS, [7.0, 5.0, 0.0])
    poses = np.array([
        [2.0, 5.0, 0.0, 0.0],  # open floor, 6 m from the fridge
        [2.0, 5.0, 0.0, math.pi],  # the same place facing away: a panorama sees all round
        [6.5, 1.0, 0.0, 0.0],  # beside the wall, clear view
        [3.0, 1.0, 0.0, 0.0],  # behind the wall
    ])
    assert visibility.visible(landmark, poses).tolist() == [True, True, True, False]
    short = LandmarkVisibility(scene_mesh(), max_range=3.0)
    assert short.visible(landmark, poses[:1]).tolist() == [False]  # 6 m is out of range
    door = goal_landmark(ANNOTATIONS, [2.0, 9.3, 0.0])
    # the doorway's aim point lies in the wall of this closed test room: the wall itself is hit
    # 0.05 m short of it, which still counts as the opening reached
    assert visibility.visible(door, [[2.0, 7.0, 0.0, 0.0], [6.0, 0.5, 0.0, 0.0]]).tolist() == [True, False]


def test_the_kind_of_every_episodes_stop_clause(tmp_path):
    from difnav_sim.tasks.episode import Episode, R2RDataset
    from research.landmarks.scenes import episode_landmark_kinds

    (tmp_path / "room").mkdir()
    (tmp_path / "room" / "room.json").write_text(ANNOTATIONS.to_json())

    def at(episode_id, goal, scene_file="room/room.glb"):
        return Episode(episode_id=episode_id, trajectory_id="t", scene_id="room", start_position=np.zeros(3),
                       start_yaw=0.0, goal_position=np.array(goal), success_radius=3.0, geodesic_distance=5.0,
                       instruction="go", instruction_tokens=[], reference_path=np.zeros((2, 3)),
                       scene_file=scene_file)

    dataset = R2RDataset([at("1", [7.0, 5.0, 0.0]), at("2", [2.0, 9.3, 0.0]), at("3", [2.0, 2.0, 0.0]),
                          at("4", [7.0, 5.0, 0.0], "elsewhere/elsewhere.glb")], scenes_dir=tmp_path)
    assert episode_landmark_kinds(dataset) == {"1": "object", "2": "door", "3": "room", "4": "room"}
    from research.landmarks.scenes import stated_goal_offsets, stated_goal_table

    offsets = stated_goal_offsets(dataset)
    assert [o[:2] for o in offsets] == [("1", "object"), ("2", "door"), ("3", "room"), ("4", "room")]
    assert [o[2] for o in offsets[:2]] == pytest.approx([1.0, 0.6])
    assert all(math.isnan(o[2]) for o in offsets[2:])  # no rooms annotated; no scene file
    table = stated_goal_table(offsets)
    assert "| object | 1 | 1.00 | 100.0 |" in table and "| all | 4 | 0.80 | 50.0 |" in table
