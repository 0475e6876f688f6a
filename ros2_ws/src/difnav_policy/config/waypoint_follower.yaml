# Parameters of the waypoint_follower node, with their defaults (Nav2 style):
#   ros2 run difnav_policy waypoint_follower --ros-args --params-file $(ros2 pkg prefix difnav_policy)/share/difnav_policy/config/waypoint_follower.yaml
# Topics (remap with -r): waypoint_goal (PoseStamped, odometry frame), odom (Odometry), stop
# (difnav_msgs/StopDecision) -> cmd_vel (Twist: linear.x, angular.z). The law: see
# difnav_policy/robot/follower.py. Set use_sim_time:=true with a simulator's /clock.
waypoint_follower:
  ros__parameters:
    control_rate: 20.0               # control loop and /cmd_vel rate [Hz] (node clock)
    max_linear_velocity: 0.5         # largest forward speed [m/s]; never reverses
    max_angular_velocity: 1.0        # largest |angular z| [rad/s]
    max_linear_acceleration: 0.5     # largest change of linear x per second [m/s^2]
    max_angular_acceleration: 2.0    # largest change of angular z per second [rad/s^2]
    goal_tolerance: 0.25             # goal position reached within this distance [m] (Nav2's default)
    yaw_tolerance: 0.25              # goal heading reached within this error [rad] (with align_heading)
    align_heading: true              # at the goal position, turn to the goal's orientation
    linear_gain: 1.0                 # forward speed target = linear_gain * distance [1/s]
    heading_gain: 2.0                # angular speed target = heading_gain * heading error [1/s]
    rotate_in_place_angle: 0.785     # goals further off the heading than this [rad] are turned to in place
    goal_timeout: 10.0               # zero velocity after this long without a new goal [s]; 0 disables
    odom_timeout: 0.5                # zero velocity after this long without odometry [s]
    publish_zero_when_idle: true     # keep publishing zero when idle; false: once, then silent
