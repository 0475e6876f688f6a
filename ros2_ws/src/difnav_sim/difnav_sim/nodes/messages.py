"""numpy/core objects -> rclpy messages for the simulator node (duck-typed message classes).

The Panorama codec and the pose helpers live in difnav_common.observation (one home for the
observation contract); this module adapts rclpy's message classes to its factories.
"""

import array

import numpy as np

from difnav_common.observation import (  # noqa: F401  (fill_pose, the yaw helpers: for the node)
    encode_image,
    encode_panorama,
    fill_pose,
    quaternion_from_yaw,
    yaw_from_quaternion,
)


def point(point_cls, xyz):
    x, y, z = (float(v) for v in xyz)
    return point_cls(x=x, y=y, z=z)


def image_factory(image_cls):
    """make_image for the codec: an rclpy Image whose data is an array.array('B') (rclpy's own
    storage of uint8[]; assigning it skips the per-byte check that bytes would get)."""
    def make_image(data, **fields):
        msg = image_cls(**fields)
        buffer = array.array("B")
        buffer.frombytes(np.ascontiguousarray(data, dtype=np.uint8))
        msg.data = buffer
        return msg
    return make_image


def panorama_factory(panorama_cls):
    """make_panorama for the codec: rclpy's float32[] field takes the headings as floats."""
    def make_panorama(headings, **fields):
        return panorama_cls(headings=[float(h) for h in headings], **fields)
    return make_panorama


def image(image_cls, array_: np.ndarray, encoding: str, header):
    """One view as an rclpy sensor_msgs/Image (see difnav_common.observation.encode_image)."""
    return encode_image(array_, encoding, header, image_factory(image_cls))


def panorama(panorama_cls, image_cls, frame, header):
    """PanoramaFrame (rgb [V,H,W,3] uint8, depth [V,H,W] float32, headings) -> Panorama
    (rgb8 and 32FC1 views, every one with the panorama's header)."""
    return encode_panorama(frame.rgb, frame.depth, frame.headings, frame.hfov, frame.max_depth,
                           header=header, make_panorama=panorama_factory(panorama_cls),
                           make_image=image_factory(image_cls))
