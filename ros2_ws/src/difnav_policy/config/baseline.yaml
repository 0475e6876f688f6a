# Parameters of the baseline node, with their defaults (Nav2 style):
#   ros2 run difnav_policy baseline --ros-args --params-file $(ros2 pkg prefix difnav_policy)/share/difnav_policy/config/baseline.yaml -p kind:=random
baseline:
  ros__parameters:
    kind: ""                  # oracle, random or forward (required)
    waypoint_spacing: 0.5     # waypoint distance [m]
    stop_probability: 0.0333333333  # per-decision stop probability of the random baseline (1/30)
    stop_after: 20            # forward: moves before it stops
    seed: 0                   # random: seed of the draws
    oracle_timeout: 5.0       # oracle: seconds to wait for /oracle_waypoint before asking again
    max_panorama_age: 30.0    # panoramas older than this [s] are not decided on
    sensor_reliability: best_effort  # panorama/odom readers: best_effort matches every publisher
    sensor_durability: volatile     # volatile matches every publisher
    sensor_qos: false         # true: best effort + volatile whatever the two above say
