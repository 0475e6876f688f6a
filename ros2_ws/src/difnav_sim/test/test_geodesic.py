import math

import numpy as np
import pytest
import trimesh

from difnav_sim.bench_navigation import box, two_level_mesh
from difnav_sim.navigation.geodesic import (
    GeodesicField, UnreachableError, geodesic_distance, shortest_path)
from difnav_sim.navigation.navigability import NavigableFloor
from mesh_helpers import room_mesh

RADIUS = 0.15


@pytest.fixture(scope="module")
def room():
    return NavigableFloor.from_mesh(room_mesh(10.0, 10.0))


@pytest.fixture(scope="module")
def walled():
    # A wall x in [4.9, 5.1] from y = 0 to y = 7: the way from left to right goes round its end.
    return NavigableFloor.from_mesh(room_mesh(10.0, 10.0, walls=[((4.9, 0.0), (5.1, 7.0))]))


def around_wall_end(a, b, corner_left=(4.9, 7.0), corner_right=(5.1, 7.0), r=RADIUS):
    """Length of the shortest path from a to b (both below the wall's end) around the wall's
    end inflated by the agent radius: tangent, arc, top segment, arc, tangent."""
    total = corner_right[0] - corner_left[0]
    for p, c, sign in ((a, corner_left, 1.0), (b, corner_right, -1.0)):
        v = np.subtract(c, p[:2])
        d = float(np.linalg.norm(v))
        # Heading of the tangent from p that keeps the corner on the path's outer side.
        heading = math.atan2(v[1], sign * v[0]) + math.asin(r / d)
        total += math.sqrt(d * d - r * r) + r * heading
    return total


def test_straight_line_distance_matches_euclidean_within_2_percent(room):
    a = np.array([1.0, 1.3, 0.0])
    rng = np.random.default_rng(0)
    for _ in range(12):
        angle = rng.uniform(0, math.pi / 2)
        length = rng.uniform(3.0, 7.5)
        b = a + length * np.array([math.cos(angle), math.sin(angle), 0.0])
        if not room.is_navigable(b):
            continue
        d = geodesic_distance(room, a, b)
        assert d == pytest.approx(np.linalg.norm(b - a), rel=0.02)


def test_distance_around_a_wall_corner_matches_the_analytic_path(walled):
    a, b = np.array([2.5, 2.0, 0.0]), np.array([7.5, 2.0, 0.0])
    expected = around_wall_end(a, b)
    assert geodesic_distance(walled, a, b) == pytest.approx(expected, rel=0.03)
    path = shortest_path(walled, a, b)
    length = float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())
    assert length == pytest.approx(expected, rel=0.03)
    # It goes round the end of the wall, never through it.
    assert path[:, 1].max() > 7.0 + RADIUS - 0.05
    assert all(walled.is_navigable(p) for p in path)


def test_shortest_path_is_smooth_resampled_and_ends_at_start_and_goal(room, walled):
    a, b = np.array([1.0, 1.3, 0.0]), np.array([8.7, 4.1, 0.0])
    path = shortest_path(room, a, b, spacing=0.25)
    np.testing.assert_allclose(path[0], a, atol=1e-6)
    np.testing.assert_allclose(path[-1], b, atol=1e-6)
    steps = np.linalg.norm(np.diff(path[:, :2], axis=0), axis=1)
    assert steps.max() <= 0.25 + 1e-9 and steps.min() > 0.2
    # In an open room the path is the straight segment, not a staircase of grid steps.
    direction = (b - a)[:2] / np.linalg.norm((b - a)[:2])
    rel = path[:, :2] - a[:2]
    offsets = np.abs(direction[0] * rel[:, 1] - direction[1] * rel[:, 0])
    assert offsets.max() < 1e-6
    corner = shortest_path(walled, (2.5, 2.0, 0.0), (7.5, 2.0, 0.0), spacing=0.5)
    steps = np.linalg.norm(np.diff(corner[:, :2], axis=0), axis=1)
    assert steps.max() <= 0.5 + 1e-9
    for p, q in zip(corner[:-1], corner[1:]):
        assert walled.line_of_sight(p, q)


def test_field_distances_are_vectorised_consistent_and_bounded(walled):
    goal = (7.5, 2.0, 0.0)
    field = GeodesicField(walled, goal)
    pts = np.array([[2.5, 2.0, 0.0], [7.5, 5.0, 0.0], [2.0, 9.0, 0.0]])
    many = field.distance(pts)
    assert many.shape == (3,)
    for p, d in zip(pts, many):
        assert field.distance(p) == pytest.approx(d)
        assert geodesic_distance(walled, p, goal) == pytest.approx(d)
    assert field.distance(goal) == pytest.approx(0.0, abs=1e-9)
    near = GeodesicField(walled, goal, max_distance=4.0)
    assert near.distance(pts[1]) == pytest.approx(many[1])
    assert math.isinf(near.distance(pts[0]))


def test_upper_floor_is_reachable_by_the_stairs_and_farther_than_straight():
    floor = NavigableFloor.from_mesh(two_level_mesh(size=12.0, upper_x=4.0, steps=12, stairs_y=(1.0, 2.2)))
    lower, upper = np.array([2.0, 6.0, 0.0]), np.array([2.0, 7.0, 2.04])
    d = geodesic_distance(floor, lower, upper)
    assert math.isfinite(d)
    # Out from under the slab, along the lower floor to the stairs' foot at x = 7.6, up the
    # 3.6 m flight and back along the upper floor.
    assert d > 2 * (7.6 - 4.0) + np.linalg.norm(upper - lower)
    path = shortest_path(floor, lower, upper)
    assert path[:, 2].max() == pytest.approx(2.04, abs=1e-3)
    assert np.all(np.abs(np.diff(path[:, 2])) <= floor.agent.max_step_height * 2 + 1e-6)


def test_unreachable_points():
    ledge = trimesh.util.concatenate([room_mesh(6.0, 6.0), box((3.0, 0.0, 0.0), (6.0, 6.0, 0.3))])
    floor = NavigableFloor.from_mesh(ledge)
    a, b = (1.5, 3.0, 0.0), (4.5, 3.0, 0.3)
    assert math.isinf(geodesic_distance(floor, a, b))
    with pytest.raises(UnreachableError):
        shortest_path(floor, a, b)
    with pytest.raises(ValueError, match="spacing"):
        shortest_path(floor, a, a, spacing=0.0)
    with pytest.raises(UnreachableError, match="goal"):
        GeodesicField(floor, (40.0, 3.0, 0.0))
