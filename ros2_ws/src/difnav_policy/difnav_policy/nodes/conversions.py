"""ROS message <-> numpy conversions for the policy nodes, with the validation the navigator needs.

The codec itself is difnav_common.observation (one home for the observation contract, shared with
the simulator and the episode bags); this module keeps the names the nodes import. Free of
rclpy (messages are duck-typed) so it is testable without a ROS graph.
"""

from difnav_common.observation import (  # noqa: F401  (re-exported for the nodes)
    InvalidPanoramaError,
    ObservationSpec,
    decode_panorama,
    pose_from_odometry,
    quaternion_from_yaw,
    set_yaw,
    yaw_from_quaternion,
)


def panorama_to_arrays(msg, spec: ObservationSpec | None = None):
    """Returns (rgb uint8 [V,H,W,3], depth float32 [V,H,W] metres, headings float32 [V], hfov).

    spec: the encodings it accepts (default: all of rgb8/bgr8, 32FC1/16UC1/mono16).
    Raises InvalidPanoramaError when views are missing, of mixed sizes or wrongly encoded.
    """
    panorama = decode_panorama(msg, spec)
    return panorama.rgb, panorama.depth, panorama.headings, panorama.hfov
