# The simulator in robot mode: a robot's continuous streams in simulated time instead of
# lock-step panoramas. All values are the node's defaults but `mode`:
#   ros2 run difnav_sim simulator --ros-args --params-file $(ros2 pkg prefix difnav_sim)/share/difnav_sim/config/simulator_robot.yaml
# In:  cmd_vel (geometry_msgs/Twist: linear.x, angular.z), /stop, /instruction, /start_episode.
# Out: /clock (every physics step: run the other nodes with use_sim_time:=true), odom (50 Hz),
#      per camera rgb8 + 32FC1 depth Images and CameraInfo (10 Hz) on the topics of
#      difnav_policy's config/panorama_four_cameras.yaml, /episode, /episode_result.
# The stack on top: panorama_assembler (cameras -> /panorama), navigator, waypoint_follower
# (/waypoint_goal -> cmd_vel), each with use_sim_time:=true. /waypoint_goal is only counted here
# (decisions, max_steps), never executed. Episodes end on /stop, after max_steps decisions or
# after max_episode_time of simulated time (end_reason max_time) and are scored as in lock-step.
# Rigs: cameras (below), rotate (one forward camera: `cameras` defaults to [front]) or equirect
# (one 360 camera, parameters equirect.rgb_topic, .depth_topic, .width 256, .height 128, pose as
# below; topics of panorama_equirect.yaml). Camera z is measured from camera_height above the
# floor. Coverage: four 160x120 cameras of 90 deg HFOV see 74 deg vertically, so about 0.77 of
# each 90 deg view of the policy (the panorama_assembler logs it); hfov_deg 125 covers it all.
simulator:
  ros__parameters:
    mode: robot                   # lockstep (the default) or robot
    dataset: ""                   # R2R-CE episode file or dataset directory; "" = the default dataset
    split: val_seen
    max_steps: 75                 # decisions (waypoint goals seen) per episode
    max_depth: 10.0               # depth clip [m]; rays that hit nothing read this
    seed: 0
    frame_id: odom                # odometry frame
    auto_start: true              # robot mode: the first episode starts at once
    auto_advance: false
    free_episodes: true
    physics_step: 0.02            # simulated seconds per tick: cmd_vel integrated, /clock published
    odom_rate: 50.0               # [Hz of simulated time]
    camera_rate: 10.0             # [Hz of simulated time]
    real_time_factor: 1.0         # simulated time at most this x real time; <= 0: unlimited
    cmd_vel_timeout: 0.5          # [s] without cmd_vel -> zero velocity
    max_linear_velocity: 1.0      # [m/s] |linear.x| is clipped to this
    max_angular_velocity: 2.0     # [rad/s] |angular.z| is clipped to this
    camera_height: 1.25           # rig reference above the floor [m] (the lock-step camera's)
    trajectory_spacing: 0.25      # [m] between recorded trajectory points (scoring)
    collision_gap: 0.5            # [s] contacts closer than this are one collision
    max_episode_time: 0.0         # [s of simulated time]; 0 = max_steps x 4 s
    rig: cameras                  # cameras, rotate or equirect
    cameras: [front, left, back, right]
    front:
      rgb_topic: /camera_front/color/image_raw
      rgb_info_topic: /camera_front/color/camera_info
      depth_topic: /camera_front/depth/image_rect_raw       # z-depth, registered to colour
      depth_info_topic: /camera_front/depth/camera_info
      width: 160                  # [px]
      height: 120
      hfov_deg: 90.0              # square pixels, centred principal point, no distortion
      x: 0.0                      # position on base_link [m]
      y: 0.0
      z: 0.0                      # above camera_height
      yaw_deg: 0.0                # optical axis, CCW from base_link +x
      pitch_deg: 0.0              # positive looks down
      roll_deg: 0.0
    left:
      rgb_topic: /camera_left/color/image_raw
      rgb_info_topic: /camera_left/color/camera_info
      depth_topic: /camera_left/depth/image_rect_raw       # z-depth, registered to colour
      depth_info_topic: /camera_left/depth/camera_info
      width: 160                  # [px]
      height: 120
      hfov_deg: 90.0              # square pixels, centred principal point, no distortion
      x: 0.0                      # position on base_link [m]
      y: 0.0
      z: 0.0                      # above camera_height
      yaw_deg: 90.0               # optical axis, CCW from base_link +x
      pitch_deg: 0.0              # positive looks down
      roll_deg: 0.0
    back:
      rgb_topic: /camera_back/color/image_raw
      rgb_info_topic: /camera_back/color/camera_info
      depth_topic: /camera_back/depth/image_rect_raw       # z-depth, registered to colour
      depth_info_topic: /camera_back/depth/camera_info
      width: 160                  # [px]
      height: 120
      hfov_deg: 90.0              # square pixels, centred principal point, no distortion
      x: 0.0                      # position on base_link [m]
      y: 0.0
      z: 0.0                      # above camera_height
      yaw_deg: 180.0              # optical axis, CCW from base_link +x
      pitch_deg: 0.0              # positive looks down
      roll_deg: 0.0
    right:
      rgb_topic: /camera_right/color/image_raw
      rgb_info_topic: /camera_right/color/camera_info
      depth_topic: /camera_right/depth/image_rect_raw       # z-depth, registered to colour
      depth_info_topic: /camera_right/depth/camera_info
      width: 160                  # [px]
      height: 120
      hfov_deg: 90.0              # square pixels, centred principal point, no distortion
      x: 0.0                      # position on base_link [m]
      y: 0.0
      z: 0.0                      # above camera_height
      yaw_deg: 270.0              # optical axis, CCW from base_link +x
      pitch_deg: 0.0              # positive looks down
      roll_deg: 0.0
