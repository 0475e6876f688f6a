"""numpy/core objects -> ROS messages for the simulator node (duck-typed message classes)."""

import math

import numpy as np


def quaternion_from_yaw(yaw: float):
    return 0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0)


def yaw_from_quaternion(q) -> float:
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def fill_pose(pose_msg, pose):
    """pose = (x, y, z, yaw) -> geometry_msgs/Pose."""
    x, y, z, yaw = (float(v) for v in pose)
    pose_msg.position.x, pose_msg.position.y, pose_msg.position.z = x, y, z
    (pose_msg.orientation.x, pose_msg.orientation.y, pose_msg.orientation.z,
     pose_msg.orientation.w) = quaternion_from_yaw(yaw)
    return pose_msg


def point(point_cls, xyz):
    x, y, z = (float(v) for v in xyz)
    return point_cls(x=x, y=y, z=z)


def image(image_cls, array: np.ndarray, encoding: str, header):
    msg = image_cls()
    msg.header = header
    msg.height, msg.width = int(array.shape[0]), int(array.shape[1])
    msg.encoding = encoding
    msg.is_bigendian = 0
    array = np.ascontiguousarray(array)
    msg.step = int(array.strides[0])
    msg.data = array.tobytes()
    return msg


def panorama(panorama_cls, image_cls, frame, header):
    """PanoramaFrame (rgb [V,H,W,3] uint8, depth [V,H,W] float32, headings) -> Panorama."""
    msg = panorama_cls()
    msg.header = header
    msg.hfov = float(frame.hfov)
    msg.max_depth = float(frame.max_depth)
    msg.headings = [float(h) for h in frame.headings]
    msg.rgb = [image(image_cls, view, "rgb8", header) for view in frame.rgb]
    msg.depth = [image(image_cls, view.astype(np.float32, copy=False), "32FC1", header)
                 for view in frame.depth]
    return msg
