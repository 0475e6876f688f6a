# panorama_assembler with one equirectangular 360 RGB-D camera (360 x 180 deg; the centre column
# looks along the camera's +x, right in the image is to its right, row 0 straight up; depth
# values are ranges, the distance from the camera centre). All values are the node's defaults
# but `mode`:
#   ros2 run difnav_policy panorama_assembler --ros-args --params-file $(ros2 pkg prefix difnav_policy)/share/difnav_policy/config/panorama_equirect.yaml
# No CameraInfo is needed; coverage is 1.0. Topics can also be remapped (-r FROM:=TO).
panorama_assembler:
  ros__parameters:
    mode: equirect
    num_views: 12                 # the checkpoint's views, headings i * 360 / num_views deg CCW from +x
    hfov_deg: 90.0                # the checkpoint's field of view [deg]
    width: 64                     # the checkpoint's view size [px]
    height: 64
    max_depth: 10.0               # depth clip [m]; invalid depth reads as this
    slop: 0.05                    # colour and depth stamps of one frame differ by at most this [s]
    queue_size: 10
    projection_distance: 3.0      # only matters when the camera sits off base_link's vertical axis
    rgb_supersample: 1            # colour samples per pixel and axis (1 = nearest neighbour)
    fill: nearest                 # uncovered pixels: nearest (the nearest covered pixel of the view) or miss (rgb 0, depth max_depth)
    frame_id: base_link
    equirect:
      rgb_topic: /camera_360/image_raw
      depth_topic: /camera_360/depth/image_raw   # empty: colour only (depth then reads max_depth)
      x: 0.0                      # position on base_link [m]
      y: 0.0
      z: 0.0
      yaw_deg: 0.0                # heading of the image's centre column, CCW from base_link +x
      pitch_deg: 0.0
      roll_deg: 0.0
