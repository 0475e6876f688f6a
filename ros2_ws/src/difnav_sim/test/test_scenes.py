import json
import math

import numpy as np
import pytest
import trimesh
from embreex import rtcore_scene
from embreex.mesh_construction import TriangleMesh
from PIL import Image

from difnav_sim.scenes.procedural import CATEGORIES, generate_scene
from difnav_sim.scenes.scene import (
    Y_UP_TO_Z_UP,
    Door,
    Room,
    Scene,
    SceneAnnotations,
    SceneLoadError,
    SceneObject,
    Staircase,
    load_scene,
    save_scene,
)

SEEDS = (0, 1, 2, 3)


@pytest.fixture(scope="module")
def scenes():
    return {(c, s): generate_scene(c, s) for c in CATEGORIES for s in SEEDS}


class Caster:
    def __init__(self, mesh):
        self.scene = rtcore_scene.EmbreeScene()
        TriangleMesh(self.scene, np.asarray(mesh.triangles, dtype=np.float32))

    def __call__(self, origins, directions):
        origins = np.atleast_2d(np.asarray(origins, dtype=np.float32))
        directions = np.broadcast_to(np.asarray(directions, dtype=np.float32), origins.shape).copy()
        directions /= np.linalg.norm(directions, axis=1, keepdims=True)
        hit = self.scene.run(origins, directions, output=1)
        return np.where(hit["primID"] >= 0, hit["tfar"], np.inf)


def door_is_vertical(annotations, door):
    polygon = np.asarray(annotations.room(door.rooms[0]).polygon)
    return bool(np.isclose(polygon[:, 0], door.position[0], atol=0.02).any())


def test_generator_is_deterministic_per_seed():
    for category in CATEGORIES:
        a, b = generate_scene(category, 7), generate_scene(category, 7)
        np.testing.assert_array_equal(a.mesh.vertices, b.mesh.vertices)
        np.testing.assert_array_equal(a.mesh.faces, b.mesh.faces)
        np.testing.assert_array_equal(a.face_colours, b.face_colours)
        assert a.annotations.to_json() == b.annotations.to_json()
        c = generate_scene(category, 8)
        assert c.annotations.to_json() != a.annotations.to_json()
        assert a.scene_id == f"{category}_0007"


def test_bad_generator_arguments():
    with pytest.raises(ValueError, match="category"):
        generate_scene("castle", 0)
    with pytest.raises(ValueError, match="seed"):
        generate_scene("open_area", -1)
    with pytest.raises(ValueError, match="seed"):
        generate_scene("open_area", 1.5)


def test_common_scene_properties(scenes):
    for (category, seed), scene in scenes.items():
        a = scene.annotations
        assert a.category == category
        extent = scene.mesh.bounds[1, :2] - scene.mesh.bounds[0, :2]
        assert np.all(extent >= 8.0) and np.all(extent <= 20.0), (category, seed, extent)
        assert 2 <= len(a.rooms) <= 9
        assert len(a.objects) >= 2
        assert len({r.type for r in a.rooms}) >= 2
        colours = scene.face_colours
        assert colours.shape == (len(scene.mesh.faces), 4)
        assert len(np.unique(colours[:, :3], axis=0)) >= 10  # RGB carries information
        # every object stands inside its room, on its floor
        for obj in a.objects:
            room = a.room(obj.room)
            base = [obj.position[0], obj.position[1], obj.position[2] - obj.size[2] / 2]
            assert base[2] == pytest.approx(room.floor_z, abs=0.02)
            assert a.room_at(base) is room or a.room_at(base).level == room.level
            assert obj.type and len(obj.colour) == 3
        # all rooms reachable through doors (and stairs are doors into the stairwell)
        graph = {r.id: set() for r in a.rooms}
        for door in a.doors:
            x, y = door.rooms
            graph[x].add(y)
            graph[y].add(x)
        seen, todo = set(), [a.rooms[0].id]
        while todo:
            room = todo.pop()
            if room not in seen:
                seen.add(room)
                todo.extend(graph[room] - seen)
        assert seen == set(graph), (category, seed)


def test_doors_are_real_openings_kept_clear(scenes):
    for (category, seed), scene in scenes.items():
        a = scene.annotations
        cast = Caster(scene.mesh)
        for door in a.doors:
            # nothing within half a metre of the door centre
            assert a.objects_near(door.position, 0.5) == [], (category, seed, door.id)
            normal = np.array([1.0, 0, 0]) if door_is_vertical(a, door) else np.array([0, 1.0, 0])
            start = np.asarray(door.position) + [0, 0, 1.0] - 0.6 * normal
            assert cast(start, normal)[0] > 1.2, (category, seed, door.id)
            side = np.array([normal[1], normal[0], 0.0])
            # the opening's jambs: the wall is there beside the opening
            beside = np.asarray(door.position) + [0, 0, 1.0] - 0.6 * normal + side * (door.width / 2 + 0.15)
            assert cast(beside, normal)[0] < 0.7, (category, seed, door.id)


def test_open_area_is_open(scenes):
    for seed in SEEDS:
        a = scenes[("open_area", seed)].annotations
        assert all(d.width >= 1.4 for d in a.doors)
        for room in a.rooms:
            p = np.asarray(room.polygon)
            assert min(np.ptp(p[:, 0]), np.ptp(p[:, 1])) >= 4.0 - 1e-6
        assert len(a.objects) <= 6 * len(a.rooms)


def test_narrow_space_has_a_one_metre_corridor_and_tight_doors(scenes):
    for seed in SEEDS:
        scene = scenes[("narrow_space", seed)]
        a = scene.annotations
        assert all(0.8 <= d.width <= 0.9 for d in a.doors)
        corridor = next(r for r in a.rooms if r.type == "hallway")
        p = np.asarray(corridor.polygon)
        y_mid = p[:, 1].mean()
        xs = np.linspace(p[:, 0].min() + 0.5, p[:, 0].max() - 0.5, 60)
        origins = np.stack([xs, np.full_like(xs, y_mid), np.full_like(xs, 1.0)], axis=1)
        cast = Caster(scene.mesh)
        corridor_doors = [d for d in a.doors if corridor.id in d.rooms]
        away = np.array([all(abs(x - d.position[0]) > d.width / 2 + 0.05 for d in corridor_doors) for x in xs])
        assert away.sum() >= 10
        width = cast(origins[away], [0, 1, 0]) + cast(origins[away], [0, -1, 0])
        np.testing.assert_allclose(width, 1.0, atol=0.01)
        # cluttered: several objects per room on average
        assert len(a.objects) >= 3 * (len(a.rooms) - 1)


def test_stairs_scene_has_two_levels_and_climbable_steps(scenes):
    for seed in SEEDS:
        scene = scenes[("stairs", seed)]
        a = scene.annotations
        assert len(a.levels) == 2 and a.levels[1] - a.levels[0] >= 2.5
        assert {r.level for r in a.rooms} == {0, 1}
        assert len(a.stairs) == 1
        stairs = a.stairs[0]
        assert stairs.riser <= 0.18 and stairs.width >= 1.0 and stairs.tread == pytest.approx(0.3)
        assert stairs.top[2] == pytest.approx(a.levels[1]) and stairs.bottom[2] == pytest.approx(a.levels[0])
        cast = Caster(scene.mesh)
        bottom, top = np.asarray(stairs.bottom), np.asarray(stairs.top)
        # walk the stair centre line from 1 m before the bottom to 1 m past the top
        axis = (top - bottom)[:2] / np.linalg.norm((top - bottom)[:2])
        s = np.arange(-1.0, np.linalg.norm((top - bottom)[:2]) + 1.0, 0.02) + 0.007  # off the step edges
        for offset in (-0.4, 0.0, 0.4):
            xy = bottom[:2] + s[:, None] * axis + offset * np.array([-axis[1], axis[0]])
            origins = np.column_stack([xy, np.full(len(xy), 4.8)])  # below the lintel of the stair top
            surface = 4.8 - cast(origins, [0, 0, -1])
            assert np.all(np.isfinite(surface))
            steps = np.diff(surface)
            assert steps.max() <= 0.18 + 1e-3 and steps.min() >= -1e-3
            assert surface[0] == pytest.approx(0.0, abs=1e-3) and surface[-1] == pytest.approx(a.levels[1], abs=1e-3)
            # headroom above every step for a 1.5 m agent
            head = cast(np.column_stack([xy, surface + 0.01]), [0, 0, 1])
            assert head.min() > 2.0
        # the upper floor is a real slab over a lower room: ceiling below, floor above the same spot
        upper = [r for r in a.rooms if r.level == 1]
        stacked = 0
        for room in upper:
            p = np.asarray(room.polygon)
            grid = [(x, y) for x in np.linspace(p[:, 0].min() + 0.5, p[:, 0].max() - 0.5, 7)
                    for y in np.linspace(p[:, 1].min() + 0.5, p[:, 1].max() - 0.5, 7)]
            def clear(g):
                """No furniture above or below, and away from the walls (and door lintels) below."""
                lower = a.room_at([g[0], g[1], 0.0])
                if lower is None:
                    return False
                q = np.asarray(lower.polygon)
                margin = min(g[0] - q[:, 0].min(), q[:, 0].max() - g[0], g[1] - q[:, 1].min(), q[:, 1].max() - g[1])
                return (margin > 0.3 and not a.objects_near([g[0], g[1], 1.0], 0.3)
                        and not a.objects_near([g[0], g[1], a.levels[1] + 0.5], 0.3))

            c = next(g for g in grid if clear(g))
            below = a.room_at([c[0], c[1], 0.0])
            if below is None or below.level != 0:
                continue
            stacked += 1
            assert a.room_at([c[0], c[1], a.levels[1]]) is room
            up = cast([c[0], c[1], 1.0], [0, 0, 1])[0]
            down = cast([c[0], c[1], a.levels[1] + 1.0], [0, 0, -1])[0]
            assert up == pytest.approx(1.6, abs=0.01) and down == pytest.approx(1.0, abs=0.01)
        assert stacked >= 1


def test_multiple_routes_are_common(scenes):
    for (category, seed), scene in scenes.items():
        a = scene.annotations
        centre_pieces = [o for o in a.objects if o.type in ("kitchen island", "coffee table", "dining table")]
        loops = len(a.doors) - (len(a.rooms) - 1)  # door graph is connected: extra edges make cycles
        assert loops > 0 or centre_pieces, (category, seed)
    for seed in SEEDS:
        a = scenes[("narrow_space", seed)].annotations
        assert len(a.doors) > len(a.rooms) - 1


def test_annotation_queries(scenes):
    a = scenes[("stairs", 0)].annotations
    for room in a.rooms:
        if room.type != "stairwell":
            c = room.centroid
            found = a.room_at([c[0], c[1], room.floor_z + 0.1])
            assert found is room
    assert a.room_at([-5.0, -5.0, 0.0]) is None
    obj = a.objects[0]
    near = a.objects_near(obj.position, 0.0)
    assert obj in near
    far = a.objects_near([100.0, 100.0, 0.0], 1.0)
    assert far == []
    everything = a.objects_near(obj.position, 100.0)
    distances = [o.distance_to(obj.position) for o in everything]
    assert distances == sorted(distances) and len(everything) == len(a.objects)
    with pytest.raises(ValueError):
        a.objects_near(obj.position, -1.0)
    assert a.level_of(0.0) == 0 and a.level_of(a.levels[1] + 0.1) == 1
    assert SceneAnnotations.from_json(a.to_json()).to_dict() == a.to_dict()
    assert SceneAnnotations.from_json(json.loads(a.to_json())).to_dict() == a.to_dict()
    with pytest.raises(ValueError):
        SceneAnnotations.from_json('{"rooms": []}')


def test_object_distance_respects_yaw():
    obj = SceneObject("o", "sofa", [1, 2, 3], "r", [0.0, 0.0, 0.5], [2.0, 1.0, 1.0], yaw=math.pi / 2)
    # turned 90 deg: 2 m along y, 1 m along x
    assert obj.distance_to([0.0, 0.9, 0.5]) == pytest.approx(0.0)
    assert obj.distance_to([0.9, 0.0, 0.5]) == pytest.approx(0.4)


def test_glb_round_trip_keeps_geometry_colours_and_annotations(tmp_path):
    scene = generate_scene("stairs", 3)
    glb = save_scene(scene, tmp_path)
    assert glb == tmp_path / "stairs_0003.glb" and (tmp_path / "stairs_0003.json").is_file()
    loaded = load_scene(glb)
    assert loaded.scene_id == scene.scene_id and loaded.path == glb
    np.testing.assert_allclose(loaded.mesh.triangles, scene.mesh.triangles, atol=1e-5)
    np.testing.assert_array_equal(loaded.face_colours, scene.face_colours)
    assert loaded.annotations.to_dict() == scene.annotations.to_dict()
    # explicit z gives the same; the annotations' "up" decides auto
    np.testing.assert_allclose(load_scene(glb, up="z").mesh.vertices, loaded.mesh.vertices)


def _coloured_room():
    parts = []
    for i, (lo, hi) in enumerate([((0, 0, -0.1), (6, 4, 0)), ((0, 0, 2.6), (6, 4, 2.7)),
                                  ((0, 0, 0), (0.1, 4, 2.6)), ((5.9, 0, 0), (6, 4, 2.6))]):
        box = trimesh.creation.box(extents=np.subtract(hi, lo))
        box.apply_translation(np.add(lo, hi) / 2)
        box.visual.face_colors = [40 * i + 30, 200 - 40 * i, 90, 255]
        parts.append(box)
    return trimesh.util.concatenate(parts)


@pytest.mark.parametrize("suffix", [".glb", ".ply", ".obj"])
def test_y_up_mesh_loads_like_z_up(tmp_path, suffix):
    room = _coloured_room()
    y_up = room.copy()
    y_up.apply_transform(np.linalg.inv(Y_UP_TO_Z_UP))
    assert np.ptp(y_up.vertices[:, 1]) == pytest.approx(2.8)
    path = tmp_path / f"room{suffix}"
    y_up.export(str(path))
    for up in ("y", "auto"):
        loaded = load_scene(path, up=up)
        assert loaded.annotations is None and loaded.scene_id == "room"
        np.testing.assert_allclose(loaded.mesh.bounds, room.bounds, atol=1e-5)
        if suffix != ".obj":  # OBJ carries no face colours
            colours = {tuple(c) for c in loaded.face_colours[:, :3]}
            assert colours == {tuple(c) for c in room.visual.face_colors[:, :3]}
    z_path = tmp_path / f"z_room{suffix}"
    room.export(str(z_path))
    np.testing.assert_allclose(load_scene(z_path, up="auto").mesh.bounds, room.bounds, atol=1e-5)


def test_texture_colours_become_face_colours(tmp_path):
    # a quad split in two triangles; each samples a different half of a red | blue texture
    vertices = np.array([[0, 0, 0], [2, 0, 0], [2, 2, 0], [0, 2, 0]], dtype=float)
    faces = np.array([[0, 1, 2], [0, 2, 3]])
    uv = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    image = np.zeros((8, 8, 3), dtype=np.uint8)
    image[:, :4] = [255, 0, 0]
    image[:, 4:] = [0, 0, 255]
    material = trimesh.visual.material.PBRMaterial(
        baseColorTexture=Image.fromarray(image), baseColorFactor=[255, 255, 255, 255])
    visual = trimesh.visual.TextureVisuals(uv=uv, material=material)
    mesh = trimesh.Trimesh(vertices=vertices, faces=faces, visual=visual, process=False)
    path = tmp_path / "textured.glb"
    mesh.export(str(path))
    loaded = load_scene(path, up="z")
    colours = loaded.face_colours[:, :3].tolist()
    # face 0's UV centroid lies in the right (blue) half, face 1's in the left (red) half
    assert colours == [[0, 0, 255], [255, 0, 0]]


def test_untextured_mesh_falls_back_to_grey(tmp_path):
    path = tmp_path / "plain.obj"
    trimesh.creation.box(extents=(3, 3, 1)).export(str(path))
    loaded = load_scene(path, up="z")
    assert np.all(loaded.face_colours[:, :3] == loaded.face_colours[0, :3])


def test_load_errors(tmp_path):
    with pytest.raises(SceneLoadError, match="no such file") as missing:
        load_scene(tmp_path / "nope.glb")
    assert missing.value.path == tmp_path / "nope.glb"
    corrupt = tmp_path / "corrupt.glb"
    corrupt.write_bytes(b"glTF" + bytes(range(256)) * 4)
    with pytest.raises(SceneLoadError) as bad:
        load_scene(corrupt)
    assert bad.value.path == corrupt and bad.value.reason
    empty = tmp_path / "empty.ply"
    empty.write_bytes(b"")
    with pytest.raises(SceneLoadError):
        load_scene(empty)
    no_faces = tmp_path / "points.obj"
    no_faces.write_text("v 0 0 0\nv 1 0 0\n")
    with pytest.raises(SceneLoadError):
        load_scene(no_faces)
    with pytest.raises(ValueError, match="up"):
        load_scene(corrupt, up="x")


def test_save_rejects_bad_scene_id(tmp_path):
    scene = Scene("a/b", trimesh.creation.box(), None)
    with pytest.raises(ValueError, match="scene_id"):
        save_scene(scene, tmp_path)


def test_annotation_dataclasses_round_trip():
    a = SceneAnnotations(
        scene_id="s", category="open_area",
        rooms=[Room("room_0", "kitchen", 0, [[0, 0], [4, 0], [4, 3], [0, 3]], 0.0)],
        objects=[SceneObject("obj_0", "fridge", [200, 200, 200], "room_0", [0.4, 0.4, 0.9], [0.7, 0.7, 1.8], 0.0)],
        doors=[Door("door_0", ["room_0", "room_1"], [4.0, 1.5, 0.0], 0.9)],
        stairs=[Staircase("stairs_0", 0, 1, [1, 1, 0], [4, 1, 2.8], 1.2, 0.175, 0.3, 16)],
        levels=[0.0, 2.8],
    )
    b = SceneAnnotations.from_json(a.to_json())
    assert b == a
    assert b.room_at([2.0, 1.0, 0.0]).type == "kitchen"
    assert b.room_at([2.0, 1.0, 3.0]) is None
    assert b.rooms[0].area == pytest.approx(12.0)


def test_plot_topdown_draws_levels_and_paths(tmp_path):
    from difnav_sim.visualization import plot_topdown

    scene = generate_scene("stairs", 1)
    stairs = scene.annotations.stairs[0]
    path = np.array([[stairs.bottom[0] + 1.0, stairs.bottom[1], 0.0], stairs.bottom, stairs.top,
                     [stairs.top[0] - 1.0, stairs.top[1], stairs.top[2]]])
    out = plot_topdown(scene, tmp_path / "map.png", trajectory=path, reference_path=path[::-1],
                       samples=path[:, :2], title="stairs")
    image = np.asarray(Image.open(out).convert("RGB")).astype(int)
    assert image.shape[1] > image.shape[0]  # one panel per level, side by side
    red = (np.abs(image - [214, 39, 40]).sum(axis=2) < 30).sum()  # the trajectory colour
    assert red > 50
    mesh_only = Scene("bare", scene.mesh, None)
    assert plot_topdown(mesh_only, tmp_path / "bare.png", path=path).is_file()
    with pytest.raises(ValueError):
        plot_topdown(scene, tmp_path / "x.png", trajectory=np.zeros((3, 1)))
    with pytest.raises(ValueError):
        plot_topdown(scene, tmp_path / "x.png", trajectory=path, path=path)
