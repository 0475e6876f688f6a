# panorama_assembler with four pinhole RGB-D cameras at yaw 0, 90, 180, 270 deg (e.g. 640x480
# with 90-100 deg HFOV; the intrinsics come from each CameraInfo), all values the node's defaults:
#   ros2 run difnav_policy panorama_assembler --ros-args --params-file $(ros2 pkg prefix difnav_policy)/share/difnav_policy/config/panorama_four_cameras.yaml
# Edit the topics and poses to your rig; every topic can also be remapped (-r FROM:=TO).
# Coverage: a 640x480 camera of 90-100 deg HFOV sees about 74-84 deg vertically, less than the
# policy's square 90 deg views, so their top and bottom bands stay uncovered (about 0.77 of each
# view is covered at 90 deg HFOV, 0.90 at 100 deg, 1.0 needs about 125 deg; the node logs the
# figure and publishes it on ~/coverage). Uncovered pixels copy the nearest covered pixel of
# their view (fill: nearest); fill: miss reads them as rgb 0 and depth max_depth, as a ray that
# hits nothing does in the simulator, which the policy takes for open space.
panorama_assembler:
  ros__parameters:
    mode: cameras                 # cameras: N pinhole cameras; equirect: one 360 camera
    num_views: 12                 # the checkpoint's views, headings i * 360 / num_views deg CCW from +x
    hfov_deg: 90.0                # the checkpoint's field of view [deg]
    width: 64                     # the checkpoint's view size [px]
    height: 64
    max_depth: 10.0               # depth clip [m]; uncovered pixels and invalid depth read as this
    slop: 0.05                    # the stamps of one synchronised set span at most this [s]
    queue_size: 10                # images kept per stream while waiting for a match
    projection_distance: 3.0      # camera offsets: rays matched at this distance [m]; 0 = infinity
    rgb_supersample: 1            # colour samples per pixel and axis (1 = nearest neighbour)
    fill: nearest                 # uncovered pixels: nearest (the nearest covered pixel of the view) or miss (rgb 0, depth max_depth)
    frame_id: base_link
    cameras: [front, left, back, right]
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
    left:
      rgb_topic: /camera_left/color/image_raw
      rgb_info_topic: /camera_left/color/camera_info
      depth_topic: /camera_left/depth/image_rect_raw       # empty: a colour-only camera
      depth_info_topic: /camera_left/depth/camera_info     # empty: depth registered to colour
      x: 0.0                      # position on base_link [m]
      y: 0.0
      z: 0.0
      yaw_deg: 90.0                # optical axis, CCW from base_link +x
      pitch_deg: 0.0              # positive looks down
      roll_deg: 0.0
      hfov_deg: 0.0               # > 0: an ideal camera of this HFOV until a valid CameraInfo arrives
    back:
      rgb_topic: /camera_back/color/image_raw
      rgb_info_topic: /camera_back/color/camera_info
      depth_topic: /camera_back/depth/image_rect_raw       # empty: a colour-only camera
      depth_info_topic: /camera_back/depth/camera_info     # empty: depth registered to colour
      x: 0.0                      # position on base_link [m]
      y: 0.0
      z: 0.0
      yaw_deg: 180.0                # optical axis, CCW from base_link +x
      pitch_deg: 0.0              # positive looks down
      roll_deg: 0.0
      hfov_deg: 0.0               # > 0: an ideal camera of this HFOV until a valid CameraInfo arrives
    right:
      rgb_topic: /camera_right/color/image_raw
      rgb_info_topic: /camera_right/color/camera_info
      depth_topic: /camera_right/depth/image_rect_raw       # empty: a colour-only camera
      depth_info_topic: /camera_right/depth/camera_info     # empty: depth registered to colour
      x: 0.0                      # position on base_link [m]
      y: 0.0
      z: 0.0
      yaw_deg: 270.0                # optical axis, CCW from base_link +x
      pitch_deg: 0.0              # positive looks down
      roll_deg: 0.0
      hfov_deg: 0.0               # > 0: an ideal camera of this HFOV until a valid CameraInfo arrives
