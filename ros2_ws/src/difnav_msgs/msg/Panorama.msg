# A panoramic RGB-D observation: N views around the agent's vertical axis, captured at one instant.
# Frames follow REP 103 (x forward, y left, z up); angles are radians, counter-clockwise positive.

std_msgs/Header header       # stamp: capture time; frame_id: the agent body frame (base_link)
float32 hfov                 # horizontal field of view of every view [rad]
float32 max_depth            # depth beyond this range reads as max_depth [m]
float32[] headings           # heading of each view's optical axis relative to base_link +x [rad], one per view
sensor_msgs/Image[] rgb      # one rgb8 image per view, in the order of headings
sensor_msgs/Image[] depth    # one 32FC1 image per view, distance along the view axis [m], same order and size as rgb
