import math

import numpy as np
import pytest

from difnav_sim.bench_navigation import two_level_mesh
from difnav_sim.navigation.geodesic import geodesic_distance, shortest_path
from difnav_sim.navigation.motion import MotionModel
from difnav_sim.navigation.navigability import NavigableFloor
from difnav_sim.navigation.oracle import GeodesicOracle
from mesh_helpers import room_mesh


@pytest.fixture(scope="module")
def room():
    return NavigableFloor.from_mesh(room_mesh(10.0, 10.0, walls=[((4.9, 0.0), (5.1, 7.0))]))


def follow(oracle, motion, pose, radius, max_steps=200):
    """Execute the oracle's waypoints; returns the visited poses and the answers."""
    poses, answers = [pose], []
    for _ in range(max_steps):
        answer = oracle.waypoint(pose, radius)
        answers.append(answer)
        if answer.stop:
            break
        pose = motion.step(pose, answer.waypoint).pose
        poses.append(pose)
    return poses, answers


@pytest.mark.parametrize("radius", [0.5, 1.0])
def test_waypoints_are_within_radius_reachable_and_reduce_the_distance(room, radius):
    start, goal = (2.5, 2.0, 0.0), (7.5, 2.0, 0.0)
    oracle = GeodesicOracle(room, goal, shortest_path(room, start, goal))
    motion = MotionModel(room)
    poses, answers = follow(oracle, motion, (*start, 0.0), radius)
    assert answers[-1].stop
    assert answers[-1].geodesic_distance < max(0.25, radius / 2)
    for pose, answer in zip(poses, answers[:-1]):
        assert np.linalg.norm(answer.waypoint[:2] - np.asarray(pose[:2])) <= radius + 1e-6
        assert room.line_of_sight(pose[:3], answer.waypoint)
        assert geodesic_distance(room, answer.waypoint, goal) < answer.geodesic_distance - 0.5 * radius
    # Close to the shortest route: the expert's walk is at most 5 % longer.
    walked = sum(np.linalg.norm(np.subtract(b[:2], a[:2])) for a, b in zip(poses[:-1], poses[1:]))
    assert walked <= 1.05 * geodesic_distance(room, start, goal)


def test_stops_near_the_goal(room):
    goal = (7.5, 2.0, 0.0)
    oracle = GeodesicOracle(room, goal, np.array([[2.5, 2.0, 0.0], goal]))
    assert oracle.waypoint((7.6, 2.1, 0.0, 0.0), 0.5).stop
    far = oracle.waypoint((7.5, 3.0, 0.0, 0.0), 0.5)
    assert not far.stop and far.geodesic_distance == pytest.approx(1.0, rel=0.02)


def test_recovers_toward_the_reference_path_from_off_path():
    floor = NavigableFloor.from_mesh(room_mesh(10.0, 10.0))
    start, goal = (1.0, 2.0, 0.0), (9.0, 2.0, 0.0)
    reference = shortest_path(floor, start, goal)
    oracle = GeodesicOracle(floor, goal, reference)
    motion = MotionModel(floor)
    # 2.5 m off the path: the sub-goal is the farthest reference point within 3 m, about
    # (4.66, 2), so the expert first heads back toward the route (y = 2), at about -56 deg,
    # much steeper than the straight line to the goal (-23 deg), and rejoins it before the goal.
    poses, answers = follow(oracle, motion, (3.0, 4.5, 0.0, 0.0), 0.5)
    assert answers[-1].stop
    first = answers[0].waypoint - np.array([3.0, 4.5, 0.0])
    assert math.degrees(math.atan2(first[1], first[0])) < -45.0
    back = [p for p in poses if abs(p[1] - 2.0) < 0.25]
    assert back and back[0][0] < 9.0 - 0.5
    distances = [a.geodesic_distance for a in answers]
    assert all(b < a for a, b in zip(distances[:-1], distances[1:]))


def test_leads_up_the_stairs_from_under_the_upper_floor():
    floor = NavigableFloor.from_mesh(two_level_mesh(size=12.0, upper_x=4.0, steps=12, stairs_y=(1.0, 2.2)))
    start, goal = (2.0, 6.0, 0.0), (2.0, 7.0, 2.04)
    oracle = GeodesicOracle(floor, goal, shortest_path(floor, start, goal))
    poses, answers = follow(oracle, MotionModel(floor), (*start, 0.0), 0.5)
    assert answers[-1].stop
    assert np.linalg.norm(np.subtract(poses[-1][:3], goal)) < 0.3


def test_wrong_inputs_raise(room):
    with pytest.raises(ValueError, match="reference_path"):
        GeodesicOracle(room, (7.5, 2.0, 0.0), np.zeros((0, 3)))
    with pytest.raises(ValueError, match="reference_path\\[1\\]"):
        GeodesicOracle(room, (7.5, 2.0, 0.0), np.array([[2.5, 2.0, 0.0], [40.0, 2.0, 0.0]]))
    oracle = GeodesicOracle(room, (7.5, 2.0, 0.0), np.array([[2.5, 2.0, 0.0]]))
    with pytest.raises(ValueError, match="radius"):
        oracle.waypoint((2.5, 2.0, 0.0, 0.0), 0.0)
    with pytest.raises(ValueError, match="pose"):
        oracle.waypoint((2.5, 2.0, 0.0), 0.5)
    assert math.isfinite(oracle.waypoint((2.5, 2.0, 0.0, 0.0), 0.5).geodesic_distance)
