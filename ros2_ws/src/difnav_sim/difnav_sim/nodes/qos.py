"""QoS profiles of the DifNav streams, chosen per stream: the one home for the simulator and
the policy nodes (difnav_policy.nodes.qos re-exports them)."""

from rclpy.qos import (QoSDurabilityPolicy, QoSHistoryPolicy, QoSProfile, QoSReliabilityPolicy,
                       qos_profile_sensor_data)

# Panoramas and odometry: keep only the newest (a stale one is dropped, never queued). Reliable
# and transient local by default because the simulator is lock-step: it publishes one panorama
# and one odometry per executed goal, and a reader that matches a moment late (a navigator
# started after the episode began) must still get both or the episode stalls.
# Robots' cameras and odometry (volatile, often best effort) are matched with the `sensor_qos`
# parameter: a best-effort volatile reader also matches the simulator's publishers.
PANORAMA_QOS = QoSProfile(depth=1, history=QoSHistoryPolicy.KEEP_LAST,
                          reliability=QoSReliabilityPolicy.RELIABLE,
                          durability=QoSDurabilityPolicy.TRANSIENT_LOCAL)
PANORAMA_SENSOR_QOS = qos_profile_sensor_data
ODOM_QOS = QoSProfile(depth=1, history=QoSHistoryPolicy.KEEP_LAST,
                      reliability=QoSReliabilityPolicy.RELIABLE,
                      durability=QoSDurabilityPolicy.TRANSIENT_LOCAL)
ODOM_SENSOR_QOS = qos_profile_sensor_data
COMMAND_QOS = QoSProfile(depth=10, reliability=QoSReliabilityPolicy.RELIABLE)
EPISODE_QOS = QoSProfile(depth=1, reliability=QoSReliabilityPolicy.RELIABLE,
                         durability=QoSDurabilityPolicy.TRANSIENT_LOCAL)
