# Parameters of the navigator node, with their defaults (Nav2 style):
#   ros2 run difnav_policy navigator --ros-args --params-file $(ros2 pkg prefix difnav_policy)/share/difnav_policy/config/navigator.yaml
# `checkpoint` is left out: its default is the bundled checkpoint of the installed package.
navigator:
  ros__parameters:
    device: cpu                 # torch device: cpu or cuda
    num_samples: 0              # diffusion samples per decision (the medoid is executed); 0: the checkpoint's
    seed: -1                    # sampler seed, reseeded per instruction; -1 = not seeded
    max_panorama_age: 30.0      # panoramas older than this [s] are not decided on once newer odometry is in
    max_instruction_chars: 2000 # longer instructions are rejected
    sensor_reliability: best_effort  # panorama/odom readers: best_effort matches every publisher; reliable: reliable ones only
    sensor_durability: volatile # volatile matches every publisher; transient_local: transient-local ones only
    sensor_qos: false           # true: best effort + volatile whatever the two above say (old command lines)
    decision_mode: lockstep     # lockstep: every new panorama; async: wait for arrival (navigator_robot.yaml)
    arrival_tolerance: 0.25     # async: [m] odometry this close to the waypoint counts as arrived
    arrival_timeout: 30.0       # async: [s] after this the robot counts as arrived wherever it is
    no_progress_timeout: 5.0    # async: [s] no 5 cm closer for this long counts as arrived
    idle_after_stop: true       # after a stop, wait for the next instruction
