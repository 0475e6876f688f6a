"""ROS message <-> numpy conversions for the policy nodes, with the validation the navigator needs.

Kept free of rclpy (messages are duck-typed) so it is testable without a ROS graph.
"""

import math

import numpy as np


class InvalidPanoramaError(ValueError):
    """A Panorama message that cannot be turned into the policy's input."""


def _image_array(image, what: str, index: int) -> np.ndarray:
    if image.height == 0 or image.width == 0:
        raise InvalidPanoramaError(f"{what} view {index} is empty ({image.width}x{image.height})")
    if what == "rgb":
        encodings = {"rgb8": (np.uint8, 3), "bgr8": (np.uint8, 3)}
    else:
        encodings = {"32FC1": (np.float32, 1), "16UC1": (np.uint16, 1), "mono16": (np.uint16, 1)}
    if image.encoding not in encodings:
        raise InvalidPanoramaError(
            f"{what} view {index} has encoding '{image.encoding}'; expected "
            f"{'rgb8 or bgr8' if what == 'rgb' else '32FC1 (metres) or 16UC1 (millimetres)'}")
    dtype, channels = encodings[image.encoding]
    row_bytes = image.width * channels * np.dtype(dtype).itemsize
    if image.step < row_bytes or len(image.data) != image.step * image.height:
        raise InvalidPanoramaError(
            f"{what} view {index}: {len(image.data)} bytes for {image.width}x{image.height} "
            f"{image.encoding} with step {image.step}")
    rows = np.frombuffer(bytes(image.data), dtype=np.uint8).reshape(image.height, image.step)
    wire = np.dtype(dtype).newbyteorder(">" if image.is_bigendian else "<")
    array = rows[:, :row_bytes].copy().view(wire).astype(dtype)
    array = array.reshape(image.height, image.width, channels) if channels > 1 else array.reshape(
        image.height, image.width)
    if image.encoding == "bgr8":
        array = array[..., ::-1]
    if image.encoding in ("16UC1", "mono16"):
        array = array.astype(np.float32) / 1000.0
    return array


def panorama_to_arrays(msg):
    """Returns (rgb uint8 [V,H,W,3], depth float32 [V,H,W] metres, headings float32 [V], hfov).

    Raises InvalidPanoramaError when views are missing, of mixed sizes or wrongly encoded.
    """
    views = len(msg.headings)
    if views == 0:
        raise InvalidPanoramaError("panorama has no views (empty headings)")
    if len(msg.rgb) != views or len(msg.depth) != views:
        raise InvalidPanoramaError(
            f"panorama has {views} headings but {len(msg.rgb)} rgb and {len(msg.depth)} depth images")
    rgb = [_image_array(image, "rgb", i) for i, image in enumerate(msg.rgb)]
    depth = [_image_array(image, "depth", i) for i, image in enumerate(msg.depth)]
    shapes = {a.shape[:2] for a in rgb + depth}
    if len(shapes) != 1:
        raise InvalidPanoramaError(f"panorama views differ in size: {sorted(shapes)}")
    headings = np.asarray(msg.headings, dtype=np.float32)
    if not np.all(np.isfinite(headings)):
        raise InvalidPanoramaError("panorama headings contain NaN or inf")
    return np.stack(rgb), np.stack(depth).astype(np.float32, copy=False), headings, float(msg.hfov)


def yaw_from_quaternion(q) -> float:
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def pose_from_odometry(msg):
    """(x, y, z, yaw) of base_link in the odometry frame."""
    p, q = msg.pose.pose.position, msg.pose.pose.orientation
    pose = (p.x, p.y, p.z, yaw_from_quaternion(q))
    if not all(math.isfinite(v) for v in pose):
        raise ValueError(f"odometry pose is not finite: {pose}")
    return pose


def set_yaw(orientation, yaw: float) -> None:
    orientation.x = orientation.y = 0.0
    orientation.z = math.sin(yaw / 2.0)
    orientation.w = math.cos(yaw / 2.0)
