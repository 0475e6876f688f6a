"""The goal's landmark: the generator's choice of the named thing."""

import numpy as np

from difnav_sim.scenes.scene import Door, SceneAnnotations, SceneObject
from difnav_sim.tasks.instructions import RouteDescriber
from difnav_sim.tasks.landmarks import goal_landmark

FRIDGE = SceneObject(id="o0", type="fridge", colour=[200, 205, 210], room="r0",
                     position=[8.0, 5.0, 0.9], size=[0.7, 0.7, 1.8])
DOOR = Door(id="d0", rooms=["r0", "r1"], position=[2.0, 9.9, 0.0], width=0.9)
ANNOTATIONS = SceneAnnotations(scene_id="room", category="open_area", objects=[FRIDGE], doors=[DOOR])


def test_the_landmark_is_the_one_the_instruction_names():
    near_fridge = [7.0, 5.0, 0.0]
    landmark = goal_landmark(ANNOTATIONS, near_fridge)
    assert landmark.kind == "object" and landmark.obj is FRIDGE
    route = np.array([[2.0, 5.0, 0.0], [4.5, 5.0, 0.0], [7.0, 5.0, 0.0]])
    stop = RouteDescriber().describe(route, ANNOTATIONS).events[-1]
    assert stop.target == "object" and stop.landmark.endswith("fridge")
    at_door = goal_landmark(ANNOTATIONS, [2.0, 9.3, 0.0])
    assert at_door.kind == "door" and np.allclose(at_door.position, [2.0, 9.9, 0.0]) and at_door.obj is None
    assert goal_landmark(ANNOTATIONS, [2.0, 2.0, 0.0]) is None  # a room: nothing is named
    assert goal_landmark(None, near_fridge) is None
    upstairs = [7.0, 5.0, 3.0]  # over the fridge, a floor up
    assert goal_landmark(ANNOTATIONS, upstairs) is None
