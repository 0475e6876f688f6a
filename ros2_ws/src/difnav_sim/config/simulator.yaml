# Parameters of the simulator node, with their defaults (Nav2 style):
#   ros2 run difnav_sim simulator --ros-args --params-file $(ros2 pkg prefix difnav_sim)/share/difnav_sim/config/simulator.yaml
# Copy the file and edit it; `ros2 param describe /simulator <name>` explains each one.
simulator:
  ros__parameters:
    dataset: ""             # R2R-CE episode file or dataset directory; "" = the default dataset
    scenes_dir: ""          # where scene meshes are; "" = next to the dataset
    split: val_seen         # split to serve
    scene: ""               # a mesh file to serve instead of a dataset (routes are generated)
    up_axis: auto           # up axis of that mesh: auto, y or z
    scene_episodes: 20      # routes generated on that mesh
    width: 128              # view width [px]
    height: 128             # view height [px]
    num_views: 12           # views per panorama
    hfov_deg: 90.0          # horizontal field of view per view [deg]
    max_depth: 10.0         # depth clip range [m]
    render_workers: 1       # renderer processes
    max_steps: 75           # decisions per episode (DifNav's limit)
    max_step_length: 0.75   # waypoint goals farther than this [m] are clipped
    seed: 0
    frame_id: odom          # frame of odometry and accepted goals
    auto_start: true        # start the first episode without a /start_episode call
    auto_advance: false     # start the next episode when one ends
    republish_period: 1.0   # lock-step: re-publish the current observation (same stamp) this often while waiting for a goal; 0: never
    mode: lockstep          # lockstep: /panorama per /waypoint_goal; robot: cmd_vel -> /clock, odom, cameras (simulator_robot.yaml)
    free_episodes: true     # an instruction other than the episode's own (a user's) gets a free episode: no goal, not scored
