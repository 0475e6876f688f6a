"""A one-scene dataset on a user's mesh (no annotations): routes, episodes, cache and errors."""
import json

import numpy as np
import pytest
import trimesh

from difnav_sim.navigation.navigability import NavigableFloor, NoNavigableFloorError
from difnav_sim.scenes.scene import Y_UP_TO_Z_UP, SceneLoadError, load_scene
from difnav_sim.tasks import dataset as ds
from difnav_sim.tasks.episode import load_r2r


def _box(lo, hi):
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    return trimesh.creation.box(extents=hi - lo, transform=trimesh.transformations.translation_matrix((lo + hi) / 2))


def l_shaped_rooms(height=2.5, t=0.1, walls_only=False) -> trimesh.Trimesh:
    """Room A [0,8]x[0,4] and room B [4,8]x[4,10] (z-up), joined by a 1.2 m doorway, stored y-up."""
    parts = [_box((-t, 0, 0), (0, 4, height)), _box((0, -t, 0), (8, 0, height)),
             _box((8, 0, 0), (8 + t, 10, height)), _box((0, 4, 0), (4, 4 + t, height)),
             _box((4 - t, 4, 0), (4, 10, height)), _box((4, 10, 0), (8, 10 + t, height)),
             _box((4, 4, 0), (5.4, 4 + t, height)), _box((6.6, 4, 0), (8, 4 + t, height))]
    if not walls_only:  # floor and ceiling (a roof is walkable too)
        parts += [_box((0, 0, -t), (8, 4, 0)), _box((4, 4, -t), (8, 10, 0)),
                  _box((0, 0, height), (8, 4, height + t)), _box((4, 4, height), (8, 10, height + t))]
    mesh = trimesh.util.concatenate(parts)
    mesh.apply_transform(np.linalg.inv(Y_UP_TO_Z_UP))
    return mesh


@pytest.fixture(scope="module")
def mesh_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("mesh") / "two_rooms.obj"
    l_shaped_rooms().export(str(path))
    return path


@pytest.fixture(scope="module")
def scene_dataset(mesh_file, tmp_path_factory):
    out = tmp_path_factory.mktemp("scene_dataset")
    return ds.make_scene_dataset(mesh_file, out, episodes=5, seed=1, up="y", instructions_per_route=2)


def test_episodes_on_the_mesh_are_navigable_with_finite_reference_paths(scene_dataset):
    out = scene_dataset
    manifest = json.loads((out / "dataset.json").read_text())
    assert manifest["splits"]["scene"]["trajectories"] == 5 and manifest["splits"]["scene"]["episodes"] == 10
    assert (out / "scenes" / "two_rooms" / "two_rooms.glb").is_file()
    episodes = load_r2r(ds.split_path(out, "scene")).episodes
    assert len(episodes) == 10 and len({e.trajectory_id for e in episodes}) == 5
    # the stored copy reloads z-up without guessing: it has the same floor as the y-up original
    scene = load_scene(out / "scenes" / "two_rooms" / "two_rooms.glb")
    assert scene.mesh.bounds[1, 2] == pytest.approx(2.6, abs=1e-6)
    floor = NavigableFloor.from_mesh(scene.mesh)
    for e in episodes:
        assert 3.0 <= e.geodesic_distance <= 14.0
        assert floor.is_navigable(e.start_position) and floor.is_navigable(e.goal_position)
        path = np.asarray(e.reference_path)
        assert path.shape[0] >= 2 and np.all(np.isfinite(path))
        assert abs(path[:, 2]).max() < 0.05  # the floor is at z = 0 after the y-up rotation
        assert "meter" in e.instruction and e.instruction.endswith(".")
    assert any(e.start_position[1] > 4.0 for e in episodes) and any(e.start_position[1] < 4.0 for e in episodes)


def test_geometric_instructions_say_turns_and_distances():
    route = np.array([[x, 0.0, 0.0] for x in np.arange(0, 3.01, 0.25)]
                     + [[3.0, y, 0.0] for y in np.arange(0.25, 4.01, 0.25)])
    (text,) = ds.geometric_instructions(route, 0.0, np.random.default_rng(0))
    assert "3 meters" in text and "4 meters" in text
    assert "left" in text and "right" not in text


def test_scene_cache_is_reused_and_keyed_by_content(mesh_file, tmp_path):
    first = ds.ensure_scene_dataset(mesh_file, episodes=2, up="y", cache_dir=tmp_path)
    stamp = (first / "dataset.json").stat().st_mtime_ns
    again = ds.ensure_scene_dataset(mesh_file, episodes=2, up="y", cache_dir=tmp_path)
    assert again == first and (again / "dataset.json").stat().st_mtime_ns == stamp
    assert first.name.startswith("two_rooms-")
    other = ds.ensure_scene_dataset(mesh_file, episodes=3, up="y", cache_dir=tmp_path)
    assert other != first


def test_missing_and_corrupt_mesh_name_the_file(tmp_path):
    with pytest.raises(SceneLoadError, match="nothing.obj"):
        ds.make_scene_dataset(tmp_path / "nothing.obj", tmp_path / "out")
    corrupt = tmp_path / "corrupt.glb"
    corrupt.write_bytes(b"glTF\x02\x00\x00\x00 this is not a mesh")
    with pytest.raises(SceneLoadError, match="corrupt.glb"):
        ds.make_scene_dataset(corrupt, tmp_path / "out")
    assert not (tmp_path / "out" / "dataset.json").exists()


def test_mesh_without_floor_names_the_file(tmp_path):
    path = tmp_path / "walls_only.obj"
    l_shaped_rooms(walls_only=True).export(str(path))
    with pytest.raises(NoNavigableFloorError, match="walls_only.obj"):
        ds.make_scene_dataset(path, tmp_path / "out", up="y")


def test_no_route_in_the_range_says_the_range(mesh_file, tmp_path):
    with pytest.raises(ds.RouteSamplingError, match=r"\[30.0, 40.0\]"):
        ds.make_scene_dataset(mesh_file, tmp_path / "out", episodes=1, up="y",
                              min_distance=30.0, max_distance=40.0)
