# panorama_assembler for a robot with one forward RGB-D camera: before each decision the robot
# turns once in place (cmd_vel) and each of the 12 views is taken from the frame that looked
# closest to its heading, by odometry yaw. Values are the node's defaults but `mode`:
#   ros2 run difnav_policy panorama_assembler --ros-args --params-file $(ros2 pkg prefix difnav_policy)/share/difnav_policy/config/panorama_rotate.yaml
# Also reads /odom, /instruction, /waypoint_goal and /stop, and publishes /cmd_vel while turning;
# run waypoint_follower with publish_zero_when_idle:=false beside it. A turn at 1 rad/s takes
# about 7 s per decision (settling included).
panorama_assembler:
  ros__parameters:
    mode: rotate
    num_views: 12                 # the checkpoint's views
    hfov_deg: 90.0                # the checkpoint's field of view [deg]
    width: 64                     # the checkpoint's view size [px]
    height: 64
    max_depth: 10.0               # depth clip [m]
    slop: 0.05                    # colour and depth of one frame: stamps within this [s]
    queue_size: 10
    projection_distance: 3.0
    rgb_supersample: 1
    fill: nearest                 # uncovered pixels: nearest (the nearest covered pixel of the view) or miss (rgb 0, depth max_depth)
    frame_id: base_link
    rotate:
      angular_velocity: 1.0       # [rad/s] turning speed, counter-clockwise
      tolerance: 0.25             # [m] a waypoint counts as reached this close (the navigator's)
      stall_time: 3.0             # [s] after a waypoint: arrived wherever the robot is, once still
      settle_time: 0.5            # [s] standing still before the turn
    cameras: [front]
    front:
      rgb_topic: /camera_front/color/image_raw
      rgb_info_topic: /camera_front/color/camera_info
      depth_topic: /camera_front/depth/image_rect_raw       # empty: a colour-only camera
      depth_info_topic: /camera_front/depth/camera_info     # empty: depth registered to colour
      x: 0.0                      # position on base_link [m]
      y: 0.0
      z: 0.0
      yaw_deg: 0.0                # optical axis, CCW from base_link +x
      pitch_deg: 0.0              # positive looks down
      roll_deg: 0.0
      hfov_deg: 0.0               # > 0: an ideal camera of this HFOV until a valid CameraInfo arrives
