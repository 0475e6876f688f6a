# The navigator's stop decision for one decision step.

std_msgs/Header header       # stamp: time of the decision; frame_id: odom
bool stop                    # true: the agent declares it has reached the goal and the episode ends
float32 predicted_distance   # distance head output: normalised distance to the goal (distance stop) or stop probability (classification stop) [1]
float32 threshold            # stop when predicted_distance falls below this value [1]
