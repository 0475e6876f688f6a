"""A seeded 12-view RGB-D panorama and odometry, built identically in two processes."""

import math

import numpy as np

NUM_VIEWS, HEIGHT, WIDTH = 12, 48, 64


def observation_arrays(seed: int):
    rng = np.random.default_rng(seed)
    rgb = rng.integers(0, 256, size=(NUM_VIEWS, HEIGHT, WIDTH, 3), dtype=np.uint8)
    depth = rng.uniform(0.1, 10.0, size=(NUM_VIEWS, HEIGHT, WIDTH)).astype(np.float32)
    pose = rng.uniform(-5.0, 5.0, size=3)
    yaw = float(rng.uniform(-math.pi, math.pi))
    return rgb, depth, pose, yaw


def panorama_message(seed: int):
    from difnav_msgs.msg import Panorama
    from sensor_msgs.msg import Image

    rgb, depth, _, _ = observation_arrays(seed)
    msg = Panorama()
    msg.header.frame_id = "base_link"
    msg.hfov = math.pi / 2
    msg.max_depth = 10.0
    msg.headings = [i * 2 * math.pi / NUM_VIEWS for i in range(NUM_VIEWS)]
    for view in range(NUM_VIEWS):
        image = Image(height=HEIGHT, width=WIDTH, encoding="rgb8", step=WIDTH * 3)
        image.data = rgb[view].tobytes()
        msg.rgb.append(image)
        image = Image(height=HEIGHT, width=WIDTH, encoding="32FC1", step=WIDTH * 4)
        image.data = depth[view].tobytes()
        msg.depth.append(image)
    return msg


def odometry_message(seed: int):
    from nav_msgs.msg import Odometry

    _, _, pose, yaw = observation_arrays(seed)
    msg = Odometry()
    msg.header.frame_id = "odom"
    msg.child_frame_id = "base_link"
    msg.pose.pose.position.x, msg.pose.pose.position.y, msg.pose.pose.position.z = map(float, pose)
    msg.pose.pose.orientation.z = math.sin(yaw / 2)
    msg.pose.pose.orientation.w = math.cos(yaw / 2)
    return msg
