import math

import numpy as np
import pytest
import trimesh

from difnav_sim.bench_navigation import box, staircase, two_level_mesh
from difnav_sim.navigation.geodesic import shortest_path
from difnav_sim.navigation.motion import MotionModel
from difnav_sim.navigation.navigability import NavigableFloor
from mesh_helpers import room_mesh


@pytest.fixture(scope="module")
def room():
    return NavigableFloor.from_mesh(room_mesh(6.0, 6.0))


def walk(motion, pose, direction, steps, length=0.25):
    """Repeated steps of ``length`` along a fixed direction; returns final pose and contacts."""
    u = np.asarray(direction, dtype=float) / np.linalg.norm(direction)
    contacts = 0
    for _ in range(steps):
        target = np.array([pose[0] + u[0] * length, pose[1] + u[1] * length, pose[2]])
        result = motion.step(pose, target)
        pose, contacts = result.pose, contacts + result.contacts
    return pose, contacts


def test_free_step_turns_and_moves_the_full_length(room):
    motion = MotionModel(room)
    result = motion.step((2.0, 2.0, 0.0, 0.0), (2.0, 2.25, 0.0))
    assert not result.collided and result.contacts == 0
    # the ray casts are float32: one unit in the last place of 2.25 m is 2.4e-7 m
    assert result.pose[:3] == pytest.approx((2.0, 2.25, 0.0), abs=1e-6)
    assert result.pose[3] == pytest.approx(math.pi / 2)
    assert result.distance == pytest.approx(0.25)
    still = motion.step((2.0, 2.0, 0.0, 1.0), (2.0, 2.0, 0.0))
    assert still.pose[3] == 1.0 and still.distance == 0.0


def test_diagonal_push_into_a_wall_slides_along_it(room):
    # The top wall's face is at y = 5.9; the agent's centre stops a radius short of it.
    motion = MotionModel(room)
    start = (2.0, 5.3, 0.0, 0.0)
    pose, contacts = walk(motion, start, (1.0, 1.0), 8)
    assert pose[1] == pytest.approx(5.9 - 0.15, abs=0.03)
    assert pose[1] <= 5.9 - 0.15 + 1e-9
    # It kept moving along the wall instead of stopping at the first contact.
    assert pose[0] - start[0] > 1.0
    assert contacts > 0
    result = motion.step(pose, (pose[0] + 0.2, pose[1] + 0.2, 0.0))
    assert result.collided and result.contacts >= 4  # of its 6 substeps
    assert result.pose[0] > pose[0] + 0.1


def test_never_passes_through_a_thin_wall():
    floor = NavigableFloor.from_mesh(room_mesh(6.0, 6.0, walls=[((3.0, 0.0), (3.02, 6.0))]))
    motion = MotionModel(floor)
    rng = np.random.default_rng(1)
    pose = (2.0, 3.0, 0.0, 0.0)
    for _ in range(200):
        angle = rng.uniform(-1.0, 1.0)  # mostly toward +x, into the wall
        target = (pose[0] + 0.25 * math.cos(angle), pose[1] + 0.25 * math.sin(angle), 0.0)
        pose = motion.step(pose, target).pose
        assert pose[0] < 3.0 - 0.1
    assert pose[0] > 2.7


def test_a_0_3_m_ledge_blocks_and_0_17_m_steps_are_climbed():
    ledge = NavigableFloor.from_mesh(
        trimesh.util.concatenate([room_mesh(6.0, 6.0), box((3.0, 0.0, 0.0), (6.0, 6.0, 0.3))]))
    pose, contacts = walk(MotionModel(ledge), (1.5, 3.0, 0.0, 0.0), (1.0, 0.0), 12)
    assert pose[2] == pytest.approx(0.0, abs=1e-6) and pose[0] < 3.0 - 0.1 and contacts > 0

    steps = NavigableFloor.from_mesh(trimesh.util.concatenate(
        [room_mesh(6.0, 6.0), box((3.7, 0.0, 0.0), (6.0, 6.0, 0.51))]
        + staircase(3.1, 0.0, 6.0, 0.17, 0.3, 2, direction=1.0)))
    pose, contacts = walk(MotionModel(steps), (1.5, 3.0, 0.0, 0.0), (1.0, 0.0), 12)
    assert pose[2] == pytest.approx(0.51, abs=1e-4) and pose[0] > 4.0 and contacts == 0


def test_walking_the_shortest_path_climbs_the_stairs_to_the_upper_floor():
    floor = NavigableFloor.from_mesh(two_level_mesh(size=12.0, upper_x=4.0, steps=12, stairs_y=(1.0, 2.2)))
    motion = MotionModel(floor)
    lower, upper = (2.0, 6.0, 0.0), (2.0, 7.0, 2.04)
    path = shortest_path(floor, lower, upper)
    pose = (*lower, 0.0)
    heights = []
    for waypoint in path[1:]:
        pose = motion.step(pose, waypoint).pose
        heights.append(pose[2])
    assert np.linalg.norm(np.subtract(pose[:3], upper)) < 0.05
    assert max(np.abs(np.diff(heights))) <= floor.agent.max_step_height * 2 + 1e-6
    # Straight under the slab, the agent stays on the lower floor.
    pose = motion.step((2.0, 5.0, 0.0, 0.0), (2.0, 5.25, 0.0)).pose
    assert pose[2] == pytest.approx(0.0, abs=1e-6)


def test_wrong_inputs_raise(room):
    with pytest.raises(ValueError, match="substep"):
        MotionModel(room, substep=0.2)
    motion = MotionModel(room)
    with pytest.raises(ValueError, match="navigable"):
        motion.step((30.0, 3.0, 0.0, 0.0), (30.0, 3.2, 0.0))
    with pytest.raises(ValueError, match="pose"):
        motion.step((3.0, 3.0, 0.0), (3.0, 3.2, 0.0))
