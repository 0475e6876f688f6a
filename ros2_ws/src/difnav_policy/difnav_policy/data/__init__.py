"""Training data of DifNav: episode bags (rosbag2), their records, training samples, feature cache."""
