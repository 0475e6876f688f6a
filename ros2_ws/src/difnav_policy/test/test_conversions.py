"""Panorama and odometry messages -> policy input, with the validation the navigator relies on."""

import math
from types import SimpleNamespace

import numpy as np
import pytest

from difnav_policy.nodes.conversions import (InvalidPanoramaError, panorama_to_arrays,
                                             pose_from_odometry, set_yaw, yaw_from_quaternion)


def image(array, encoding, bigendian=False):
    data = array.astype(array.dtype.newbyteorder(">" if bigendian else "<")).tobytes()
    return SimpleNamespace(height=array.shape[0], width=array.shape[1], encoding=encoding,
                           is_bigendian=int(bigendian), step=len(data) // array.shape[0], data=data)


def panorama(views=4, h=6, w=8, rgb_encoding="rgb8", depth=None):
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 255, (views, h, w, 3), dtype=np.uint8)
    depth = rng.uniform(0, 5, (views, h, w)).astype(np.float32) if depth is None else depth
    msg = SimpleNamespace(headings=[i * 2 * math.pi / views for i in range(views)], hfov=math.pi / 2,
                          rgb=[image(v, rgb_encoding) for v in rgb],
                          depth=[image(v, "32FC1") for v in depth])
    return msg, rgb, depth


def test_round_trip_of_rgb8_and_32fc1():
    msg, rgb, depth = panorama()
    out_rgb, out_depth, headings, hfov = panorama_to_arrays(msg)
    np.testing.assert_array_equal(out_rgb, rgb)
    np.testing.assert_array_equal(out_depth, depth)
    assert headings.shape == (4,) and hfov == pytest.approx(math.pi / 2)


def test_bgr8_is_converted_and_16uc1_millimetres_become_metres():
    msg, rgb, _ = panorama()
    msg.rgb = [image(v[..., ::-1].copy(), "bgr8") for v in rgb]
    millimetres = np.full((6, 8), 1500, dtype=np.uint16)
    msg.depth = [image(millimetres, "16UC1", bigendian=True) for _ in range(4)]
    out_rgb, out_depth, _, _ = panorama_to_arrays(msg)
    np.testing.assert_array_equal(out_rgb, rgb)
    np.testing.assert_allclose(out_depth, 1.5)
    # 0 mm is a depth camera's "no return": NaN, which the depth encoders read as max_depth,
    # not an obstacle at the lens
    millimetres[2, 3] = 0
    msg.depth = [image(millimetres, "16UC1") for _ in range(4)]
    _, out_depth, _, _ = panorama_to_arrays(msg)
    assert np.isnan(out_depth[:, 2, 3]).all() and np.isfinite(np.delete(out_depth.reshape(4, -1), 2 * 8 + 3, 1)).all()


@pytest.mark.parametrize("mutate, message", [
    (lambda m: m.rgb.pop(), "headings but"),
    (lambda m: setattr(m.rgb[0], "encoding", "mono8"), "encoding 'mono8'"),
    (lambda m: setattr(m.depth[1], "encoding", "rgb8"), "encoding 'rgb8'"),
    (lambda m: setattr(m.rgb[2], "data", m.rgb[2].data[:-3]), "bytes"),
    (lambda m: setattr(m, "headings", []), "no views"),
    (lambda m: m.headings.__setitem__(0, float("nan")), "NaN"),
])
def test_malformed_panoramas_raise_a_clear_error(mutate, message):
    msg, _, _ = panorama()
    mutate(msg)
    if not msg.headings:
        msg.rgb, msg.depth = [], []
    with pytest.raises(InvalidPanoramaError, match=message):
        panorama_to_arrays(msg)


def test_views_of_different_sizes_are_refused():
    msg, _, _ = panorama()
    msg.depth[3] = image(np.zeros((3, 8), np.float32), "32FC1")
    with pytest.raises(InvalidPanoramaError, match="differ in size"):
        panorama_to_arrays(msg)


def test_yaw_round_trips_through_a_quaternion():
    q = SimpleNamespace(x=0.0, y=0.0, z=0.0, w=1.0)
    for yaw in (-3.0, -1.0, 0.0, 0.5, 2.9):
        set_yaw(q, yaw)
        assert yaw_from_quaternion(q) == pytest.approx(yaw)
    position = SimpleNamespace(x=1.0, y=2.0, z=0.5)
    odom = SimpleNamespace(pose=SimpleNamespace(pose=SimpleNamespace(position=position, orientation=q)))
    assert pose_from_odometry(odom) == pytest.approx((1.0, 2.0, 0.5, 2.9))
    position.x = float("nan")
    with pytest.raises(ValueError, match="not finite"):
        pose_from_odometry(odom)
