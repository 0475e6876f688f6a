import math

import numpy as np
import pytest
import trimesh

from difnav_sim.rendering.panorama import PanoramaFrame, PanoramaRenderer, view_directions

RED = [220, 20, 20, 255]
GREY = [120, 120, 120, 255]
FLOOR = [20, 160, 40, 255]
CEILING = [30, 30, 200, 255]


def slab(lo, hi, colour):
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    box = trimesh.creation.box(extents=hi - lo)
    box.apply_translation((lo + hi) / 2)
    box.visual.face_colors = colour
    return box


def box_room():
    """Inner faces: x = -3 and 4, y = -2 and 4 (red, the +y side), floor z = 0, ceiling z = 2.6."""
    parts = [
        slab([-3.1, -2.1, -0.1], [4.1, 4.1, 0.0], FLOOR),
        slab([-3.1, -2.1, 2.6], [4.1, 4.1, 2.7], CEILING),
        slab([4.0, -2.1, 0.0], [4.1, 4.1, 2.6], GREY),
        slab([-3.1, -2.1, 0.0], [-3.0, 4.1, 2.6], GREY),
        slab([-3.1, 4.0, 0.0], [4.1, 4.1, 2.6], RED),
        slab([-3.1, -2.1, 0.0], [4.1, -2.0, 2.6], GREY),
    ]
    return trimesh.util.concatenate(parts)


def is_red(pixel):
    r, g, b = (int(v) for v in pixel)
    return r > 2 * g + 10 and r > 2 * b + 10


@pytest.fixture(scope="module")
def room():
    return box_room()


@pytest.fixture(params=["strip", "per_view"])
def method(request):
    """The tests of what a frame shows hold for both renderers (test_rendering_strip.py compares them)."""
    return request.param


def test_frame_layout(room, method):
    frame = PanoramaRenderer(room, width=32, height=24, num_views=12, method=method).render((0, 0, 0, 0))
    assert isinstance(frame, PanoramaFrame)
    assert frame.rgb.shape == (12, 24, 32, 3) and frame.rgb.dtype == np.uint8
    assert frame.depth.shape == (12, 24, 32) and frame.depth.dtype == np.float32
    np.testing.assert_allclose(frame.headings, np.arange(12) * math.radians(30), atol=1e-6)
    assert frame.headings.dtype == np.float32
    assert frame.hfov == pytest.approx(math.radians(90))


def test_depth_is_along_the_view_axis(room, method):
    renderer = PanoramaRenderer(room, width=128, height=128, method=method)
    frame = renderer.render((0.0, 0.0, 0.0, 0.0))
    # view 0 faces the x = 4 wall: the centre and an off-axis pixel both read 4 m
    assert frame.depth[0, 64, 64] == pytest.approx(4.0, abs=0.01)
    assert frame.depth[0, 64, 10] == pytest.approx(4.0, abs=0.01)
    assert frame.depth[0, 50, 80] == pytest.approx(4.0, abs=0.01)
    # view 6 faces the x = -3 wall, view 9 (right, -y) the y = -2 wall
    assert frame.depth[6, 64, 64] == pytest.approx(3.0, abs=0.01)
    assert frame.depth[9, 64, 64] == pytest.approx(2.0, abs=0.01)
    # the floor 1.25 m below the camera seen by the bottom row: depth = 1.25 / tan(angle below axis)
    focal = 64 / math.tan(math.radians(45))
    below = (127 + 0.5 - 64) / focal
    assert frame.depth[0, 127, 64] == pytest.approx(1.25 / below, abs=0.01)


def test_view_order_counter_clockwise(room, method):
    frame = PanoramaRenderer(room, width=64, height=64, method=method).render((0.0, 2.0, 0.0, 0.0))
    assert is_red(frame.rgb[3, 32, 32])  # 90 deg CCW = +y = left
    assert frame.depth[3, 32, 32] == pytest.approx(2.0, abs=0.01)
    for view in (0, 6, 9):
        assert not is_red(frame.rgb[view, 32, 32])
    # column 0 is the left of the image: the red wall appears there in view 0, not on the right
    assert is_red(frame.rgb[0, 32, 0])
    assert not is_red(frame.rgb[0, 32, 63])
    # row 0 is the top: ceiling above, floor below
    top, bottom = frame.rgb[0, 0, 32].astype(int), frame.rgb[0, 63, 32].astype(int)
    assert top[2] > top[1] and bottom[1] > bottom[2]


def test_yaw_turns_the_views(room, method):
    renderer = PanoramaRenderer(room, width=32, height=32, method=method)
    frame = renderer.render((0.0, 2.0, 0.0, math.pi / 2))
    assert is_red(frame.rgb[0, 16, 16])
    assert frame.depth[0, 16, 16] == pytest.approx(2.0, abs=0.01)
    assert frame.depth[3, 16, 16] == pytest.approx(3.0, abs=0.01)


def test_camera_height_and_floor_z(room, method):
    shifted = room.copy()
    shifted.apply_translation([0, 0, 5.0])
    a = PanoramaRenderer(room, width=32, height=32, method=method).render((0.5, 0.5, 0.0, 0.3))
    b = PanoramaRenderer(shifted, width=32, height=32, method=method).render((0.5, 0.5, 5.0, 0.3))
    np.testing.assert_allclose(a.depth, b.depth, atol=2e-3)
    low = PanoramaRenderer(room, width=32, height=32, camera_height=0.5, method=method).render((0, 0, 0, 0))
    assert low.depth[0, 31, 16] < a.depth[0, 31, 16]


def test_lambert_shading_darkens_oblique_surfaces(room, method):
    frame = PanoramaRenderer(room, width=128, height=128, method=method).render((0.0, 0.0, 0.0, 0.0))
    head_on = int(frame.rgb[0, 64, 64, 0])
    oblique = int(frame.rgb[0, 64, 2, 0])  # same grey wall, ~45 deg off its normal
    assert head_on > oblique > 0


def test_max_depth_clips_and_misses(method):
    far_room = box_room()
    frame = PanoramaRenderer(far_room, width=16, height=16, max_depth=3.0, method=method).render((0, 0, 0, 0))
    assert frame.depth.max() <= 3.0
    assert frame.depth[0, 8, 8] == pytest.approx(3.0)
    assert frame.depth[9, 8, 8] == pytest.approx(2.0, abs=0.01)
    # outside the room looking away from it: every ray misses
    outside = PanoramaRenderer(far_room, width=16, height=16, num_views=1, method=method).render((20, 0, 0, 0))
    assert np.all(outside.depth == 10.0)
    assert np.all(outside.rgb == 0)


def test_view_directions_forward_component_is_one():
    d = view_directions(8, 6, 4, math.radians(90)).reshape(4, 6, 8, 3)
    np.testing.assert_allclose(d[0, :, :, 0], 1.0)
    np.testing.assert_allclose(d[1, :, :, 1], 1.0, atol=1e-12)
    # column 0 of the 90 deg view points half a pixel inside the left frustum edge
    assert d[0, 0, 0, 1] == pytest.approx((4 - 0.5) / 4)
    assert d[0, 0, 0, 2] == pytest.approx((3 - 0.5) / 4)


@pytest.mark.parametrize(
    "kwargs",
    [dict(width=0), dict(num_views=0), dict(hfov=0.0), dict(hfov=math.pi), dict(max_depth=0.0),
     dict(method="fast"), dict(oversample=0.0)],
)
def test_bad_parameters_raise(room, kwargs):
    with pytest.raises(ValueError):
        PanoramaRenderer(room, **kwargs)


def test_bad_inputs_raise(room):
    with pytest.raises(ValueError):
        PanoramaRenderer(trimesh.Trimesh())
    renderer = PanoramaRenderer(room, width=8, height=8)
    with pytest.raises(ValueError):
        renderer.render((0, 0, 0))
    with pytest.raises(ValueError):
        renderer.render((0, 0, float("nan"), 0))


def test_frames_do_not_share_buffers(room, method):
    renderer = PanoramaRenderer(room, width=16, height=16, method=method)
    first = renderer.render((0.0, 0.0, 0.0, 0.0))
    depth, rgb = first.depth.copy(), first.rgb.copy()
    second = renderer.render((1.0, 1.0, 0.0, 1.0))
    np.testing.assert_array_equal(first.depth, depth)
    np.testing.assert_array_equal(first.rgb, rgb)
    assert not np.shares_memory(first.depth, second.depth)


def test_panorama_strip_writes_rgb_and_depth_rows(room, tmp_path):
    from PIL import Image

    from difnav_sim.visualization import panorama_strip

    frame = PanoramaRenderer(room, width=32, height=32).render((0.0, 2.0, 0.0, 0.0))
    out = panorama_strip(frame, tmp_path / "strip.png")
    image = np.asarray(Image.open(out).convert("RGB")).astype(int)
    assert image.shape[1] > 3 * image.shape[0]
    assert ((image[..., 0] > 2 * image[..., 1] + 10) & (image[..., 0] > 150)).sum() > 100  # the red wall
    with pytest.raises(ValueError):
        panorama_strip(PanoramaFrame(frame.rgb[0], frame.depth, frame.headings, frame.hfov, 10.0), tmp_path / "x.png")


def test_worker_processes_render_the_same_frames(room, method):
    single = PanoramaRenderer(room, width=24, height=16, method=method)
    with PanoramaRenderer(room, width=24, height=16, workers=2, method=method) as split:
        for pose in [(0.0, 0.0, 0.0, 0.0), (1.0, 2.0, 0.0, 2.5)]:
            a, b = single.render(pose), split.render(pose)
            np.testing.assert_array_equal(a.rgb, b.rgb)
            np.testing.assert_array_equal(a.depth, b.depth)
        kept = split.render((0.0, 0.0, 0.0, 0.0))
        split.render((1.0, 1.0, 0.0, 1.0))
        np.testing.assert_array_equal(kept.depth, single.render((0.0, 0.0, 0.0, 0.0)).depth)
    split.close()  # closing twice is fine
    with pytest.raises(RuntimeError):
        split.render((0.0, 0.0, 0.0, 0.0))
    with pytest.raises(ValueError):
        PanoramaRenderer(room, workers=0)
