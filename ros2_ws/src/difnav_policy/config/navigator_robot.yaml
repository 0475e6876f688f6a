# The navigator on a robot (asynchronous decisions), with waypoint_follower or Nav2 executing:
#   ros2 run difnav_policy navigator --ros-args --params-file $(ros2 pkg prefix difnav_policy)/share/difnav_policy/config/navigator_robot.yaml
# With Nav2, remap the waypoint to its bt_navigator: add `-r waypoint_goal:=goal_pose`.
# Panoramas come from the robot's cameras through panorama_assembler (panorama_four_cameras.yaml,
# panorama_equirect.yaml); odometry from its odometry source (remap `odom:=/your/odom`).
navigator:
  ros__parameters:
    device: cpu                 # torch device: cpu or cuda
    num_samples: 0              # diffusion samples per decision (the medoid is executed); 0: the checkpoint's
    seed: -1                    # sampler seed, reseeded per instruction; -1 = not seeded
    decision_mode: async        # after a waypoint, wait for arrival, then decide on the first panorama after it
    arrival_tolerance: 0.25     # [m] odometry this close to the waypoint counts as arrived (Nav2's goal checker)
    arrival_timeout: 30.0       # [s] after this the robot counts as arrived wherever it is
    no_progress_timeout: 5.0    # [s] no 5 cm closer for this long counts as arrived (blocked)
    max_panorama_age: 2.0       # [s] a camera stream older than this (odometry newer) is not decided on
    max_instruction_chars: 2000 # longer instructions are rejected
    sensor_reliability: best_effort  # matches reliable and best-effort camera/odometry publishers
    sensor_durability: volatile # matches volatile and transient-local publishers
    idle_after_stop: true       # after a stop, wait for the next instruction
