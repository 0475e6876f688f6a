# Parameters of the navigator node, with their defaults (Nav2 style):
#   ros2 run difnav_policy navigator --ros-args --params-file $(ros2 pkg prefix difnav_policy)/share/difnav_policy/config/navigator.yaml
# `checkpoint` is left out: its default is the bundled checkpoint of the installed package.
navigator:
  ros__parameters:
    device: cpu                 # torch device: cpu or cuda
    num_samples: 0              # diffusion samples per decision (the medoid is executed); 0: the checkpoint's
    seed: -1                    # sampler seed, reseeded per instruction; -1 = not seeded
    max_panorama_age: 30.0      # panoramas older than this [s] are not decided on
    max_instruction_chars: 2000 # longer instructions are rejected
    sensor_qos: false           # best-effort, volatile subscriptions for a robot's camera and odometry
    idle_after_stop: true       # after a stop, wait for the next instruction
