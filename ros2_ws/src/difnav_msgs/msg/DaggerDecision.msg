# One DAgger decision step: what the policy proposed, what the expert (oracle) labelled and what was
# executed. Recorded by dagger_expert into the episode bag; the training data is built from it.
# Positions are in the odom frame [m].

std_msgs/Header header                 # stamp: decision time; frame_id: odom
uint32 step                            # decision index within the episode, from 0
geometry_msgs/Pose agent_pose          # pose of base_link when the decision was taken
geometry_msgs/Point policy_waypoint    # the policy's waypoint goal
bool policy_stop                       # the policy's stop decision
float32 policy_predicted_distance      # the policy's distance head output [1]
bool label_valid                       # false: the oracle gave no answer (timeout, error); expert_* are meaningless
geometry_msgs/Point expert_waypoint    # the oracle's waypoint within the oracle radius
bool expert_stop                       # the oracle would stop here
float32 expert_geodesic_distance       # geodesic distance from agent_pose to the goal [m]
bool expert_executed                   # true: the expert's action was executed (probability alpha)
geometry_msgs/Point executed_waypoint  # the waypoint goal sent to the simulator
bool executed_stop                     # the executed action was a stop
