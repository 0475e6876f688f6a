"""The observation contract: ObservationSpec and the one Panorama codec (encode/decode, poses)."""

import math
from types import SimpleNamespace

import numpy as np
import pytest

from difnav_common.observation import (
    DEFAULT_SPEC,
    DEPTH_ENCODINGS,
    RGB_ENCODINGS,
    InvalidPanoramaError,
    ObservationSpec,
    PanoramaArrays,
    decode_image,
    decode_panorama,
    encode_image,
    encode_panorama,
    fill_pose,
    pose_from_odometry,
    pose_to_tuple,
    quaternion_from_yaw,
    set_yaw,
    yaw_from_quaternion,
)

VIEWS, H, W = 4, 6, 8


def make(**fields):
    return SimpleNamespace(**fields)


def arrays(seed=0, views=VIEWS, h=H, w=W):
    rng = np.random.default_rng(seed)
    rgb = rng.integers(0, 256, (views, h, w, 3), dtype=np.uint8)
    depth = rng.uniform(0.05, 9.5, (views, h, w)).astype(np.float32)
    headings = (np.arange(views) * 2 * np.pi / views).astype(np.float32)
    return rgb, depth, headings


def encoded(rgb_encoding="rgb8", depth_encoding="32FC1", seed=0):
    rgb, depth, headings = arrays(seed)
    header = make(stamp=make(sec=3, nanosec=250), frame_id="base_link")
    msg = encode_panorama(rgb, depth, headings, math.pi / 2, 10.0, header=header,
                          make_panorama=make, make_image=make, rgb_encoding=rgb_encoding,
                          depth_encoding=depth_encoding)
    return msg, rgb, depth, headings


def raw_image(array, encoding, bigendian=False, padding=0):
    """A hand-built Image: rows of `array` (in its dtype) followed by `padding` junk bytes."""
    wire = np.ascontiguousarray(array, dtype=array.dtype.newbyteorder(">" if bigendian else "<"))
    rows = wire.reshape(array.shape[0], -1).view(np.uint8)
    junk = np.full((array.shape[0], padding), 0xAB, dtype=np.uint8)
    data = np.concatenate([rows, junk], axis=1)
    return make(height=array.shape[0], width=array.shape[1], encoding=encoding,
                is_bigendian=int(bigendian), step=data.shape[1], data=data.tobytes())


# ---------------------------------------------------------------------------------------- spec


def test_spec_defaults_are_the_simulators_and_round_trip():
    spec = ObservationSpec()
    assert (spec.num_views, spec.height, spec.width, spec.max_depth) == (12, 128, 128, 10.0)
    assert spec.hfov == pytest.approx(math.pi / 2) and spec.hfov_deg == pytest.approx(90.0)
    assert spec.rgb_encodings == tuple(RGB_ENCODINGS) and spec.depth_encodings == tuple(DEPTH_ENCODINGS)
    assert ObservationSpec.from_dict(spec.to_dict()) == spec == DEFAULT_SPEC
    custom = ObservationSpec(num_views=6, height=32, width=48, hfov=1.2, max_depth=5,
                             rgb_encodings=["rgb8"], depth_encodings="16UC1")
    assert custom.rgb_encodings == ("rgb8",) and custom.depth_encodings == ("16UC1",)
    assert ObservationSpec.from_dict(custom.to_dict()) == custom
    params = custom.simulator_parameters()
    assert params == {"width": 48, "height": 32, "num_views": 6,
                      "hfov_deg": pytest.approx(math.degrees(1.2)), "max_depth": 5.0}
    back = ObservationSpec.from_simulator_parameters(params)
    assert (back.num_views, back.hw, back.max_depth) == (6, (32, 48), 5.0)
    assert back.hfov == pytest.approx(1.2)
    assert custom.replace(width=16).hw == (32, 16)
    np.testing.assert_allclose(custom.headings(), np.arange(6) * np.pi / 3, atol=1e-6)
    assert custom.headings().dtype == np.float32


@pytest.mark.parametrize("fields, message", [
    ({"num_views": 0}, "num_views must be an integer >= 1"),
    ({"height": 2.5}, "height must be an integer"),
    ({"width": True}, "width must be an integer"),
    ({"hfov": math.pi}, "hfov must be in"),
    ({"max_depth": float("inf")}, "max_depth must be a finite number"),
    ({"rgb_encodings": ["mono8"]}, "rgb_encodings must be a non-empty subset"),
    ({"depth_encodings": []}, "depth_encodings must be a non-empty subset"),
])
def test_invalid_specs_are_refused(fields, message):
    with pytest.raises(ValueError, match=message):
        ObservationSpec(**fields)
    with pytest.raises(ValueError, match="no field"):
        ObservationSpec.from_dict({"views": 3})


def test_spec_check_lists_every_mismatch():
    msg, *_ = encoded()
    panorama = decode_panorama(msg)
    spec = ObservationSpec(num_views=VIEWS, height=H, width=W)
    assert spec.check(panorama) is panorama
    with pytest.raises(InvalidPanoramaError, match=r"4 views, expected 12; views of 8x6 \(WxH\), "
                                                   r"expected 128x128"):
        DEFAULT_SPEC.check(panorama)
    assert DEFAULT_SPEC.mismatches(panorama, resolution=False) == ["4 views, expected 12"]
    assert "max_depth 10 m, expected 5" in spec.replace(max_depth=5.0).mismatches(panorama)[0]


# ------------------------------------------------------------------------------------- codec


@pytest.mark.parametrize("rgb_encoding", sorted(RGB_ENCODINGS))
@pytest.mark.parametrize("depth_encoding", sorted(DEPTH_ENCODINGS))
def test_round_trip_of_every_encoding(rgb_encoding, depth_encoding):
    msg, rgb, depth, headings = encoded(rgb_encoding, depth_encoding)
    assert len(msg.rgb) == len(msg.depth) == VIEWS and msg.hfov == pytest.approx(math.pi / 2)
    image = msg.depth[0]
    assert image.encoding == depth_encoding and image.is_bigendian == 0 and image.header is msg.header
    assert image.step == W * (4 if depth_encoding == "32FC1" else 2)
    out = decode_panorama(msg)
    assert isinstance(out, PanoramaArrays)
    assert out.rgb.dtype == np.uint8 and out.rgb.shape == (VIEWS, H, W, 3)
    assert out.depth.dtype == np.float32 and out.depth.shape == (VIEWS, H, W)
    np.testing.assert_array_equal(out.rgb, rgb)
    if depth_encoding == "32FC1":
        np.testing.assert_array_equal(out.depth, depth)
    else:  # millimetres on the wire
        np.testing.assert_allclose(out.depth, depth, atol=0.5e-3 + 1e-6)
    np.testing.assert_array_equal(out.headings, headings)
    assert (out.hfov, out.max_depth, out.stamp_ns) == (pytest.approx(math.pi / 2), 10.0, 3_000_000_250)


def test_the_default_encoding_is_what_the_simulator_publishes():
    msg, rgb, depth, _ = encoded()
    assert [im.encoding for im in msg.rgb] == ["rgb8"] * VIEWS
    assert [im.encoding for im in msg.depth] == ["32FC1"] * VIEWS
    assert msg.rgb[1].step == W * 3 and bytes(msg.rgb[1].data) == rgb[1].tobytes()
    assert bytes(msg.depth[2].data) == depth[2].astype("<f4").tobytes()
    assert msg.headings.dtype == np.float32


def test_bgr8_is_converted_and_millimetres_become_metres():
    msg, rgb, _, _ = encoded("bgr8", "16UC1")
    np.testing.assert_array_equal(  # bgr8 on the wire: blue first
        np.frombuffer(bytes(msg.rgb[0].data), np.uint8).reshape(H, W, 3), rgb[0][..., ::-1])
    millimetres = np.array([[0, 1500, 65535]], dtype=np.uint16)
    for encoding in ("16UC1", "mono16"):
        for bigendian in (False, True):
            out = decode_image(raw_image(millimetres, encoding, bigendian), "depth")
            assert out.dtype == np.float32
            np.testing.assert_allclose(out, [[np.nan, 1.5, 65.535]], rtol=1e-6)  # 0 mm: no return
    metres = np.array([[0.25, 7.5]], dtype=np.float32)
    np.testing.assert_array_equal(decode_image(raw_image(metres, "32FC1", True), "depth"), metres)
    # encoding millimetres: rounded, non-finite -> 0, clipped to the uint16 range
    image = encode_image(np.array([[1.2344, np.nan, 70.0, -1.0]]), "16UC1", None, make)
    np.testing.assert_array_equal(np.frombuffer(bytes(image.data), "<u2"), [1234, 0, 65535, 0])
    # so a non-finite depth survives the round trip as NaN
    back = decode_image(image, "depth")
    assert np.isnan(back[0, 1]) and back[0, 0] == pytest.approx(1.234)


def test_padded_rows_are_decoded():
    rgb, depth, _ = arrays(1)
    out = decode_image(raw_image(rgb[0], "rgb8", padding=5), "rgb")
    np.testing.assert_array_equal(out, rgb[0])
    out = decode_image(raw_image(rgb[0][..., ::-1], "bgr8", padding=8), "rgb")
    np.testing.assert_array_equal(out, rgb[0])
    out = decode_image(raw_image(depth[0], "32FC1", bigendian=True, padding=3), "depth")
    np.testing.assert_array_equal(out, depth[0])
    mm = np.rint(depth[0] * 1000).astype(np.uint16)
    out = decode_image(raw_image(mm, "16UC1", padding=7), "depth")
    np.testing.assert_allclose(out, mm / 1000.0, rtol=1e-6)
    msg = make(headings=[0.0, 1.0], hfov=1.0, max_depth=10.0,
               rgb=[raw_image(rgb[0], "rgb8", padding=4), raw_image(rgb[1], "rgb8")],
               depth=[raw_image(depth[0], "32FC1", padding=2), raw_image(depth[1], "32FC1")])
    out = decode_panorama(msg)
    np.testing.assert_array_equal(out.rgb, rgb[:2])
    np.testing.assert_array_equal(out.depth, depth[:2])
    assert out.stamp_ns == 0  # no header


def test_data_of_every_container_type_is_read():
    import array

    rgb, _, _ = arrays(2)
    image = raw_image(rgb[0], "rgb8")
    for data in (image.data, bytearray(image.data), array.array("B", image.data),
                 np.frombuffer(image.data, np.uint8), list(image.data)):
        np.testing.assert_array_equal(decode_image(make(**{**vars(image), "data": data}), "rgb"), rgb[0])


def mutated(mutate):
    msg, *_ = encoded()
    msg.headings = list(msg.headings)
    mutate(msg)
    return msg


@pytest.mark.parametrize("mutate, message", [
    (lambda m: m.rgb.pop(), "4 headings but 3 rgb and 4 depth images"),
    (lambda m: setattr(m.rgb[0], "encoding", "mono8"), "rgb view 0: encoding 'mono8', expected rgb8 or bgr8"),
    (lambda m: setattr(m.depth[1], "encoding", "rgb8"), "depth view 1: encoding 'rgb8', expected 32FC1"),
    (lambda m: setattr(m.rgb[2], "data", m.rgb[2].data[:-3]),
     "rgb view 2: 141 data bytes, expected step 24 x height 6 = 144"),
    (lambda m: setattr(m.depth[3], "step", W * 2), "depth view 3: step 16 is less than a row of 8 32FC1"),
    (lambda m: setattr(m.depth[0], "step", W * 4 + 4), "depth view 0: 192 data bytes, expected step 36"),
    (lambda m: (setattr(m.rgb[1], "width", 0)), r"rgb view 1 is empty \(0x6\)"),
    (lambda m: setattr(m, "headings", []), "no views"),
    (lambda m: m.headings.__setitem__(0, float("nan")), "NaN"),
    (lambda m: setattr(m.depth[2], "height", 3) or setattr(m.depth[2], "data", m.depth[2].data[:96]),
     "panorama views differ in size: depth view 2 is 8x3, rgb view 0 is 8x6"),
])
def test_malformed_panoramas_raise_a_clear_error(mutate, message):
    msg = mutated(mutate)
    with pytest.raises(InvalidPanoramaError, match=message):
        decode_panorama(msg)


def test_a_spec_restricts_the_accepted_encodings():
    msg, *_ = encoded("bgr8", "16UC1")
    decode_panorama(msg, DEFAULT_SPEC)
    strict = ObservationSpec(rgb_encodings=("rgb8",), depth_encodings=("32FC1",))
    with pytest.raises(InvalidPanoramaError, match="rgb view 0: encoding 'bgr8', expected rgb8$"):
        decode_panorama(msg, strict)
    with pytest.raises(InvalidPanoramaError, match="depth view 0: encoding '16UC1', expected 32FC1"):
        decode_panorama(encoded("rgb8", "16UC1")[0], strict)


def test_headings_only():
    msg, _, _, headings = encoded()
    msg.rgb = msg.depth = []
    out = decode_panorama(msg, images=False)
    assert out.rgb is None and out.depth is None
    np.testing.assert_array_equal(out.headings, headings)


def test_encoding_refuses_inconsistent_arrays():
    rgb, depth, headings = arrays()
    kwargs = dict(hfov=1.0, max_depth=10.0, header=None, make_panorama=make, make_image=make)
    with pytest.raises(ValueError, match="rgb must be uint8"):
        encode_panorama(rgb.astype(np.float32), depth, headings, **kwargs)
    with pytest.raises(ValueError, match="depth shape"):
        encode_panorama(rgb, depth[:, :-1], headings, **kwargs)
    with pytest.raises(ValueError, match="3 headings for 4 views"):
        encode_panorama(rgb, depth, headings[:3], **kwargs)
    with pytest.raises(ValueError, match="depth_encoding 'rgb8'"):
        encode_panorama(rgb, depth, headings, depth_encoding="rgb8", **kwargs)
    with pytest.raises(ValueError, match="unknown image encoding 'jpeg'"):
        encode_image(rgb[0], "jpeg", None, make)


# ------------------------------------------------------------------------------------- poses


def test_yaw_and_pose_helpers():
    q = make(x=0.0, y=0.0, z=0.0, w=1.0)
    for yaw in (-3.0, -1.0, 0.0, 0.5, 2.9):
        set_yaw(q, yaw)
        assert yaw_from_quaternion(q) == pytest.approx(yaw)
        assert (q.x, q.y, q.z, q.w) == quaternion_from_yaw(yaw)
    pose = make(position=make(x=0.0, y=0.0, z=0.0), orientation=make(x=0.0, y=0.0, z=0.0, w=1.0))
    fill_pose(pose, (1, 2, 0.5, 2.9))
    assert pose_to_tuple(pose) == pytest.approx((1.0, 2.0, 0.5, 2.9))
    odom = make(pose=make(pose=pose))
    assert pose_from_odometry(odom) == pytest.approx((1.0, 2.0, 0.5, 2.9))
    pose.position.y = float("inf")
    with pytest.raises(ValueError, match="odometry pose is not finite"):
        pose_from_odometry(odom)
