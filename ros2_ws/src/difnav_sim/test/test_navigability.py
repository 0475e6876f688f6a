import numpy as np
import pytest
import trimesh

from difnav_sim.bench_navigation import box, staircase, two_level_mesh
from difnav_sim.navigation.navigability import AgentSpec, NavigableFloor, NoNavigableFloorError
from mesh_helpers import room_mesh


@pytest.fixture(scope="module")
def room():
    return NavigableFloor.from_mesh(room_mesh(6.0, 6.0))


@pytest.fixture(scope="module")
def two_level():
    return NavigableFloor.from_mesh(two_level_mesh(size=12.0, upper_x=4.0, steps=12, stairs_y=(1.0, 2.2)))


def test_room_interior_is_navigable_and_walls_are_not(room):
    assert room.is_navigable((3.0, 3.0, 0.0))
    assert room.num_components == 1
    # The wall occupies x in [0, 0.1]: its base is not floor, and the agent (radius 0.15)
    # cannot stand with its centre less than 0.15 m from the wall face.
    assert not room.is_navigable((0.05, 3.0, 0.0))
    assert not room.is_navigable((0.2, 3.0, 0.0))
    assert room.is_navigable((0.3, 3.0, 0.0))
    assert room.floor_height(3.0, 3.0, 0.0) == pytest.approx(0.0, abs=1e-4)
    assert room.component((3.0, 3.0, 0.0)) == room.largest_component() == 0
    assert room.component((0.05, 3.0, 0.0)) == -1


def test_obstacle_at_body_height_is_eroded_around():
    # A slab floating 0.5-0.6 m above the floor: the floor under it has no headroom and the
    # agent's body cannot come closer than its radius to the slab's edge.
    mesh = trimesh.util.concatenate([room_mesh(6.0, 6.0), box((2.0, 2.0, 0.5), (4.0, 4.0, 0.6))])
    floor = NavigableFloor.from_mesh(mesh)
    assert not floor.is_navigable((3.0, 3.0, 0.0))
    assert not floor.is_navigable((4.1, 3.0, 0.0))
    assert floor.is_navigable((4.25, 3.0, 0.0))
    # The slab's top is a floor of its own, out of reach.
    assert floor.component((3.0, 3.0, 0.6)) not in (-1, floor.component((1.0, 1.0, 0.0)))


def test_thin_wall_between_column_rays_splits_the_room():
    # 2 cm thick, between the cell centres at x = 2.975 and 3.025: only the horizontal
    # probes see it.
    mesh = room_mesh(6.0, 6.0, walls=[((3.0, 0.0), (3.02, 6.0))])
    floor = NavigableFloor.from_mesh(mesh)
    left = floor.component((1.5, 3.0, 0.0))
    right = floor.component((4.5, 3.0, 0.0))
    assert left >= 0 and right >= 0 and left != right
    assert not floor.is_navigable((3.1, 3.0, 0.0))


def test_ledge_of_0_3_m_is_not_climbable_but_0_17_m_steps_are():
    ledge = trimesh.util.concatenate([room_mesh(6.0, 6.0), box((3.0, 0.0, 0.0), (6.0, 6.0, 0.3))])
    floor = NavigableFloor.from_mesh(ledge)
    low, high = floor.component((1.5, 3.0, 0.0)), floor.component((4.5, 3.0, 0.3))
    assert low >= 0 and high >= 0 and low != high
    assert floor.floor_height(4.5, 3.0, 0.3) == pytest.approx(0.3, abs=1e-4)

    steps = trimesh.util.concatenate(
        [room_mesh(6.0, 6.0), box((3.7, 0.0, 0.0), (6.0, 6.0, 0.51))]
        + staircase(3.1, 0.0, 6.0, 0.17, 0.3, 2, direction=1.0))
    floor = NavigableFloor.from_mesh(steps)
    assert floor.component((1.5, 3.0, 0.0)) == floor.component((5.0, 3.0, 0.51)) >= 0
    assert floor.floor_height(3.25, 3.0, 0.2) == pytest.approx(0.17, abs=1e-4)


def test_overlapping_floors_are_separate_layers_joined_by_the_stairs(two_level):
    # Upper floor top at 12 * 0.17 = 2.04 m over x < 4, its slab 0.2 m thick: 1.84 m of
    # headroom for the lower floor beneath.
    upper, lower = (2.0, 6.0, 2.04), (2.0, 6.0, 0.0)
    assert two_level.columns.shape[0] >= 2
    assert two_level.component(upper) == two_level.component(lower) == 0
    # A point under the upper slab is on the lower layer, at floor or camera height.
    assert two_level.snap(lower)[2] == pytest.approx(0.0, abs=1e-4)
    assert two_level.snap((2.0, 6.0, 1.25))[2] == pytest.approx(0.0, abs=1e-4)
    assert two_level.snap((2.0, 6.0, 2.5))[2] == pytest.approx(2.04, abs=1e-4)
    assert two_level.floor_height(2.0, 6.0, 0.0) == pytest.approx(0.0, abs=1e-4)
    assert two_level.floor_height(2.0, 6.0, 2.5) == pytest.approx(2.04, abs=1e-4)
    assert two_level.floor_height(2.0, 6.0) == pytest.approx(2.04, abs=1e-4)
    # On the stairs (x = 6.1 is the 5th step from the bottom at x = 7.6), the floor climbs.
    assert two_level.floor_height(6.15, 1.6, 1.0) == pytest.approx(5 * 0.17, abs=1e-4)


def test_no_headroom_under_a_low_slab():
    low = NavigableFloor.from_mesh(two_level_mesh(size=12.0, upper_x=4.0, steps=8, stairs_y=(1.0, 2.2)))
    # 8 * 0.17 - 0.2 = 1.16 m under the slab: less than the agent height.
    assert not low.is_navigable((2.0, 6.0, 0.0))
    assert low.is_navigable((2.0, 6.0, 1.36))
    assert low.is_navigable((6.0, 6.0, 0.0))


def test_snap_moves_points_in_walls_to_the_nearest_free_floor(room):
    p = room.snap((0.05, 3.0, 0.0))
    assert p is not None and room.is_navigable(p)
    assert 0.15 <= p[0] <= 0.3 and abs(p[1] - 3.0) < 0.05
    assert room.snap((0.05, 3.0, 0.0), max_distance=0.05) is None
    assert room.snap((30.0, 3.0, 0.0)) is None


def test_sample_point_is_deterministic_and_navigable(two_level):
    a = [two_level.sample_point(np.random.default_rng(7), 0) for _ in range(2)]
    np.testing.assert_array_equal(a[0], a[1])
    rng = np.random.default_rng(3)
    for _ in range(50):
        assert two_level.component(two_level.sample_point(rng)) == 0
    with pytest.raises(ValueError, match="component"):
        two_level.sample_point(rng, component=5)
    with pytest.raises(ValueError, match="Generator"):
        two_level.sample_point(3)


def test_line_of_sight_follows_the_floor(room):
    assert room.line_of_sight((1.0, 1.0, 0.0), (5.0, 4.0, 0.0))
    walled = NavigableFloor.from_mesh(room_mesh(6.0, 6.0, walls=[((2.9, 0.0), (3.1, 4.0))]))
    assert not walled.line_of_sight((1.0, 1.0, 0.0), (5.0, 1.0, 0.0))
    assert walled.line_of_sight((1.0, 5.0, 0.0), (5.0, 5.0, 0.0))


def test_wrong_inputs_raise():
    with pytest.raises(ValueError, match="radius"):
        AgentSpec(radius=-1.0)
    with pytest.raises(ValueError, match="Trimesh"):
        NavigableFloor.from_mesh("scene.glb")
    with pytest.raises(ValueError, match="cell_size"):
        NavigableFloor.from_mesh(room_mesh(), cell_size=0.0)
    # Walls only: nothing faces up with room above, except wall tops too narrow to stand on.
    walls = trimesh.util.concatenate([box((0, 0, 0), (0.1, 5, 2.5)), box((2, 0, 0), (2.1, 5, 2.5))])
    with pytest.raises(NoNavigableFloorError):
        NavigableFloor.from_mesh(walls)
    with pytest.raises(ValueError, match="point"):
        NavigableFloor.from_mesh(room_mesh(3.0, 3.0)).snap((1.0, 2.0))


def test_ceiling_tops_of_an_indoor_scene_are_not_navigable():
    mesh = trimesh.util.concatenate([room_mesh(6.0, 6.0), box((0.0, 0.0, 2.5), (6.0, 6.0, 2.6))])
    floor = NavigableFloor.from_mesh(mesh)
    assert not floor.is_navigable((3.0, 3.0, 2.6))
    assert floor.num_components == 1
    assert floor.component((3.0, 3.0, 0.0)) == floor.largest_component()
    assert floor.snap((3.0, 3.0, 3.0))[2] == pytest.approx(0.0, abs=1e-4)
    assert floor.floor_height(3.0, 3.0) == pytest.approx(0.0, abs=1e-4)
    rng = np.random.default_rng(0)
    assert all(floor.sample_point(rng)[2] == pytest.approx(0.0, abs=1e-4) for _ in range(20))
