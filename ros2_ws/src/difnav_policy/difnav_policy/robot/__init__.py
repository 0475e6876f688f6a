"""Robot-side cores in plain Python, without rclpy and without difnav_sim (a robot installs
difnav_msgs, difnav_common and difnav_policy only); their nodes are in difnav_policy.nodes."""
