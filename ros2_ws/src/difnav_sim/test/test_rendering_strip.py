"""The strip renderer (the default) against the per-view reference, pixel by pixel.

The strip method reads each pixel's colour from its nearest strip sample and its depth from the
pixel's own ray against the plane that sample hit, so on a pixel whose neighbourhood shows one
surface it matches the reference up to float rounding (depth) and the Lambert term of a ray
half a strip sample away (colour); only pixels at an edge between surfaces (an occlusion, a
corner, a colour boundary) may take the neighbouring surface, and a feature thinner than a pixel
that a strip sample hits but no pixel centre does (or the other way round) may show up or vanish.
"Interior" below: pixels off the views' borders whose 3 x 3 neighbourhood in the reference shows
one surface (same plane, same colour), found by casting the reference's own rays here.

Tolerances (at 128 px; measured on the 18 scene/pose pairs below, adaptive or not: interior depth
error <= 1e-6 m at the 99th percentile, <= 0.006 % of interior pixels off by more than 1 cm,
interior colour 0.24-0.35 mean abs; all pixels: depth p95 <= 5e-7 m, 0.2-0.75 % of pixels off by
more than 5 cm, colour 0.64-1.4 mean abs; at 64 px colour 1.4-3.1 and 0.7-1.7 % off by > 5 cm):
- interior: depth median <= 0.1 mm, p99 <= 1 mm, <= 0.1 % off by more than 1 cm;
  colour mean abs error <= 0.6 (of 255), <= 0.2 % of pixels with a channel off by more than 2
- all pixels: depth median <= 1 mm, p95 <= 1 cm, <= 1.5 % off by more than 5 cm;
  colour mean abs error <= 2
"""

import math

import numpy as np
import pytest
import trimesh
from embreex import rtcore_scene
from embreex.mesh_construction import TriangleMesh

from difnav_sim.bench_render import viewpoint
from difnav_sim.rendering.panorama import PanoramaRenderer, view_directions
from difnav_sim.scenes.procedural import CATEGORIES, generate_scene

# name: (limit, limit at 64 px) -- a 64 px view's pixel is twice as wide, so edges cover more of it
INTERIOR = {"depth_median": 1e-4, "depth_p99": 1e-3, "depth_over_1cm": 1e-3,
            "colour_mean": 0.6, "colour_over_2": 2e-3}
ALL = {"depth_median": 1e-3, "depth_p95": 1e-2, "depth_over_5cm": 1.5e-2, "colour_mean": 2.0}
LOOSER_AT_64 = {"colour_mean": (1.0, 3.5), "colour_over_2": (1.5e-2, None), "depth_over_5cm": (None, 3e-2)}


def surfaces(mesh: trimesh.Trimesh, renderer: PanoramaRenderer, pose) -> np.ndarray:
    """The surface (plane and colour) each reference pixel sees [V, H, W]; -1 for a miss."""
    triangles = np.asarray(mesh.vertices, dtype=np.float64)[np.asarray(mesh.faces)]
    normals = np.cross(triangles[:, 1] - triangles[:, 0], triangles[:, 2] - triangles[:, 0])
    normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-30)
    offsets = np.einsum("ij,ij->i", normals, triangles[:, 0])
    key = np.column_stack([np.round(normals * 1e4), np.round(offsets * 1e3),
                           np.asarray(mesh.visual.face_colors)[:, :3]])
    ids = np.append(np.unique(key, axis=0, return_inverse=True)[1].ravel(), -1)
    scene = rtcore_scene.EmbreeScene()
    TriangleMesh(scene, triangles.astype(np.float32))
    d = view_directions(renderer.width, renderer.height, renderer.num_views, renderer.hfov)
    c, s = math.cos(pose[3]), math.sin(pose[3])
    world = np.stack([c * d[:, 0] - s * d[:, 1], s * d[:, 0] + c * d[:, 1], d[:, 2]], axis=1).astype(np.float32)
    origins = np.broadcast_to(np.array([pose[0], pose[1], pose[2] + renderer.camera_height], np.float32),
                              world.shape)
    prim = scene.run(origins, world, dists=np.full(len(world), renderer.max_depth, np.float32))
    return ids[prim].reshape(renderer.shape)


def interior(ids: np.ndarray) -> np.ndarray:
    """Pixels whose 3 x 3 neighbourhood within their view shows a single surface (not the views'
    border pixels: the strip sample nearest to one may lie beyond the view's edge)."""
    _, h, w = ids.shape
    padded = np.pad(ids, ((0, 0), (1, 1), (1, 1)), constant_values=-2)
    same = np.ones(ids.shape, dtype=bool)
    for dy in range(3):
        for dx in range(3):
            same &= padded[:, dy:dy + h, dx:dx + w] == ids
    return same


def differences(reference, frame, inside) -> dict:
    depth = np.abs(reference.depth - frame.depth)
    colour = np.abs(reference.rgb.astype(int) - frame.rgb.astype(int))
    worst_channel = colour.max(axis=-1)
    return {
        "interior_share": float(inside.mean()),
        "interior": {
            "depth_median": float(np.median(depth[inside])),
            "depth_p99": float(np.percentile(depth[inside], 99)),
            "depth_over_1cm": float(np.mean(depth[inside] > 0.01)),
            "colour_mean": float(colour[inside].mean()),
            "colour_over_2": float(np.mean(worst_channel[inside] > 2)),
        },
        "all": {
            "depth_median": float(np.median(depth)),
            "depth_p95": float(np.percentile(depth, 95)),
            "depth_over_5cm": float(np.mean(depth > 0.05)),
            "colour_mean": float(colour.mean()),
        },
    }


def check(stats: dict, size: int):
    assert stats["interior_share"] > 0.6, stats  # the comparison is not all edges (82-91 % at 128 px)
    for group, limits in (("interior", INTERIOR), ("all", ALL)):
        for name, limit in limits.items():
            if size <= 64 and name in LOOSER_AT_64:
                looser = LOOSER_AT_64[name][0 if group == "interior" else 1]
                limit = looser if looser is not None else limit
            assert stats[group][name] <= limit, (group, name, stats)


def poses(scene) -> list:
    """The benchmark's viewpoint and a point near the middle of the two largest rooms."""
    out = [viewpoint(scene.annotations)]
    for k, room in enumerate(sorted(scene.annotations.rooms, key=lambda r: -r.area)[:2]):
        c = room.centroid
        out.append((float(c[0]) + 0.3, float(c[1]) - 0.2, float(c[2]), 0.7 + 2.1 * k))
    return out


@pytest.fixture(scope="module", params=[(c, seed) for seed in (0, 1) for c in CATEGORIES],
                ids=lambda p: f"{p[0]}-{p[1]}")
def scene(request):
    category, seed = request.param
    return generate_scene(category, seed)


@pytest.mark.parametrize("adaptive", [True, False], ids=["adaptive", "full"])
def test_strip_matches_per_view(scene, adaptive):
    reference = PanoramaRenderer(scene.mesh, method="per_view")
    strip = PanoramaRenderer(scene.mesh, adaptive=adaptive)
    assert strip.method == "strip" and strip.shape == reference.shape == (12, 128, 128)
    for pose in poses(scene):
        frame = strip.render(pose)
        check(differences(reference.render(pose), frame, interior(surfaces(scene.mesh, reference, pose))), 128)


@pytest.mark.parametrize("size", [64, 224])
def test_strip_matches_per_view_at_other_sizes(size):
    scene = generate_scene("narrow_space", 0)
    reference = PanoramaRenderer(scene.mesh, width=size, height=size, method="per_view")
    strip = PanoramaRenderer(scene.mesh, width=size, height=size)
    pose = viewpoint(scene.annotations)
    check(differences(reference.render(pose), strip.render(pose),
                      interior(surfaces(scene.mesh, reference, pose))), size)


@pytest.mark.parametrize("settings", [
    dict(width=40, height=24, num_views=4, hfov=math.radians(60)),  # gaps between the views
    dict(width=32, height=48, num_views=1, hfov=math.radians(120)),
    dict(width=64, height=64, num_views=8, hfov=math.radians(90), camera_height=0.6, max_depth=4.0),
], ids=["gaps", "one-wide-view", "low-camera-short-range"])
def test_strip_matches_per_view_in_other_layouts(settings):
    scene = generate_scene("open_area", 1)
    reference = PanoramaRenderer(scene.mesh, method="per_view", **settings)
    strip = PanoramaRenderer(scene.mesh, **settings)
    for pose in poses(scene):
        a, b = reference.render(pose), strip.render(pose)
        assert b.rgb.shape == a.rgb.shape and b.depth.shape == a.depth.shape
        assert b.depth.max() <= strip.max_depth
        inside = interior(surfaces(scene.mesh, reference, pose))
        depth = np.abs(a.depth - b.depth)
        # small views: a sub-pixel feature (a far table top's edge) covers more of the interior
        assert np.median(depth[inside]) < 1e-4 and np.mean(depth[inside] > 0.01) < 3e-3
        assert np.abs(a.rgb.astype(int) - b.rgb.astype(int))[inside].mean() < 1.5
        assert np.mean(depth > 0.05) < 0.04


def test_adaptive_casts_a_third_of_the_rays_and_changes_few_pixels():
    scene = generate_scene("open_area", 0)
    full = PanoramaRenderer(scene.mesh, adaptive=False)
    adaptive = PanoramaRenderer(scene.mesh, adaptive=True)
    for pose in poses(scene):
        a, b = full.render(pose), adaptive.render(pose)
        changed = (a.rgb != b.rgb).any(axis=-1) | (a.depth != b.depth)
        assert changed.mean() < 5e-3
        assert full._tracer.rays_cast == full._tracer.num_samples  # every strip sample, once
        assert adaptive._tracer.rays_cast < 0.45 * full._tracer.num_samples
    # 12 views of 90 degrees overlap 3x: the strip casts about a quarter of the per-view rays
    assert full._tracer.num_samples < 0.3 * 12 * 128 * 128


def test_strip_workers_render_the_same_frames():
    scene = generate_scene("stairs", 0)
    pose = viewpoint(scene.annotations)
    for adaptive in (True, False):
        single = PanoramaRenderer(scene.mesh, width=48, height=40, adaptive=adaptive)
        with PanoramaRenderer(scene.mesh, width=48, height=40, adaptive=adaptive, workers=3) as split:
            assert split.workers == 3
            for p in (pose, (pose[0] + 0.4, pose[1], pose[2], pose[3] - 2.0)):
                a, b = single.render(p), split.render(p)
                np.testing.assert_array_equal(a.rgb, b.rgb)
                np.testing.assert_array_equal(a.depth, b.depth)
    # a process per view at most
    with PanoramaRenderer(scene.mesh, width=8, height=8, num_views=2, workers=4) as capped:
        assert capped.workers == 2
        capped.render(pose)


@pytest.mark.parametrize("kwargs", [dict(method="fast"), dict(oversample=0.0), dict(oversample=float("inf"))])
def test_bad_strip_parameters_raise(kwargs):
    with pytest.raises(ValueError):
        PanoramaRenderer(generate_scene("open_area", 0).mesh, width=8, height=8, **kwargs)
