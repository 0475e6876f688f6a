"""The simulator's rclpy message factories (difnav_sim.nodes.messages) with the shared codec
(difnav_common.observation): a panorama survives serialisation unchanged."""

from types import SimpleNamespace

import numpy as np
import pytest

from difnav_common.observation import decode_panorama


def arrays(views, height=4, width=5):
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 256, (views, height, width, 3), dtype=np.uint8)
    depth = rng.uniform(0.1, 9.0, (views, height, width)).astype(np.float32)
    headings = (np.arange(views) * 2 * np.pi / views).astype(np.float32)
    return rgb, depth, headings


def test_rclpy_messages_round_trip():
    pytest.importorskip("rclpy")
    msgs = pytest.importorskip("difnav_msgs.msg")
    from rclpy.serialization import deserialize_message, serialize_message
    from sensor_msgs.msg import Image
    from std_msgs.msg import Header

    from difnav_sim.nodes import messages

    rgb, depth, headings = arrays(3)
    frame = SimpleNamespace(rgb=rgb, depth=depth, headings=headings, hfov=1.5, max_depth=10.0)
    msg = messages.panorama(msgs.Panorama, Image, frame, Header(frame_id="base_link"))
    back = deserialize_message(serialize_message(msg), msgs.Panorama)
    for m in (msg, back):
        out = decode_panorama(m)
        np.testing.assert_array_equal(out.rgb, rgb)
        np.testing.assert_array_equal(out.depth, depth)
        np.testing.assert_array_equal(out.headings, headings)
    assert back.rgb[0].header.frame_id == "base_link" and back.depth[0].encoding == "32FC1"
