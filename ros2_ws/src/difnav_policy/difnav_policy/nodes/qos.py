"""QoS profiles of the DifNav streams, chosen per stream (shared by the policy nodes)."""

from rclpy.qos import (QoSDurabilityPolicy, QoSHistoryPolicy, QoSProfile, QoSReliabilityPolicy,
                       qos_profile_sensor_data)

# Panoramas: keep only the newest (a stale one is dropped, never queued). Reliable and transient
# local by default because the simulator is lock-step: it publishes one panorama per executed
# goal, and a reader that matches a moment late must still get it or the episode stalls.
# Robots' cameras (volatile, often best effort) are matched with the `sensor_qos` parameter.
PANORAMA_QOS = QoSProfile(depth=1, history=QoSHistoryPolicy.KEEP_LAST,
                          reliability=QoSReliabilityPolicy.RELIABLE,
                          durability=QoSDurabilityPolicy.TRANSIENT_LOCAL)
PANORAMA_SENSOR_QOS = qos_profile_sensor_data
ODOM_QOS = QoSProfile(depth=10, reliability=QoSReliabilityPolicy.RELIABLE)
COMMAND_QOS = QoSProfile(depth=10, reliability=QoSReliabilityPolicy.RELIABLE)
EPISODE_QOS = QoSProfile(depth=1, reliability=QoSReliabilityPolicy.RELIABLE,
                         durability=QoSDurabilityPolicy.TRANSIENT_LOCAL)
