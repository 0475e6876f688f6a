# Parameters of the dagger_expert node, with their defaults (Nav2 style):
#   ros2 run difnav_policy dagger_expert --ros-args --params-file $(ros2 pkg prefix difnav_policy)/share/difnav_policy/config/dagger_expert.yaml
# `bag_dir` is left out: its default is $DIFNAV_DATA_DIR/bags (else ~/.cache/difnav/bags).
dagger_expert:
  ros__parameters:
    alpha: 1.0            # probability that the expert's waypoint is executed (1 = pure expert)
    oracle_radius: 0.5    # radius [m] of the expert waypoint asked of the simulator
    oracle_timeout: 5.0   # seconds to wait for /oracle_waypoint before the label is marked missing
    storage: mcap         # rosbag2 storage: mcap or sqlite3
    seed: 0               # seed of the alpha draws
    expert_only: false    # act on every panorama without a navigator (needs alpha 1)
    watchdog: 30.0        # seconds without a panorama after a goal before the bag is closed
