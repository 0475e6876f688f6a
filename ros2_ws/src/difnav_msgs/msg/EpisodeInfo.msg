# One navigation episode, in the R2R-CE sense. Positions are in the odom frame, which is the scene's
# world frame (z up, metres).

std_msgs/Header header                 # stamp: episode start; frame_id: odom
string episode_id                      # R2R-CE episode_id (as a string)
string trajectory_id                   # R2R-CE trajectory_id: routes shared by several instructions
string scene_id                        # scene the episode takes place in
string scene_category                  # open_area, narrow_space, stairs, or empty for user scenes
string split                           # dataset split the episode comes from (train, val_seen, val_unseen...)
string instruction                     # natural-language instruction
geometry_msgs/Pose start               # start pose of base_link [m, quaternion]
geometry_msgs/Point goal               # goal position [m]
float32 success_radius                 # success when the agent stops within this distance of the goal [m]
float32 geodesic_distance              # shortest navigable distance from start to goal [m]
geometry_msgs/Point[] reference_path   # expert path from start to goal, about 0.25 m apart [m]
uint32 max_steps                       # decisions allowed before the episode ends without a stop
