"""The panorama assembler's core (difnav_policy.robot.assembler, .sync): synthetic rigs whose
reprojected views are checked geometrically, the fill and coverage conventions, the depth
encodings, malformed input and the approximate-time synchroniser. No rclpy."""

import math

import numpy as np
import pytest

from difnav_policy.robot.assembler import (AssemblerInputError, CameraPose, PinholeCamera,
                                           SourceCamera, SourceImage, ViewSpec, build_maps,
                                           equirect_rig)
from difnav_policy.robot.sync import ApproximateTimeSync

YAWS = (0.0, 90.0, 180.0, 270.0)


def rig(model, yaws=YAWS, depth=True, poses=None):
    return [SourceCamera(name=f"cam{int(y)}", pose=(poses[i] if poses else
                                                   CameraPose(yaw=math.radians(y))),
                         rgb=model, depth=model if depth else None)
            for i, y in enumerate(yaws)]


def pattern(width, height):
    """rgb8 image whose pixel (u, v) encodes u and v (decode_pattern reads them back)."""
    v, u = np.mgrid[0:height, 0:width]
    return np.stack([u & 255, v & 255, (u >> 8) | ((v >> 8) << 4)], axis=-1).astype(np.uint8)


def decode_pattern(rgb):
    rgb = rgb.astype(np.int64)
    return rgb[..., 0] | ((rgb[..., 2] & 15) << 8), rgb[..., 1] | ((rgb[..., 2] >> 4) << 8)


def images(cameras, rgb_array, depth_array, depth_encoding="32FC1"):
    rgb = [SourceImage.from_array(rgb_array, "rgb8") for _ in cameras]
    depth = [SourceImage.from_array(depth_array, depth_encoding) for _ in cameras]
    return rgb, depth


def test_views_follow_the_simulators_heading_convention():
    """The target rays are the renderer's (view i at i * 2 pi / V CCW, column 0 left, row 0 top)."""
    panorama = pytest.importorskip("difnav_sim.rendering.panorama")
    observation = pytest.importorskip("difnav_common.observation")
    view = ViewSpec(num_views=12, width=16, height=12, hfov=math.radians(90))
    ours = view.directions().reshape(-1, 3)
    theirs = panorama.view_directions(16, 12, 12, math.radians(90))
    np.testing.assert_allclose(ours, theirs, atol=1e-12)
    np.testing.assert_array_equal(view.headings(), observation.ObservationSpec().headings())
    # view 3 of 12 looks left (+y), its column 0 is further left (toward the back)
    d = view.directions()
    assert d[3, 6, 8, 1] > 0.99 and abs(d[3, 6, 8, 0]) < 0.1
    assert d[3, 6, 0, 0] < 0 and d[0, 0, 8, 2] > 0  # left edge toward -x; row 0 looks up


def test_a_view_centre_is_the_camera_centre_and_every_pixel_projects_through_K():
    # odd view size: a pixel sits on each optical axis; cx, cy on a pixel centre
    view = ViewSpec(num_views=12, width=65, height=65, hfov=math.radians(90))
    model = PinholeCamera(width=640, height=480, fx=300.0, fy=310.0, cx=320.0, cy=240.0)
    cameras = rig(model)
    maps = build_maps(view, cameras)
    rgb, depth = images(cameras, pattern(640, 480), np.full((480, 640), 2.0, np.float32))
    out_rgb, _, _ = maps.assemble(rgb, depth)
    u, v = decode_pattern(out_rgb)
    for index in (0, 3, 6, 9):  # each camera's own heading
        assert (u[index, 32, 32], v[index, 32, 32]) == (320, 240)
    # view 1 (30 deg) pixels left of 45 deg come from the left camera, the others from the front
    rays = view.directions()[1]  # [H, W, 3] in base_link
    for row in range(0, 65, 8):
        for col in range(0, 65, 8):
            x, y, z = rays[row, col]
            yaw = 0.0 if abs(x) >= abs(y) else math.pi / 2
            fwd = math.cos(yaw) * x + math.sin(yaw) * y
            left = -math.sin(yaw) * x + math.cos(yaw) * y
            eu, ev = round(300.0 * (-left / fwd) + 320.0), round(310.0 * (-z / fwd) + 240.0)
            if 0 <= eu < 640 and 0 <= ev < 480:
                assert (u[1, row, col], v[1, row, col]) == (eu, ev), (row, col)


def test_a_wide_four_camera_rig_covers_everything_and_depth_is_along_the_view_axis():
    """Four 120 deg cameras (square 480x480) in a square room of walls 2 m away: coverage 1.0,
    and every target pixel's depth is the distance along its view's axis to the wall its ray
    meets, 2 / max(|x|, |y|) for a ray with forward component 1."""
    view = ViewSpec()
    model = PinholeCamera.from_hfov(480, 480, math.radians(120))
    cameras = rig(model)
    maps = build_maps(view, cameras)
    np.testing.assert_array_equal(maps.coverage, np.ones(12))
    rgb, depth = images(cameras, np.full((480, 480, 3), 200, np.uint8),
                        np.full((480, 480), 2.0, np.float32))  # each camera faces its wall
    out_rgb, out_depth, coverage = maps.assemble(rgb, depth)
    assert out_rgb.shape == (12, 64, 64, 3) and out_depth.shape == (12, 64, 64)
    assert out_rgb.dtype == np.uint8 and out_depth.dtype == np.float32
    assert (out_rgb == 200).all()
    rays = view.directions()
    expected = 2.0 / np.maximum(np.abs(rays[..., 0]), np.abs(rays[..., 1]))
    np.testing.assert_allclose(out_depth, np.minimum(expected, view.max_depth), rtol=1e-5)
    np.testing.assert_array_equal(coverage, np.ones(12))


def test_camera_offsets_enter_the_depth():
    """A front camera 0.1 m ahead of base_link sees the wall at 1.9 m: the panorama (centred on
    base_link) reads 2.0 along view 0's axis; a camera 1.0 m up is the origin's height."""
    view = ViewSpec(num_views=4, width=33, height=33)
    model = PinholeCamera(width=64, height=64, fx=20.0, fy=20.0, cx=32.0, cy=32.0)
    cameras = [SourceCamera("front", CameraPose(x=0.1, z=1.0), rgb=model, depth=model)]
    maps = build_maps(view, cameras, projection_distance=2.0)
    _, out_depth, _ = maps.assemble(*images(cameras, np.zeros((64, 64, 3), np.uint8),
                                            np.full((64, 64), 1.9, np.float32)))
    assert out_depth[0, 16, 16] == pytest.approx(2.0, abs=1e-6)


def test_a_two_camera_rig_leaves_gaps_with_the_documented_fill():
    view = ViewSpec()
    model = PinholeCamera.from_hfov(640, 480, math.radians(90))
    cameras = rig(model, yaws=(0.0, 180.0))
    maps = build_maps(view, cameras)
    assert (maps.coverage < 1.0).all()  # even view 0's corners: 640x480 at 90 deg sees 74 deg up
    assert maps.coverage[3] < 0.05 and maps.coverage[9] < 0.05  # left and right: nothing
    out_rgb, out_depth, coverage = maps.assemble(
        *images(cameras, np.full((480, 640, 3), 255, np.uint8),
                np.full((480, 640), 1.0, np.float32)))
    uncovered = (out_rgb == 0).all(axis=-1)
    np.testing.assert_allclose(1.0 - uncovered.reshape(12, -1).mean(axis=1), coverage)
    assert (out_depth[uncovered] == view.max_depth).all()  # rgb 0, depth max_depth
    assert (out_depth[~uncovered] <= 1.5).all()
    assert not uncovered[0, 32, 32] and uncovered[3, 32, 32]


def test_the_nearest_fill_continues_each_view_from_its_covered_pixels():
    view = ViewSpec()
    model = PinholeCamera.from_hfov(160, 120, math.radians(90))  # 4:3: top and bottom bands unseen
    cameras = rig(model)
    rows = np.repeat(np.linspace(0, 250, 120).astype(np.uint8)[:, None], 160, axis=1)
    colour = np.stack([rows, rows, np.full_like(rows, 7)], axis=-1)  # brighter downwards
    depth = np.repeat(np.linspace(1.0, 5.0, 120, dtype=np.float32)[:, None], 160, axis=1)
    miss_rgb, miss_depth, coverage = build_maps(view, cameras).assemble(
        *images(cameras, colour, depth))
    rgb, depth_out, same = build_maps(view, cameras, fill="nearest").assemble(
        *images(cameras, colour, depth))
    np.testing.assert_array_equal(same, coverage)  # coverage still says what is real
    uncovered = (miss_rgb == 0).all(axis=-1)
    assert 0.1 < uncovered.mean() < 0.3 and not uncovered[:, 32, :].any()
    np.testing.assert_array_equal(rgb[~uncovered], miss_rgb[~uncovered])  # seen pixels unchanged
    np.testing.assert_array_equal(depth_out[~uncovered], miss_depth[~uncovered])
    assert (rgb[..., 2] == 7).all() and (depth_out < view.max_depth).all()  # nothing left black
    # the top band repeats the darkest seen row above it, the bottom band the brightest below
    column = rgb[0, :, 32, 0]
    top, bottom = np.flatnonzero(~uncovered[0, :, 32])[[0, -1]]
    assert (column[:top] == column[top]).all() and (column[bottom:] == column[bottom]).all()
    assert column[top] < column[bottom]
    with pytest.raises(ValueError, match="fill must be one of miss, nearest"):
        build_maps(view, cameras, fill="black")


def test_the_nearest_fill_leaves_views_no_camera_sees():
    view = ViewSpec()
    cameras = rig(PinholeCamera.from_hfov(640, 480, math.radians(90)), yaws=(0.0, 180.0))
    maps = build_maps(view, cameras, fill="nearest")
    rgb, depth, coverage = maps.assemble(*images(cameras, np.full((480, 640, 3), 255, np.uint8),
                                                 np.full((480, 640), 1.0, np.float32)))
    assert coverage[3] == 0.0 and coverage[2] > 0.2
    assert (rgb[0] == 255).all() and (rgb[2] == 255).all()  # seen in part: continued
    assert (rgb[3] == 0).all() and (depth[3] == view.max_depth).all()  # seen nowhere: the miss fill


def test_a_missing_image_fills_its_pixels_and_lowers_the_coverage():
    view = ViewSpec()
    model = PinholeCamera.from_hfov(480, 480, math.radians(120))
    cameras = rig(model)
    maps = build_maps(view, cameras)
    rgb, depth = images(cameras, np.full((480, 480, 3), 9, np.uint8),
                        np.ones((480, 480), np.float32))
    rgb[1] = depth[1] = None  # the left camera sent nothing
    out_rgb, out_depth, coverage = maps.assemble(rgb, depth)
    assert coverage[3] == 0.0 and coverage[0] == 1.0
    assert (out_rgb[3] == 0).all() and (out_depth[3] == view.max_depth).all()


def test_millimetre_depth_equals_metres_and_invalid_depth_reads_max_depth():
    view = ViewSpec()
    model = PinholeCamera.from_hfov(160, 120, math.radians(100))
    cameras = rig(model)
    maps = build_maps(view, cameras)
    rng = np.random.default_rng(1)
    mm = rng.integers(1, 12000, (120, 160)).astype(np.uint16)
    mm[:, :40] = 0  # no return
    metres = mm.astype(np.float32) / 1000.0
    metres[:, :40] = np.nan
    rgb = [SourceImage.from_array(np.zeros((120, 160, 3), np.uint8), "rgb8") for _ in cameras]
    _, from_mm, _ = maps.assemble(rgb, [SourceImage.from_array(mm, "16UC1") for _ in cameras])
    _, from_m, _ = maps.assemble(rgb, [SourceImage.from_array(metres, "32FC1") for _ in cameras])
    np.testing.assert_allclose(from_mm, from_m, rtol=1e-6)
    assert np.isfinite(from_m).all() and from_m.max() <= view.max_depth and from_m.min() >= 0.0
    # 32FC1's special values (REP 117): NaN, 0, negatives and +inf read max_depth, -inf reads 0
    for value, expected in ((np.nan, view.max_depth), (0.0, view.max_depth),
                            (-1.0, view.max_depth), (np.inf, view.max_depth), (-np.inf, 0.0),
                            (50.0, view.max_depth)):
        depth = [SourceImage.from_array(np.full((120, 160), value, np.float32), "32FC1")
                 for _ in cameras]
        _, out, _ = maps.assemble(rgb, depth)
        assert (out[0, 32, 32] == expected), value


def test_colour_encodings_padding_and_byte_order_read_alike():
    view = ViewSpec(num_views=4, width=16, height=16)
    model = PinholeCamera.from_hfov(40, 30, math.radians(100))
    cameras = rig(model, depth=True)
    maps = build_maps(view, cameras)
    rng = np.random.default_rng(2)
    colour = rng.integers(0, 256, (30, 40, 3), dtype=np.uint8)
    depth = rng.uniform(0.5, 5.0, (30, 40)).astype(np.float32)
    reference = maps.assemble(*images(cameras, colour, depth))
    alpha = np.concatenate([colour, np.full((30, 40, 1), 7, np.uint8)], axis=-1)
    variants = {
        "bgr8": SourceImage.from_array(colour[..., ::-1], "bgr8"),
        "rgba8": SourceImage.from_array(alpha, "rgba8"),
        "bgra8": SourceImage.from_array(np.concatenate([colour[..., ::-1], alpha[..., 3:]], -1),
                                        "bgra8"),
    }
    padded = np.zeros((30, 40 * 3 + 8), np.uint8)
    padded[:, :120] = colour.reshape(30, 120)
    variants["padded rgb8"] = SourceImage.from_buffer("rgb", "rgb8", 40, 30, 128, padded.tobytes())
    for name, image in variants.items():
        out = maps.assemble([image] * 4, [SourceImage.from_array(depth, "32FC1")] * 4)
        np.testing.assert_array_equal(out[0], reference[0], err_msg=name)
    big = SourceImage.from_buffer("depth", "32FC1", 40, 30, 160, depth.astype(">f4").tobytes(),
                                  is_bigendian=True)
    _, out_depth, _ = maps.assemble([SourceImage.from_array(colour, "rgb8")] * 4, [big] * 4)
    np.testing.assert_array_equal(out_depth, reference[1])
    grey = maps.assemble([SourceImage.from_array(colour[..., :1], "mono8")] * 4, None)[0]
    assert (grey[..., 0] == grey[..., 1]).all() and (grey[..., 1] == grey[..., 2]).all()


def test_supersampled_colour_averages_and_keeps_flat_colours():
    view = ViewSpec(num_views=4, width=16, height=16)
    model = PinholeCamera.from_hfov(480, 480, math.radians(120))
    cameras = rig(model)
    fine = build_maps(view, cameras, rgb_supersample=3)
    flat = np.full((480, 480, 3), 77, np.uint8)
    out, _, coverage = fine.assemble(*images(cameras, flat, np.ones((480, 480), np.float32)))
    assert (out == 77).all() and (coverage == 1.0).all()
    stripes = np.zeros((480, 480, 3), np.uint8)
    stripes[:, ::2] = 200  # one-pixel stripes: nearest picks 0 or 200, the mean lies between
    out, _, _ = fine.assemble(*images(cameras, stripes, np.ones((480, 480), np.float32)))
    assert 20 < out[0].mean() < 180


def test_plumb_bob_distortion_is_applied_and_folds_are_cut():
    ideal = PinholeCamera(width=640, height=480, fx=300.0, fy=300.0, cx=320.0, cy=240.0)
    barrel = PinholeCamera(width=640, height=480, fx=300.0, fy=300.0, cx=320.0, cy=240.0,
                           distortion_model="plumb_bob", distortion=(0.1, 0.0, 0.0, 0.0, 0.0))
    ray = np.array([[1.0, -0.5, 0.0]])  # 0.5 right of the axis at unit distance
    assert ideal.project(ray).cols[0] == round(300 * 0.5 + 320)
    assert barrel.project(ray).cols[0] == round(300 * 0.5 * (1 + 0.1 * 0.25) + 320)
    zero = PinholeCamera(width=640, height=480, fx=300.0, fy=300.0, cx=320.0, cy=240.0,
                         distortion_model="plumb_bob", distortion=(0.0,) * 5)
    many = np.random.default_rng(3).normal(size=(500, 3)) + [2.0, 0.0, 0.0]
    np.testing.assert_array_equal(zero.project(many).cols, ideal.project(many).cols)
    # strong barrel distortion folds back beyond some radius: those rays must not be mapped
    folding = PinholeCamera(width=640, height=480, fx=300.0, fy=300.0, cx=320.0, cy=240.0,
                            distortion_model="plumb_bob", distortion=(-0.4, 0.0, 0.0, 0.0, 0.0))
    assert folding.max_radius() == pytest.approx(math.sqrt(1 / (3 * 0.4)), abs=2e-3)  # r_d' = 0
    assert folding.project(np.array([[1.0, -0.5, 0.0]])).ok[0]
    assert not folding.project(np.array([[1.0, -3.0, 0.0]])).ok[0]  # folds back into the image
    unknown = PinholeCamera(width=64, height=48, fx=30.0, fy=30.0, cx=32.0, cy=24.0,
                            distortion_model="kannala_brandt_x", distortion=(0.1,))
    assert unknown.distortion_ignored and not barrel.distortion_ignored


def test_camera_info_is_read_with_binning_and_roi_and_rejected_when_uncalibrated():
    from types import SimpleNamespace as NS

    info = NS(width=640, height=480, k=[500.0, 0, 320.0, 0, 510.0, 240.0, 0, 0, 1],
              d=[0.0] * 5, distortion_model="plumb_bob", binning_x=2, binning_y=2,
              roi=NS(x_offset=0, y_offset=0, width=0, height=0))
    camera = PinholeCamera.from_camera_info(info)
    assert (camera.width, camera.height, camera.fx, camera.fy, camera.cx, camera.cy) == \
        (320, 240, 250.0, 255.0, 160.0, 120.0)
    info.binning_x = info.binning_y = 0
    info.roi = NS(x_offset=100, y_offset=40, width=200, height=100)
    camera = PinholeCamera.from_camera_info(info)
    assert (camera.width, camera.height, camera.cx, camera.cy) == (200, 100, 220.0, 200.0)
    for k in ([0.0] * 9, [math.nan] + [0.0] * 8, [1.0] * 4):
        with pytest.raises(AssemblerInputError):
            PinholeCamera.from_camera_info(NS(width=640, height=480, k=k, d=[],
                                              distortion_model=""))


def test_equirect_mapping_of_a_known_image():
    """Column k of a W-wide equirect image looks at azimuth (0.5 - (k + 0.5) / W) * 2 pi (CCW,
    centre column forward), row r at elevation (0.5 - (r + 0.5) / H) * pi; a sphere of range 4 m
    reads 4 cos(angle off the view axis)."""
    width, height = 512, 256
    view = ViewSpec(num_views=12, width=65, height=65)
    maps = build_maps(view, [equirect_rig((width, height), (width, height))])
    np.testing.assert_array_equal(maps.coverage, np.ones(12))
    cols = np.arange(width)
    image = np.zeros((height, width, 3), np.uint8)
    image[..., 0] = (cols & 255)[None]
    image[..., 1] = (cols >> 8)[None]
    image[..., 2] = np.arange(height)[:, None]
    rgb = [SourceImage.from_array(image, "rgb8")]
    depth = [SourceImage.from_array(np.full((height, width), 4.0, np.float32), "32FC1")]
    out_rgb, out_depth, _ = maps.assemble(rgb, depth)
    col = out_rgb[..., 0].astype(int) | (out_rgb[..., 1].astype(int) << 8)
    row = out_rgb[..., 2].astype(int)
    assert col[0, 32, 32] in (width // 2 - 1, width // 2)  # forward: the centre column
    assert col[3, 32, 32] in (width // 4 - 1, width // 4)  # view 3 looks left: a quarter in
    assert col[6, 32, 32] in (0, width - 1)  # behind: the edges
    rays = view.directions()
    azimuth = np.arctan2(rays[..., 1], rays[..., 0])
    elevation = np.arctan2(rays[..., 2], np.hypot(rays[..., 0], rays[..., 1]))
    col_azimuth = (0.5 - (col + 0.5) / width) * 2 * np.pi
    row_elevation = (0.5 - (row + 0.5) / height) * np.pi
    error = np.angle(np.exp(1j * (col_azimuth - azimuth)))
    assert np.abs(error).max() <= np.pi / width + 1e-9  # half a column
    assert np.abs(row_elevation - elevation).max() <= np.pi / (2 * height) + 1e-9
    np.testing.assert_allclose(out_depth, 4.0 / np.linalg.norm(rays, axis=-1), rtol=1e-5)


def test_malformed_images_are_clear_errors():
    with pytest.raises(AssemblerInputError, match="yuv422"):
        SourceImage.from_buffer("rgb", "yuv422", 4, 4, 8, bytes(32))
    with pytest.raises(AssemblerInputError, match="depth encoding"):
        SourceImage.from_buffer("depth", "rgb8", 4, 4, 12, bytes(48))
    with pytest.raises(AssemblerInputError, match="step"):
        SourceImage.from_buffer("rgb", "rgb8", 4, 4, 8, bytes(32))
    with pytest.raises(AssemblerInputError, match="data bytes"):
        SourceImage.from_buffer("rgb", "rgb8", 4, 4, 12, bytes(47))
    with pytest.raises(AssemblerInputError, match="empty"):
        SourceImage.from_buffer("depth", "32FC1", 0, 4, 0, b"")
    model = PinholeCamera.from_hfov(40, 30, math.radians(90))
    cameras = rig(model, yaws=(0.0,))
    maps = build_maps(ViewSpec(num_views=4, width=8, height=8), cameras)
    small = SourceImage.from_array(np.zeros((20, 40, 3), np.uint8), "rgb8")
    with pytest.raises(AssemblerInputError, match="40x20"):
        maps.assemble([small], [None])
    with pytest.raises(AssemblerInputError, match="for 1 cameras"):
        maps.assemble([small, small], [None, None])


def test_sync_pairs_within_slop_and_not_beyond():
    jumps = []
    sync = ApproximateTimeSync(3, 0.01, 5, on_jump=lambda s, back: jumps.append((s, back)))
    assert sync.add(0, 1_000_000_000, "a0") is None
    assert sync.add(1, 1_004_000_000, "b0") is None
    stamp, items = sync.add(2, 1_008_000_000, "c0")
    assert items == ["a0", "b0", "c0"] and stamp == 1_004_000_000  # the mean
    # beyond slop: no set; the late stream's next message completes one with the newer ones
    sync.add(0, 2_000_000_000, "a1")
    sync.add(1, 2_000_000_000, "b1")
    assert sync.add(2, 2_050_000_000, "c1") is None
    sync.add(0, 2_055_000_000, "a2")
    stamp, items = sync.add(1, 2_052_000_000, "b2")
    assert items == ["a2", "b2", "c1"]
    # nothing is emitted twice
    assert sync.add(2, 2_055_000_000, "c2") is None
    assert not jumps


def test_sync_recovers_from_a_clock_jump_and_takes_unstamped_streams():
    jumps = []
    sync = ApproximateTimeSync(2, 0.01, 5, on_jump=lambda s, back: jumps.append((s, back)))
    sync.add(0, 100_000_000_000, "a")
    assert sync.add(1, 100_000_000_000, "b") is not None
    sync.add(0, 101_000_000_000, "stale")
    sync.add(0, 5_000_000_000, "a'")  # the clock restarted
    assert jumps == [(0, 96.0)]
    stamp, items = sync.add(1, 5_000_000_000, "b'")
    assert items == ["a'", "b'"] and stamp == 5_000_000_000
    zero = ApproximateTimeSync(2, 0.0)
    for round_ in range(3):
        assert zero.add(0, 0, f"a{round_}") is None
        assert zero.add(1, 0, f"b{round_}") == (0, [f"a{round_}", f"b{round_}"])


def test_the_assembler_benchmark_times_the_nodes_fill(capsys):
    from difnav_policy.robot.bench_assembler import main

    assert main(["--repeats", "2", "--width", "64", "--height", "48", "--size", "16"]) == 0
    out = capsys.readouterr().out
    assert "fill nearest" in out and "ms per frame" in out
    assert main(["--repeats", "2", "--width", "64", "--height", "48", "--size", "16",
                 "--fill", "miss"]) == 0
    assert "fill miss" in capsys.readouterr().out
