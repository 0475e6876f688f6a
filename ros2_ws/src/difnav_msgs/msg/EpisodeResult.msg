# Metrics of one finished episode, as VLN-CE defines them. Published by the simulator at each episode end.

std_msgs/Header header                 # stamp: episode end; frame_id: odom
string episode_id                      # R2R-CE episode_id
string scene_id                        # scene of the episode
string scene_category                  # open_area, narrow_space, stairs, or empty
string end_reason                      # stop, max_steps, new_episode or shutdown
bool success                           # SR: stopped within success_radius of the goal (geodesic distance)
bool oracle_success                    # OSR: was ever within success_radius of the goal
float32 trajectory_length              # TL: sum of Euclidean step lengths of the executed path [m]
float32 navigation_error               # NE: geodesic distance from the final position to the goal [m]
float32 spl                            # SPL: success weighted by geodesic_distance / max(geodesic_distance, TL) [1]
float32 ndtw                           # nDTW against the reference path [1]
float32 sdtw                           # SDTW: success * nDTW [1]
uint32 collisions                      # contacts with the scene during the episode
uint32 steps                           # decisions executed
uint32 rejected_goals                  # waypoint goals rejected (NaN, unknown frame...)
uint32 clipped_goals                   # waypoint goals shortened to the maximum step length
geometry_msgs/Point[] trajectory       # positions of base_link after each decision, start included [m]
